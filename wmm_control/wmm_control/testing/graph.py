"""Process-level graph harness: start installed node executables as OS processes and watch them.

Each node runs as its own process from ``<prefix>/lib/<pkg>/<exe>`` (what ``ros2 run`` starts), with
``--ros-args`` parameters and remaps, its stdout/stderr captured to a log file for the failure report.
Discovery is awaited through the rclpy graph API of a probe node in the test process; there are no
fixed sleeps. :meth:`RosGraph.stop_all` always ends every process (SIGINT, then SIGKILL).
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, Iterable, List, Optional, Sequence


def executable_path(package: str, executable: str) -> Path:
    """Path of an installed executable, as ``ros2 run`` resolves it."""
    from ament_index_python.packages import get_package_prefix
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not path.is_file():
        raise FileNotFoundError(f'{package}/{executable} is not installed at {path} (run make setup)')
    return path


def ros_args(name: Optional[str] = None, params: Optional[Dict[str, object]] = None,
             params_files: Sequence[str] = (), remaps: Optional[Dict[str, str]] = None,
             log_level: Optional[str] = None) -> List[str]:
    """``--ros-args`` for a node: ``-r __node:=``, ``-p k:=v``, ``--params-file``, ``-r from:=to``."""
    args: List[str] = ['--ros-args']
    if name:
        args += ['-r', f'__node:={name}']
    for f in params_files:
        args += ['--params-file', str(f)]
    for key, value in (params or {}).items():
        args += ['-p', f'{key}:={_param_literal(value)}']
    for src, dst in (remaps or {}).items():
        args += ['-r', f'{src}:={dst}']
    if log_level:
        args += ['--log-level', log_level]
    return args


def _param_literal(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_literal(v) for v in value) + ']'
    return str(value)


@dataclass
class NodeProcess:
    """One started node process and its captured log."""

    label: str
    argv: List[str]
    log_path: Path
    popen: subprocess.Popen
    _log_file: object = field(repr=False, default=None)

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

    def stop(self, timeout: float = 5.0) -> Optional[int]:
        """SIGINT (rclpy shuts down cleanly), then SIGKILL after ``timeout``. Returns the exit code."""
        if self.alive():
            try:
                os.killpg(self.popen.pid, signal.SIGINT)
                self.popen.wait(timeout=timeout)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                try:
                    os.killpg(self.popen.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.popen.wait(timeout=timeout)
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        return self.popen.returncode


class RosGraph:
    """A set of node processes started for one test; use as a context manager or via the fixture."""

    def __init__(self, log_dir: Path, env: Optional[Dict[str, str]] = None):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.processes: List[NodeProcess] = []

    def start(self, package: str, executable: str, name: Optional[str] = None,
              params: Optional[Dict[str, object]] = None, params_files: Sequence[str] = (),
              remaps: Optional[Dict[str, str]] = None, extra_args: Sequence[str] = (),
              env: Optional[Dict[str, str]] = None, label: Optional[str] = None) -> NodeProcess:
        """Start ``package/executable`` as a process with ``--ros-args``; returns at once."""
        argv = [str(executable_path(package, executable)), *extra_args,
                *ros_args(name, params, params_files, remaps)]
        return self.start_command(argv, label or name or executable, env=env)

    def start_command(self, argv: Sequence[str], label: str,
                      env: Optional[Dict[str, str]] = None) -> NodeProcess:
        """Start any command (e.g. ``python -m ...``) under the same supervision."""
        log_path = self.log_dir / f'{label}-{len(self.processes)}.log'
        log_file = open(log_path, 'wb')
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
            lines = p.log().splitlines()[-tail_lines:]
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


def wait_until(predicate: Callable[[], bool], timeout: float, spin: Optional[Callable[[float], None]] = None,
               what: str = 'condition', on_timeout: Optional[Callable[[], str]] = None) -> None:
    """Poll ``predicate`` (spinning ``spin(dt)`` between polls) until true or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return
        if time.monotonic() > deadline:
            extra = ('\n' + on_timeout()) if on_timeout else ''
            raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}{extra}')
        if spin is not None:
            spin(0.05)
        else:
            time.sleep(0.02)


def call_idempotent(client, request, timeout: float, spin: Callable[[float], None], what: str = 'service',
                    on_timeout: Optional[Callable[[], str]] = None, resend_s: float = 2.0):
    """Call an idempotent service (get/set/describe parameters, a reset), re-sending the request every
    ``resend_s`` until a response arrives; its result.

    Why: ``service_is_ready()`` only means the client's request writer matched the server's reader.
    Discovery is pairwise, so the server's response writer may not have matched the client's reader
    yet, and a response sent before that is lost (a known ROS 2 race, seen on the loaded 2-core CI
    machine as a 15 s timeout). Never use it for a request that must not run twice (lifecycle
    transitions).
    """
    wait_until(client.service_is_ready, timeout, spin, f'{what} (service ready)', on_timeout)
    deadline = time.monotonic() + timeout
    futures, next_send = [], 0.0
    while True:
        for f in futures:
            if f.done():
                return f.result()
        now = time.monotonic()
        if now > deadline:
            extra = ('\n' + on_timeout()) if on_timeout else ''
            raise TimeoutError(f'timed out after {timeout:.1f} s waiting for the response of {what} '
                               f'({len(futures)} requests sent){extra}')
        if now >= next_send:
            futures.append(client.call_async(request))
            next_send = now + resend_s
        spin(0.05)


class GraphProbe:
    """An rclpy node in the test process that waits for discovery and collects messages."""

    def __init__(self, node, executor=None):
        import rclpy
        self.node = node
        self._rclpy = rclpy
        self.executor = executor
        self.received: Dict[str, list] = {}

    def spin(self, seconds: float) -> None:
        if self.executor is not None:
            self.executor.spin_once(timeout_sec=seconds)
        else:
            self._rclpy.spin_once(self.node, timeout_sec=seconds)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin(min(0.05, max(0.0, end - time.monotonic())))

    def topic_types(self) -> Dict[str, List[str]]:
        return dict(self.node.get_topic_names_and_types())

    def wait_for_topics(self, expected: Dict[str, str], timeout: float = 20.0,
                        graph: Optional[RosGraph] = None) -> None:
        """Wait until every ``topic -> type`` in ``expected`` is in the graph with that type."""
        def ok():
            types = self.topic_types()
            return all(t in types and typ in types[t] for t, typ in expected.items())
        wait_until(ok, timeout, self.spin, f'topics {sorted(expected)}',
                   on_timeout=lambda: f'graph has: {self.topic_types()}\n' + (graph.report() if graph else ''))

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 20.0,
                            graph: Optional[RosGraph] = None) -> None:
        wait_until(lambda: self.node.count_publishers(topic) >= count, timeout, self.spin,
                   f'{count} publisher(s) on {topic}', on_timeout=(graph.report if graph else None))

    def wait_for_subscribers(self, topic: str, count: int = 1, timeout: float = 20.0,
                             graph: Optional[RosGraph] = None) -> None:
        wait_until(lambda: self.node.count_subscribers(topic) >= count, timeout, self.spin,
                   f'{count} subscriber(s) on {topic}', on_timeout=(graph.report if graph else None))

    def wait_for_nodes(self, names: Iterable[str], timeout: float = 20.0,
                       graph: Optional[RosGraph] = None) -> None:
        names = set(names)
        wait_until(lambda: names <= set(self.node.get_node_names()), timeout, self.spin,
                   f'nodes {sorted(names)}', on_timeout=(graph.report if graph else None))

    def collect(self, topic: str, msg_type, qos=10) -> list:
        """Subscribe and append every message on ``topic`` to the returned (live) list."""
        bucket = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, bucket.append, qos)
        return bucket

    def wait_for_messages(self, topic: str, count: int, timeout: float = 20.0,
                          graph: Optional[RosGraph] = None) -> list:
        bucket = self.received[topic]
        wait_until(lambda: len(bucket) >= count, timeout, self.spin, f'{count} message(s) on {topic}',
                   on_timeout=(graph.report if graph else None))
        return bucket


class DiagnosticsWatch:
    """Collects the /diagnostics statuses of one node (status names are '<node>: <what>')."""

    def __init__(self, probe: GraphProbe, node_name: str):
        from diagnostic_msgs.msg import DiagnosticArray
        from wmm_control import topics
        self.probe, self.prefix, self.statuses = probe, node_name + ':', []
        probe.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._cb, 50)

    def _cb(self, arr) -> None:
        self.statuses += [s for s in arr.status if s.name.startswith(self.prefix)]

    def last(self):
        return self.statuses[-1] if self.statuses else None

    @staticmethod
    def value(status, key: str):
        """The value of ``key`` in a DiagnosticStatus (None if the status or the key is missing)."""
        return None if status is None else {kv.key: kv.value for kv in status.values}.get(key)

    def wait(self, pred, what: str, graph: Optional[RosGraph], timeout: float = 20.0,
             since: Optional[int] = None):
        """The first status received from index ``since`` (default: now) on that satisfies ``pred``."""
        start = len(self.statuses) if since is None else since
        found = []

        def ok():
            found.extend(s for s in self.statuses[start:] if pred(s))
            return bool(found)
        wait_until(ok, timeout, self.probe.spin, what,
                   on_timeout=lambda: f'last status: {self.last()}\n' + (graph.report() if graph else ''))
        return found[0]
