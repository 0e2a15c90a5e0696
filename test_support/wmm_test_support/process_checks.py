"""Checks of how a node process ended, shared by the packages' tests."""
from __future__ import annotations

import subprocess
import sys
import textwrap


def one_error_line(proc, exe: str, *words: str, timeout: float = 60.0) -> str:
    """A node refused its start-up parameters: exit non-zero, exactly one ``exe: ...`` line naming
    ``words``, no traceback; that line. ``proc``: a ``NodeProcess`` (a hang past ``timeout`` is ended
    with its stacks, see ``NodeProcess.wait``)."""
    proc.wait(timeout)
    proc.stop()
    log = proc.log()
    assert proc.popen.returncode not in (0, None), log
    lines = [ln for ln in log.splitlines() if ln.startswith(f'{exe}: ')]
    assert len(lines) == 1, log
    assert all(w in lines[0] for w in words), (words, log)
    assert 'Traceback' not in log, log
    return lines[0]


# an executable's main in a child that owns its process (as its entry point makes it), with
# exit_deadline.end_process_after replaced by a line 'armed <status>' on stderr
_WIRED = textwrap.dedent('''
    import sys
    import wmm_control.exit_deadline as ed
    ed.end_process_after = lambda status, after_s=ed.TEARDOWN_DEADLINE_S: print(f'armed {status}', file=sys.stderr,
                                                                                  flush=True)
    ed.own_process()
    module, argv = sys.argv[1], sys.argv[2:]
    import importlib
    raise SystemExit(importlib.import_module(module).main(argv))
''')


def run_with_deadline_seen(module: str, *argv: str, timeout: float = 120.0):
    """Run ``module.main(argv)`` so; returns (exit status, stderr lines, stdout + stderr). Shows that
    an executable arms its teardown deadline (wmm_control.exit_deadline), with which status, how often."""
    res = subprocess.run([sys.executable, '-c', _WIRED, module, *argv], capture_output=True, text=True,
                         timeout=timeout)
    return res.returncode, res.stderr.splitlines(), res.stdout + res.stderr
