"""``make replay BAG=...``: replay regression of the two controllers against a recorded bag.

Starts fresh ``manipulator_controller`` and ``platform_controller`` processes with the bag's recorded
parameters (custom_data ``wmm.parameters.<node>``, stored by the recorder; else the profile) in
``trigger: synced`` with ``use_sim_time`` (doc/ARCHITECTURE.md, lockstep protocol). For every step t_k
of the bag it publishes ``/clock`` = t_k and the recorded sensor messages stamped t_k (tracking_error,
joint_states, wheel_encoders, odom, touch_sensor/raw: the CDR bytes as recorded), waits for the
controllers' commands stamped t_k, and feeds back nothing (the controllers feed each other). The
commands are compared with the recorded ones of the same stamp; the largest deviation per signal is
printed and the check fails (exit 1) past the tolerance. Bad input: one error line, exit 2.
Interrupted (SIGINT/SIGTERM): the controllers are stopped, nothing is compared, one line
``replay_check: interrupted after step K of N: nothing compared; controllers' logs and params in DIR``
and exit 0 after the clean shutdown (issue 16: every executable exits 0 on a signal).
"""
from __future__ import annotations

import argparse
import struct
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from wmm_control import topics as T
from wmm_sim.bag import BagError, BagReader, upgraders

SENSOR_TOPICS = (T.TOUCH_SENSOR_RAW, T.TRACKING_ERROR, T.JOINT_STATES, T.WHEEL_ENCODERS, T.ODOM)
REQUIRED_SENSORS = (T.TRACKING_ERROR, T.JOINT_STATES, T.WHEEL_ENCODERS)   # the controllers' inputs
COMMAND_TOPICS = (T.ARM_JOINT_VELOCITY_CMD, T.BASE_WHEEL_TORQUE_CMD, T.PLATFORM_MOTION)
CONTROLLERS = (T.MANIPULATOR_CONTROLLER, T.PLATFORM_CONTROLLER)
# signal -> (topic, extractor, unit); deviations are absolute, in SI units
SIGNALS = {
    'th1_dot': (T.ARM_JOINT_VELOCITY_CMD, lambda m: m.velocity[0], 'rad/s'),
    'th2_dot': (T.ARM_JOINT_VELOCITY_CMD, lambda m: m.velocity[1], 'rad/s'),
    'th3_dot': (T.ARM_JOINT_VELOCITY_CMD, lambda m: m.velocity[2], 'rad/s'),
    'arm_safe_stop': (T.ARM_JOINT_VELOCITY_CMD, lambda m: float(m.safe_stop), '-'),
    'tau_rw': (T.BASE_WHEEL_TORQUE_CMD, lambda m: m.right_torque, 'N m'),
    'tau_lw': (T.BASE_WHEEL_TORQUE_CMD, lambda m: m.left_torque, 'N m'),
    'base_safe_stop': (T.BASE_WHEEL_TORQUE_CMD, lambda m: float(m.safe_stop), '-'),
    'v_P': (T.PLATFORM_MOTION, lambda m: m.v, 'm/s'),
    'w_P': (T.PLATFORM_MOTION, lambda m: m.w, 'rad/s'),
}
# parameters that the replay sets itself
_REPLAY_OWNED = ('trigger', 'use_sim_time')


def cdr_header_stamp(data: bytes) -> int:
    """Header stamp [ns] of a CDR message whose first field is std_msgs/Header (no deserialisation)."""
    if len(data) < 12:
        raise BagError('message too short for a std_msgs/Header')
    endian = '<' if data[1] & 1 else '>'
    sec, nsec = struct.unpack_from(endian + 'iI', data, 4)
    return sec * 1_000_000_000 + nsec


@dataclass
class ReplayInput:
    steps: List[int]                                  # t_k [ns], increasing
    sensors: Dict[int, List[Tuple[str, bytes]]]       # t_k -> [(topic, cdr)] in recorded order
    recorded: Dict[str, Dict[int, float]]             # signal -> t_k -> recorded value
    parameters: Dict[str, Dict[str, object]]          # controller -> parameters
    parameter_source: str
    damage: Optional[str] = None
    sensor_topics: List[str] = field(default_factory=list)


def load_replay_input(reader: BagReader, profile: Optional[str] = None,
                      max_steps: Optional[int] = None) -> ReplayInput:
    """Everything the replay needs from the bag (ROS-free)."""
    import yaml
    reader.require_topics(REQUIRED_SENSORS)
    commands = [t for t in COMMAND_TOPICS if t in reader.topics]
    if not commands:
        raise BagError(f'bag {reader.path} has none of the command topics {", ".join(COMMAND_TOPICS)}: '
                       'nothing to compare')
    sensor_topics = [t for t in SENSOR_TOPICS if t in reader.topics]
    sensors: Dict[int, List[Tuple[str, bytes]]] = {}
    ups = upgraders(reader)            # bytes of an older definition, readable by the installed one
    for m in reader.messages(sensor_topics):
        up = ups.get(m.topic)
        sensors.setdefault(cdr_header_stamp(m.data), []).append((m.topic, m.data if up is None else up(m.data)))
    # a step is complete when every required sensor has a message stamped t_k
    steps = sorted(t for t, items in sensors.items() if set(REQUIRED_SENSORS) <= {tp for tp, _ in items})
    if not steps:
        raise BagError(f'bag {reader.path} has no step with all of {", ".join(REQUIRED_SENSORS)} stamped alike')
    if max_steps:
        steps = steps[:max_steps]
    recorded: Dict[str, Dict[int, float]] = {s: {} for s, (tp, _, _) in SIGNALS.items() if tp in commands}
    for msg, obj in reader.decoded(commands):
        t = obj.header.stamp.sec * 1_000_000_000 + obj.header.stamp.nanosec
        for sig, (tp, fn, _) in SIGNALS.items():
            if tp == msg.topic:
                recorded[sig][t] = float(fn(obj))
    params: Dict[str, Dict[str, object]] = {}
    for node in CONTROLLERS:
        text = reader.custom_data.get(f'wmm.parameters.{node}')
        if text:
            try:
                params[node] = {k: v for k, v in (yaml.safe_load(text) or {}).items() if k not in _REPLAY_OWNED}
            except yaml.YAMLError as exc:
                raise BagError(f'custom_data wmm.parameters.{node} is not YAML: {exc}') from exc
    if len(params) == len(CONTROLLERS) and not profile:
        source = 'recorded parameters (custom_data)'
    else:
        name = profile or reader.custom_data.get('wmm.profile') or _profile_from_diagnostics(reader) or 'production'
        dt = sorted(b - a for a, b in zip(steps, steps[1:]))
        rate = 1e9 / dt[len(dt) // 2] if dt else 100.0
        params = {n: {'profile': name, 'control_rate_hz': round(rate, 6)} for n in CONTROLLERS}
        source = f'profile {name!r} at {rate:g} Hz (the bag has no recorded controller parameters)'
    return ReplayInput(steps, sensors, recorded, params, source, reader.damage, sensor_topics)


def _profile_from_diagnostics(reader: BagReader) -> Optional[str]:
    if T.DIAGNOSTICS not in reader.topics:
        return None
    for _, arr in reader.decoded([T.DIAGNOSTICS]):
        for st in arr.status:
            if st.name.lstrip('/') in CONTROLLERS:
                for kv in st.values:
                    if kv.key == 'profile':
                        return kv.value
    return None


@dataclass
class Deviation:
    signal: str
    unit: str
    max_abs: float
    at_s: float
    compared: int
    tolerance: float

    @property
    def ok(self) -> bool:
        return self.max_abs <= self.tolerance


def compare(recorded: Dict[str, Dict[int, float]], replayed: Dict[str, Dict[int, float]], t0: int,
            tolerances: Dict[str, float]) -> List[Deviation]:
    """Largest |replayed - recorded| per signal over the stamps both have."""
    out = []
    for sig, rec in recorded.items():
        rep = replayed.get(sig, {})
        common = sorted(set(rec) & set(rep))
        worst, at = 0.0, t0
        for t in common:
            d = abs(rep[t] - rec[t])
            if d > worst or d != d:
                worst, at = d, t
        unit = SIGNALS[sig][2]
        tol = tolerances.get(unit, tolerances.get('default', 1e-9))
        out.append(Deviation(sig, unit, worst, (at - t0) / 1e9, len(common), tol))
    return out


def _write_params(path: Path, params: Dict[str, Dict[str, object]]) -> Dict[str, Path]:
    import yaml
    files = {}
    for node, values in params.items():
        f = path / f'{node}.yaml'
        f.write_text(yaml.safe_dump({node: {'ros__parameters': dict(values)}}, sort_keys=True))
        files[node] = f
    return files


class _Replayer:
    """The in-process side: sensor + /clock publishers, command subscriptions."""

    def __init__(self, node, inp: ReplayInput):
        from rclpy.qos import QoSProfile
        from rosgraph_msgs.msg import Clock
        self.node = node
        qos = QoSProfile(depth=100)
        self.clock_pub = node.create_publisher(Clock, T.CLOCK, qos)
        self.pubs = {t: node.create_publisher(T.message_class(T.TOPIC_BY_NAME[t].type), t, qos)
                     for t in inp.sensor_topics}
        self.got: Dict[str, Dict[int, object]] = {t: {} for t in COMMAND_TOPICS}
        self.subs = {}
        for t in COMMAND_TOPICS:
            self.subs[t] = node.create_subscription(T.message_class(T.TOPIC_BY_NAME[t].type), t,
                                     lambda m, t=t: self.got[t].__setitem__(
                                         m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m),
                                     QoSProfile(depth=1000))
        self._clock = Clock()

    def restamped(self, items: List[Tuple[str, bytes]]):
        """A function t_ns -> the same sensor set with every header stamped t_ns."""
        from rclpy.serialization import deserialize_message
        msgs = [(topic, deserialize_message(data, self.pubs[topic].msg_type)) for topic, data in items]

        def at(t_ns: int):
            sec, nsec = divmod(t_ns, 1_000_000_000)
            for _, m in msgs:
                m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            return msgs
        return at

    def publish_step(self, t_ns: int, items: List[Tuple[str, bytes]]) -> None:
        self._clock.clock.sec, self._clock.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self.clock_pub.publish(self._clock)
        for topic, data in items:
            self.pubs[topic].publish(data)


def run_replay(inp: ReplayInput, step_timeout: float = 10.0, start_timeout: float = 60.0,
               log_dir: Optional[Path] = None, progress=None, spinning=None) -> Dict[str, Dict[int, float]]:
    """Start the controllers, replay every step, return the replayed signals (signal -> t_k -> value).

    ``spinning``: a context manager around each executor turn (main: the signals' deferral,
    wmm_control.interrupts)."""
    from contextlib import nullcontext
    spinning = spinning or nullcontext
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from wmm_sim.process_graph import RosGraph
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix='wmm-replay-'))
    log_dir.mkdir(parents=True, exist_ok=True)
    files = _write_params(log_dir, inp.parameters)
    graph = RosGraph(log_dir)
    rclpy.init()
    node = rclpy.create_node('wmm_replay_check')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        rep = _Replayer(node, inp)
        for exe in CONTROLLERS:
            graph.start('wmm_control', exe, name=exe, params_files=[str(files[exe])],
                        params={'trigger': 'synced', 'use_sim_time': True})

        def spin_until(pred, timeout, what):
            end = time.monotonic() + timeout
            while not pred():
                if graph.dead():
                    raise BagError(f'controller process died while waiting for {what}:\n' + graph.report(15))
                if time.monotonic() > end:
                    raise BagError(f'timed out after {timeout:g} s waiting for {what}\n' + graph.report(15))
                with spinning():
                    executor.spin_once(timeout_sec=0.002)

        need_subs = {T.TRACKING_ERROR: 2, T.JOINT_STATES: 2, T.WHEEL_ENCODERS: 1, T.CLOCK: 2}
        spin_until(lambda: all(rep.pubs[t].get_subscription_count() >= n for t, n in need_subs.items()
                               if t in rep.pubs) and rep.clock_pub.get_subscription_count() >= 2
                   and all(rep.subs[t].get_publisher_count() >= 1 for t in COMMAND_TOPICS)   # matched here
                   and node.count_subscribers(T.PLATFORM_MOTION) >= 2
                   and node.count_subscribers(T.ARM_JOINT_VELOCITY_CMD) >= 2,
                   start_timeout, 'the controllers to connect (discovery)')
        # Close the loop before the real run: discovery is pairwise, so the graph API above cannot show
        # that each controller's feedback writer already matched the other's reader, and a lost
        # feedback message stalls the lockstep. Step the first sensor set at stamps after the bag's
        # end until both answer with live (not safe-stop) commands; the real run's earlier stamps then
        # restart both nodes with fresh state (wmm_control.nodes.common: stamps going back).
        warm_ns, dt_ns = inp.steps[-1] + 10 * 1_000_000_000, 10_000_000
        first = rep.restamped(inp.sensors[inp.steps[0]])
        # A warm-up step that gets no answer within a second (a message lost to one-sided matching, in
        # either direction) is not waited for again: the next stamp is a fresh step for both nodes.
        good, deadline = 0, time.monotonic() + start_timeout
        while good < 3:
            rep.publish_step(warm_ns, first(warm_ns))
            try:
                spin_until(lambda: all(warm_ns in rep.got[c] for c in COMMAND_TOPICS), min(step_timeout, 1.0),
                           'a warm-up step')
                live = all(not getattr(rep.got[c][warm_ns], 'safe_stop', False) for c in COMMAND_TOPICS)
            except BagError:
                if graph.dead():
                    raise
                live = False
            good = good + 1 if live else 0
            warm_ns += dt_ns
            if time.monotonic() > deadline:
                raise BagError(f'the controllers did not answer 3 warm-up steps in a row with live commands '
                               f'within {start_timeout:g} s\n' + graph.report(15))
        for c in COMMAND_TOPICS:
            rep.got[c].clear()
        for k, t in enumerate(inp.steps):
            rep.publish_step(t, inp.sensors[t])
            spin_until(lambda: all(t in rep.got[c] for c in COMMAND_TOPICS), step_timeout,
                       f'the controllers\' commands for step {k} (t = {(t - inp.steps[0]) / 1e9:.3f} s)')
            if progress:
                progress(k + 1, len(inp.steps))     # steps replayed so far
    finally:
        graph.stop_all()
        # the probe's DDS teardown, bounded (exit_deadline: Fast DDS can livelock there); nothing is
        # compared yet, so a run cut there is an error (2), never a PASS
        from wmm_control import exit_deadline
        exit_deadline.teardown_deadline(2)
        node.destroy_node()
        rclpy.try_shutdown()
        exit_deadline.cancel()
    out: Dict[str, Dict[int, float]] = {}
    for sig, (topic, fn, _) in SIGNALS.items():
        out[sig] = {t: float(fn(m)) for t, m in rep.got[topic].items()}
    return out


def format_table(devs: List[Deviation]) -> str:
    lines = [f'{"signal":<16}{"max |dev|":>14}  {"unit":<6}{"at t [s]":>10}{"steps":>8}{"tolerance":>12}  result']
    for d in devs:
        lines.append(f'{d.signal:<16}{d.max_abs:>14.3e}  {d.unit:<6}{d.at_s:>10.3f}{d.compared:>8}'
                     f'{d.tolerance:>12.1e}  {"ok" if d.ok else "FAIL"}')
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='replay_check', description=__doc__.split('\n')[0])
    ap.add_argument('bag')
    ap.add_argument('--tol', type=float, default=1e-6,
                    help='tolerance of every signal (absolute, SI units: rad/s, N m, m/s), default 1e-6')
    ap.add_argument('--tol-torque', type=float, default=None, help='tolerance of the wheel torques [N m]')
    ap.add_argument('--profile', default=None, help='ignore the recorded parameters, use this profile')
    ap.add_argument('--max-steps', type=int, default=None, help='replay only the first N steps')
    ap.add_argument('--step-timeout', type=float, default=10.0)
    ap.add_argument('--logs', default=None, help='directory for the controllers\' logs and params files')
    opts = ap.parse_args(argv)
    import signal
    from rclpy.executors import ExternalShutdownException
    from wmm_control.interrupts import DeferredInterrupt
    # SIGINT and SIGTERM unwind, stopping the controllers; never inside an executor turn (the module's why)
    interrupts = DeferredInterrupt()
    signalled = interrupts.signalled
    signal.signal(signal.SIGTERM, interrupts.handler)
    signal.signal(signal.SIGINT, interrupts.handler)
    done = [0, 0]                               # steps replayed, of
    log_dir = None

    def progress(k, n):
        done[:] = [k, n]
        if k % 200 == 1:
            print(f'replay_check: step {k}/{n}', flush=True)
    try:
        if not opts.tol >= 0 or (opts.tol_torque is not None and not opts.tol_torque >= 0):
            raise BagError('tolerances must be >= 0')
        reader = BagReader(opts.bag)
        inp = load_replay_input(reader, opts.profile, opts.max_steps)
        if inp.damage:
            print(f'replay_check: warning: {inp.damage}; replaying the healthy part', file=sys.stderr)
        print(f'replay_check: {len(inp.steps)} steps of {reader.path}; controllers with {inp.parameter_source}',
              flush=True)
        # a private domain: replayed sensor data must never reach a live graph (robot or other runs)
        from wmm_sim.dds_isolation import apply_local_dds_env
        domain = apply_local_dds_env()
        print(f'replay_check: private ROS_DOMAIN_ID {domain}', flush=True)
        t_start = time.monotonic()
        log_dir = Path(opts.logs) if opts.logs else Path(tempfile.mkdtemp(prefix='wmm-replay-'))
        done[1] = len(inp.steps)
        replayed = run_replay(inp, step_timeout=opts.step_timeout, log_dir=log_dir, progress=progress,
                              spinning=interrupts.deferred)
    except (BagError, OSError) as exc:
        print(f'replay_check: error: {exc}', file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException, RuntimeError) as exc:
        # SIGINT/SIGTERM: rclpy's handler (installed by rclpy.init, it chains to ours) shuts the context
        # down under a wait or a take, which raises a RuntimeError (an RCLError, or rclpy 7.1.6's
        # pybind11 'Unable to convert call argument': seen exiting 1 in a fresh-clone make test)
        from wmm_control.nodes.common import shutdown_in_progress
        if isinstance(exc, RuntimeError) and not signalled and not shutdown_in_progress():
            raise
        where = f"; controllers' logs and params in {log_dir}" if log_dir is not None else ''
        print(f'replay_check: interrupted after step {done[0]} of {done[1] or "?"}: nothing compared{where}',
              flush=True)
        return 0
    tol = {'default': opts.tol}
    if opts.tol_torque is not None:
        tol['N m'] = opts.tol_torque
    devs = compare(inp.recorded, replayed, inp.steps[0], tol)
    missing = [d.signal for d in devs if d.compared == 0]
    print(format_table(devs))
    print(f'replay_check: {len(inp.steps)} steps in {time.monotonic() - t_start:.1f} s')
    failed = [d.signal for d in devs if not d.ok]
    if missing:
        print(f'replay_check: FAIL: no recorded command matched a replayed stamp for {", ".join(missing)}')
        return 1
    if failed:
        print(f'replay_check: FAIL: {", ".join(failed)} deviate beyond the tolerance')
        return 1
    print('replay_check: PASS')
    return 0


if __name__ == '__main__':
    sys.exit(main())
