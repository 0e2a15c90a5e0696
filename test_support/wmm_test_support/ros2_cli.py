"""The real ``ros2`` CLI and ``launch`` for tests that run the operator's commands.

:func:`ros2_tools` finds them: a sourced ROS 2 Jazzy (the robot PC), else the ones
``scripts/install_ros2_cli.sh`` installs into the venv from the source releases in ``../shared/ros2-cli``
beside the repository (installed here on first use when ``make setup`` has not), else None and the
one-line reason. In CI (``CI=true``) a missing tier is a failure, not a skip.

:class:`Ros2` runs one command as a terminal would: in its own process group (Ctrl-C =
:meth:`Ros2.interrupt`, SIGINT to the whole group), its output in a log file the test reads with
:meth:`Ros2.wait_for`.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

ROOT = Path(__file__).resolve().parents[2]
RELEASES = Path(os.environ.get('WMM_ROS2_CLI_DIR', ROOT.parent / 'shared' / 'ros2-cli'))
INSTALLER = ROOT / 'scripts' / 'install_ros2_cli.sh'

STARTED = re.compile(r'\[INFO\] \[([\w.-]+)\]: process started with pid \[(\d+)\]')
FINISHED = re.compile(r'\[INFO\] \[([\w.-]+)\]: process has finished cleanly \[pid (\d+)\]')
# what must never be in an operator's terminal
BAD = re.compile(r'process has died|\[FATAL\]|Traceback \(most recent call last\)|terminate called|'
                 r'Exception in|was never awaited|Segmentation fault|core dumped')


def _importable() -> bool:
    code = 'import launch, launch_ros, ros2cli, ros2launch, composition_interfaces.srv'
    return subprocess.run([sys.executable, '-c', code], capture_output=True).returncode == 0


def ros2_tools() -> Tuple[Optional[str], str]:
    """(path of ``ros2``, '') or (None, why the tier cannot run)."""
    venv = Path(sys.executable).parent.parent
    found = shutil.which('ros2')
    if found and _importable():
        return found, ''
    if not RELEASES.is_dir():
        return None, f'no ros2 CLI / launch: neither a sourced ROS 2 Jazzy nor the releases in {RELEASES}'
    run = subprocess.run(['bash', str(INSTALLER), str(venv)], capture_output=True, text=True)
    if run.returncode != 0:
        return None, f'{INSTALLER.name} failed: {(run.stderr or run.stdout).strip().splitlines()[-1:]}'
    exe = venv / 'bin' / 'ros2'
    if not exe.is_file() or not _importable():
        return None, f'{INSTALLER.name} left no importable ros2 CLI / launch in {venv}'
    return str(exe), ''


class Ros2:
    """One ``ros2 ...`` command in its own process group, output to ``log``."""

    def __init__(self, exe: str, args: Sequence[str], log: Path, env: Optional[dict] = None):
        self.args = [exe, *map(str, args)]
        self.log = Path(log)
        self.log.parent.mkdir(parents=True, exist_ok=True)
        self._out = open(self.log, 'wb')
        self.proc = subprocess.Popen(self.args, stdout=self._out, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True,
                                     env=dict(os.environ, PYTHONUNBUFFERED='1', **(env or {})))

    def text(self) -> str:
        return self.log.read_text(errors='replace')

    def wait_for(self, pattern: str, timeout: float, after: int = 0) -> re.Match:
        """The first match of ``pattern`` in the output (from character ``after``), waiting up to ``timeout`` s."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while True:
            m = rx.search(self.text(), after)
            if m:
                return m
            if self.proc.poll() is not None:
                m = rx.search(self.text(), after)
                if m:
                    return m
                raise AssertionError(f'{self.args[1:3]} ended (exit {self.proc.returncode}) without '
                                     f'{pattern!r}:\n{self.tail()}')
            if time.monotonic() > deadline:
                raise AssertionError(f'no {pattern!r} within {timeout} s from {self.args[1:3]}:\n{self.tail()}')
            time.sleep(0.05)

    def interrupt(self, sig: int = signal.SIGINT) -> None:
        """Ctrl-C in its terminal: the signal to the whole process group."""
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'{self.args[1:3]} still running {timeout} s later:\n{self.tail()}') from None

    def tail(self, n: int = 60) -> str:
        return '\n'.join(self.text().splitlines()[-n:])

    def kill(self) -> None:
        """Teardown: whatever is left of the group goes."""
        if self.proc.poll() is None:
            self.interrupt(signal.SIGINT)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.interrupt(signal.SIGKILL)
                self.proc.wait(10)
        self._out.close()


def started_processes(text: str) -> List[Tuple[str, str]]:
    return STARTED.findall(text)


def catches_sigterm(pid: int) -> bool:
    """The process runs a WMM entry point (it installs a SIGTERM handler first thing: before that it is
    still in the interpreter's own start-up, where no program can handle a Ctrl-C)."""
    try:
        text = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return False
    caught = int(re.search(r'^SigCgt:\s*([0-9a-f]+)', text, re.M).group(1), 16)
    return bool(caught & (1 << (signal.SIGTERM - 1)))


def wait_entry_points_running(launch: 'Ros2', n: int, timeout: float) -> None:
    """Until the launch has started ``n`` processes and each runs its entry point (:func:`catches_sigterm`)."""
    deadline = time.monotonic() + timeout
    while True:
        pids = [int(pid) for _, pid in started_processes(launch.text())]
        if len(pids) >= n and all(catches_sigterm(pid) for pid in pids):
            return
        if time.monotonic() > deadline or launch.proc.poll() is not None:
            raise AssertionError(f'not {n} processes in their entry points within {timeout} s:\n{launch.tail()}')
        time.sleep(0.02)


def assert_all_finished_cleanly(launch: Ros2, expected: Optional[int] = None) -> None:
    """``ros2 launch`` ended 0, and every process it started "finished cleanly": no death, no FATAL,
    no traceback."""
    text = launch.text()
    started = started_processes(text)
    finished = set(FINISHED.findall(text))
    assert started, f'nothing was started:\n{launch.tail()}'
    if expected is not None:
        assert len(started) == expected, started
    bad = [line for line in text.splitlines() if BAD.search(line)]
    assert not bad, '\n'.join(bad[:20]) + '\n---\n' + launch.tail()
    assert set(started) <= finished, f'not finished cleanly: {sorted(set(started) - finished)}\n{launch.tail()}'
    assert launch.proc.returncode == 0, launch.tail()


def run(exe: str, args: Sequence[str], log: Path, timeout: float, env: Optional[dict] = None) -> Tuple[int, str]:
    """A short ``ros2`` command to its end: (exit status, output)."""
    p = Ros2(exe, args, log, env)
    try:
        rc = p.wait(timeout)
    finally:
        p.kill()
    return rc, p.text()
