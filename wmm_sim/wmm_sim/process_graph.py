"""The process runner of ``make sim`` and ``make replay``: start installed node executables as OS
processes and supervise them.

Each node runs as its own process from ``<prefix>/lib/<pkg>/<exe>`` (what ``ros2 run`` starts), with
``--ros-args`` parameters and remaps (:func:`wmm_control.graph_spec.ros_args`), its stdout/stderr
captured to a log file for the failure report. :meth:`RosGraph.stop_all` always ends every process
(SIGINT, then SIGABRT, then SIGKILL). The tests' graph fixtures use the same runner
(test_support/wmm_test_support).

A process that outlives its deadline (:meth:`NodeProcess.wait`, or :meth:`NodeProcess.stop` when SIGINT
is not enough) says where it hung before it is killed (a bare SIGKILL would leave only "still
running"): gdb, where installed, appends every thread's C stack to its log (a deadlock inside Fast DDS
holds the GIL, and its Python stack shows only the call into it), then SIGABRT: every child runs with
``PYTHONFAULTHANDLER=1``, so Python writes the stack of each of its threads into the log as it dies.
"""
from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from wmm_control.graph_spec import ros_args

ABORT_GRACE_S = 5.0    # how long SIGABRT (faulthandler writes the stacks), then SIGKILL, get to end it
ABORTED_TAIL_LINES = 400   # a hung process's report: its native and Python stacks whole
NATIVE_STACKS_TIMEOUT_S = 60.0   # gdb attaching and reading the symbols of rclpy and Fast DDS


def executable_path(package: str, executable: str) -> Path:
    """Path of an installed executable, as ``ros2 run`` resolves it."""
    from ament_index_python.packages import get_package_prefix
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not path.is_file():
        raise FileNotFoundError(f'{package}/{executable} is not installed at {path} (run make setup)')
    return path


@dataclass
class NodeProcess:
    """One started node process and its captured log."""

    label: str
    argv: List[str]
    log_path: Path
    popen: subprocess.Popen
    _log_file: object = field(repr=False, default=None)
    aborted: bool = False      # ended by _abort: its log ends with its stacks

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''

    def signal(self, sig: int) -> None:
        if self.alive():
            os.killpg(self.popen.pid, sig)

    def wait(self, timeout: float) -> int:
        """The exit code once the process ends; if it still runs after ``timeout`` s: its stacks are
        written to its log (SIGABRT, see the module doc), it is killed, and TimeoutError names it
        with the tail of that log."""
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise self.hung(timeout) from None

    def hung(self, after_s: float) -> TimeoutError:
        """End a process that outlived its deadline of ``after_s`` s (stacks into its log, see the module
        doc); the error to raise, naming it, with the tail of that log."""
        self._abort()
        tail = '\n'.join(self.log().splitlines()[-ABORTED_TAIL_LINES:])
        return TimeoutError(f'{self.label} (pid {self.pid}) still running after {after_s:g} s; '
                            f'its stacks and log:\n{tail}')

    def stop(self, timeout: float = 5.0) -> Optional[int]:
        """SIGINT (rclpy shuts down cleanly), then SIGABRT after ``timeout`` (stacks into the log),
        then SIGKILL. Returns the exit code."""
        if self.alive():
            try:
                os.killpg(self.popen.pid, signal.SIGINT)
                self.popen.wait(timeout=timeout)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                self._abort()
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        return self.popen.returncode

    def _abort(self) -> None:
        """Native stacks (gdb, where installed), SIGABRT (faulthandler writes the Python stacks), SIGKILL
        if that does not end it."""
        self.aborted = True
        self._native_stacks()
        try:   # the stacks are what we want, not a core file of the hung process in the working folder
            resource.prlimit(self.popen.pid, resource.RLIMIT_CORE, (0, 0))
        except (OSError, ValueError):
            pass
        for sig in (signal.SIGABRT, signal.SIGKILL):
            try:
                os.killpg(self.popen.pid, sig)
                self.popen.wait(timeout=ABORT_GRACE_S)
                return
            except subprocess.TimeoutExpired:
                continue
            except ProcessLookupError:
                self.popen.wait()
                return

    def _native_stacks(self) -> None:
        """Append every thread's C stack to the log: a hang inside a library (DDS teardown) shows in
        the Python stacks only as the line that called into it."""
        gdb = shutil.which('gdb')
        if gdb is None or not self.alive():
            return
        try:
            out = subprocess.run([gdb, '-p', str(self.popen.pid), '-batch', '-nx', '-ex', 'thread apply all bt 30'],
                                 stdin=subprocess.DEVNULL, capture_output=True, timeout=NATIVE_STACKS_TIMEOUT_S,
                                 text=True, errors='replace').stdout
        except (OSError, subprocess.TimeoutExpired) as exc:
            out = f'(gdb: {exc})'
        with open(self.log_path, 'a') as log:
            log.write(f'\n----- native stacks of pid {self.popen.pid} (gdb) -----\n{out}\n')


class RosGraph:
    """A set of node processes started for one test; use as a context manager or via the fixture."""

    def __init__(self, log_dir: Path, env: Optional[Dict[str, str]] = None):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault('PYTHONFAULTHANDLER', '1')   # SIGABRT of a hung child dumps its stacks
        self.processes: List[NodeProcess] = []

    def start(self, package: str, executable: str, name: Optional[str] = None,
              params: Optional[Dict[str, object]] = None, params_files: Sequence[str] = (),
              remaps: Optional[Dict[str, str]] = None, extra_args: Sequence[str] = (),
              env: Optional[Dict[str, str]] = None, label: Optional[str] = None,
              namespace: str = '') -> NodeProcess:
        """Start ``package/executable`` as a process with ``--ros-args``; returns at once."""
        argv = [str(executable_path(package, executable)), *extra_args,
                *ros_args(name, params, params_files, remaps, namespace=namespace)]
        return self.start_command(argv, label or name or executable, env=env)

    def start_spec(self, spec, label: Optional[str] = None, **overrides) -> NodeProcess:
        """Start a :class:`~wmm_control.graph_spec.NodeSpec` (``overrides``: start()'s keywords)."""
        kw = dict(name=spec.name, params=spec.parameters, params_files=spec.params_files, remaps=spec.remaps,
                  extra_args=spec.arguments, namespace=spec.namespace,
                  label=label or (spec.namespace.strip('/').replace('/', '.') + '.' if spec.namespace else '') + (spec.name or spec.executable))
        kw.update(overrides)
        return self.start(spec.package, spec.executable, **kw)

    def start_command(self, argv: Sequence[str], label: str,
                      env: Optional[Dict[str, str]] = None) -> NodeProcess:
        """Start any command (e.g. ``python -m ...``) under the same supervision."""
        log_path = self.log_dir / f'{label}-{len(self.processes)}.log'
        log_path.write_bytes(b'')
        # O_APPEND: the stacks written on a hang and the child's own writes interleave, never overwrite
        log_file = open(log_path, 'ab')
        proc_env = dict(self.env)
        proc_env.update(env or {})
        popen = subprocess.Popen(list(argv), stdout=log_file, stderr=subprocess.STDOUT, env=proc_env,
                                 stdin=subprocess.DEVNULL, start_new_session=True)
        proc = NodeProcess(label, list(argv), log_path, popen, log_file)
        self.processes.append(proc)
        return proc

    def dead(self) -> List[NodeProcess]:
        return [p for p in self.processes if not p.alive()]

    def assert_alive(self) -> None:
        dead = self.dead()
        if dead:
            raise AssertionError('process(es) died: ' + ', '.join(
                f'{p.label} (exit {p.popen.returncode})' for p in dead) + '\n' + self.report())

    def report(self, tail_lines: int = 60) -> str:
        """The tail of every process's log, for a failure message."""
        parts = []
        for p in self.processes:
            lines = p.log().splitlines()[-(ABORTED_TAIL_LINES if p.aborted else tail_lines):]
            state = 'running' if p.alive() else f'exit {p.popen.returncode}'
            parts.append(f'----- {p.label} (pid {p.pid}, {state}) -----\n' + '\n'.join(lines))
        return '\n'.join(parts)

    def stop_all(self, timeout: float = 5.0) -> Dict[str, Optional[int]]:
        codes = {}
        for p in reversed(self.processes):
            codes[p.label] = p.stop(timeout)
        return codes

    def __enter__(self) -> 'RosGraph':
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()
