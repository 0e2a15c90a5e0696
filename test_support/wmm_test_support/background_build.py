"""The clean, plain `colcon build` of ros2_ws that ``tests/test_colcon_build.py`` checks, run in the
background from the moment the session has collected that test (``pytest_plugin``).

Why: the build compiles wmm_msgs' typesupport (113 objects, ~70 s of CPU, 40-90 s of wall on 2 cores)
and was the slowest test of the suite, holding everything else up. Most of the suite waits on
discovery and on processes, so the cores are often idle: the build runs in the idle scheduling class
(``SCHED_IDLE``, inherited by colcon, cmake and the compilers), which gets a core only when no other
task wants it, so the graph tests it overlaps keep their CPU. Its output goes to files (a pipe nobody
reads until the end would fill and stop it).
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import List, Optional


def _idle_class() -> None:
    """In the child before exec: SCHED_IDLE where the OS has it (Linux), else the lowest nice value."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        os.nice(19)


class CleanBuild:
    """One clean, plain colcon build of ``root``/ros2_ws/src into ``out`` (build, install, log)."""

    def __init__(self, root: Path, out: Path, colcon: Optional[str] = None):
        self.root, self.out = Path(root), Path(out)
        self.colcon = colcon or shutil.which('colcon')
        self.install = self.out / 'install'
        self._log = self.out / 'colcon-output.txt'
        self._proc: Optional[subprocess.Popen] = None
        self.returncode: Optional[int] = None
        self.started_at: Optional[float] = None
        self.wall_s: Optional[float] = None

    def command(self) -> List[str]:
        o = self.out
        return [self.colcon, '--log-base', str(o / 'log'), 'build', '--base-paths', str(self.root / 'ros2_ws' / 'src'),
                '--build-base', str(o / 'build'), '--install-base', str(self.install),
                '--event-handlers', 'console_cohesion-', 'summary+', '--cmake-args',
                f'-DPython3_EXECUTABLE={sys.executable}', '-DBUILD_TESTING=OFF']

    def start(self) -> 'CleanBuild':
        self.out.mkdir(parents=True, exist_ok=True)
        self.started_at = time.monotonic()
        with open(self._log, 'wb') as log:
            self._proc = subprocess.Popen(self.command(), cwd=self.out, stdin=subprocess.DEVNULL, stdout=log,
                                          stderr=subprocess.STDOUT, preexec_fn=_idle_class,
                                          start_new_session=True)     # its own group: stop() ends every compiler
        return self

    def wait(self, timeout_s: float) -> int:
        """The build's exit code, once it has finished (``subprocess.TimeoutExpired`` after ``timeout_s``)."""
        if self.returncode is None:
            self.returncode = self._proc.wait(timeout=timeout_s)
            self.wall_s = time.monotonic() - self.started_at
        return self.returncode

    def output_tail(self, chars: int = 6000) -> str:
        try:
            return self._log.read_text(errors='replace')[-chars:]
        except OSError as exc:
            return f'(no colcon output: {exc})'

    def stop(self) -> None:
        """End the build if it still runs (an interrupted or deselected session) and remove its files."""
        p = self._proc
        if p is not None and p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=10)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()
        shutil.rmtree(self.out, ignore_errors=True)
