"""What several bench scripts share; imports no other bench script (the scripts import it, never
each other in a circle: tests/test_bench_imports.py keeps it so).

- :func:`cpu_seconds`: CPU time of a process from /proc (utime + stime).
- :func:`use_test_support`: the benches drive nodes with the tests' probes (lockstep probe, graph
  waits), which live in the repository's ``test_support/`` folder, not in an installed package.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

CLK = os.sysconf('SC_CLK_TCK')
TEST_SUPPORT = Path(__file__).resolve().parents[1] / 'test_support'


def cpu_seconds(pid: int):
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK     # utime + stime
    except (OSError, IndexError, ValueError):
        return None


def use_test_support() -> None:
    """Make ``wmm_test_support`` importable (idempotent)."""
    if str(TEST_SUPPORT) not in sys.path:
        sys.path.insert(0, str(TEST_SUPPORT))
