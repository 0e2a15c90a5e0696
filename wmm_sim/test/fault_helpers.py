"""Shared pieces of the fault matrix (test_fault_matrix.py): the controller rig, the invariants, bags.

The invariants every row checks (doc/SECURITY.md and the task's list):
- no surviving process crashed: every process not deliberately killed is alive, no log has a traceback;
- motors zero within 50 ms of the fault being detectable, measured on the message stamps (the time
  base of the lockstep graph: sim time), not on the wall clock -- see :func:`zero_latency_ns`;
- /diagnostics names the fault (ERROR/WARN and the fault in the message);
- nothing resumes by itself (issue 14): once the fault clears the controllers stay at zero until the
  explicit reset (each controller's ~/estop_reset, :meth:`Rig.reset_latch`), then they recover;
- every bag written so far is readable: opened and every message deserialized with rosbags.
"""
from __future__ import annotations

import itertools
import math
import time
from pathlib import Path
from typing import Dict, Iterable, List, Sequence

from diagnostic_msgs.msg import DiagnosticStatus

from wmm_control import params, topics
from wmm_test_support.lockstep_probe import NS, LockstepProbe, SensorSet
from wmm_sim.process_graph import RosGraph

ARM, TAU, MOTION, PERR = (topics.ARM_JOINT_VELOCITY_CMD, topics.BASE_WHEEL_TORQUE_CMD,
                          topics.PLATFORM_MOTION, topics.PLATFORM_ERROR)
MANIP, PLAT = topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER
ERROR, WARN, OK = DiagnosticStatus.ERROR, DiagnosticStatus.WARN, DiagnosticStatus.OK
DT_NS = 10_000_000                 # 100 Hz stamps
TIMEOUT_S = 0.05                   # input_timeout_s of the rig's controllers
ZERO_WITHIN_NS = 50_000_000        # the requirement: motors zero within 50 ms (of stamps)
CTRL_PARAMS = {'profile': 'production', 'trigger': 'synced', 'input_timeout_s': TIMEOUT_S,
               'control_rate_hz': 100.0}
CTRL_LIMITS = params.load_profile('production').limits
REPO = Path(__file__).resolve().parents[2]
RECORDED = [ARM, TAU, MOTION, PERR, topics.DIAGNOSTICS, topics.TRACKING_ERROR, topics.JOINT_STATES,
            topics.WHEEL_ENCODERS]
_epochs = itertools.count()


def new_run_start() -> int:
    """A stamp below every stamp used before: both controllers restart on it (fresh maths state)."""
    return (80_000 - 100 * next(_epochs)) * NS


def trajectory(n: int, t0: int) -> List[tuple]:
    """(stamp, SensorSet) of a plausible weld: arm near the good posture, platform at ~7.5 mm/s."""
    out = []
    for k in range(n):
        t = k * DT_NS / NS
        ang = 0.0075 / 0.1 * t                  # wheel angle at ~7.5 mm/s (r ~ 0.1 m)
        ticks = round(ang / (2 * math.pi) * 4096)
        out.append((t0 + k * DT_NS, SensorSet(
            e=(0.004 * math.cos(5 * t), 0.006 - 0.01 * t, -0.1 + 0.2 * t),
            theta=(math.pi / 4 + 0.03 * math.sin(4 * t), math.pi / 2 - 0.02 * t, -math.pi / 4 + 0.05 * t),
            ticks=(ticks, ticks))))
    return out


def is_zero(msg) -> bool:
    if hasattr(msg, 'velocity'):
        return bool(msg.safe_stop) and all(v == 0.0 for v in msg.velocity)
    return bool(msg.safe_stop) and msg.right_torque == 0.0 and msg.left_torque == 0.0


def is_live(msg) -> bool:
    """A real (not safe-stop) command, finite and not all zero."""
    vals = list(msg.velocity) if hasattr(msg, 'velocity') else [msg.right_torque, msg.left_torque]
    return (not msg.safe_stop) and all(math.isfinite(v) for v in vals) and any(v != 0.0 for v in vals)


def zero_latency_ns(by_stamp: Dict[int, object], t_fault: int, t_detectable: int, t_end: int) -> int:
    """Stamp distance from the moment a fault is detectable to the first command of the zero run
    that lasts until ``t_end`` (the fault still present); the commands looked at are those stamped
    in [t_fault (the fault's first stamp), t_end].

    Why stamps and not wall time: in lockstep the graph runs on sim time (the stamps); a command's
    stamp is the instant it is applied to the motors, so this is the logical, deterministic latency
    the robot would see at the same control rate -- independent of how busy this machine is. A value
    <= 0 means zero was commanded no later than the fault became detectable (e.g. a missing input is
    given up on at the first step without it)."""
    stamps = sorted(t for t in by_stamp if t_fault <= t <= t_end)
    assert stamps and stamps[-1] == t_end, f'no command stamped {t_end / NS:.3f} s'
    zero_at = None
    for t in reversed(stamps):
        if not is_zero(by_stamp[t]):
            break
        zero_at = t
    assert zero_at is not None, (f'command at {t_end / NS:.3f} s (fault present) is not zero: '
                                 f'{by_stamp[t_end]}')
    return zero_at - t_detectable


def assert_zero_within_50ms(by_stamp, t_fault: int, t_detectable: int, t_end: int) -> int:
    lat = zero_latency_ns(by_stamp, t_fault, t_detectable, t_end)
    assert lat <= ZERO_WITHIN_NS, f'motors zero {lat / 1e6:.1f} ms (of stamps) after the fault was detectable'
    return lat


# ---------------------------------------------------------------------------------------------- bags
def typestore():
    """rosbags' Jazzy typestore plus the committed wmm_msgs definitions."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    extra = {}
    for f in sorted((REPO / 'wmm_msgs' / 'msg').glob('*.msg')):
        extra.update(get_types_from_msg(f.read_text(), f'wmm_msgs/msg/{f.stem}'))
    store.register(extra)
    return store


def read_bag_everything(bag: Path, scratch: Path) -> int:
    """Open ``bag`` with rosbags and deserialize every message; returns the message count.

    A closed bag is read as is. One still being written (or killed: no footer/summary yet) is
    first copied by wmm_sim.bag.repair (what ``ros2 bag reindex`` does) -- its healthy part, every
    record the recorder had flushed -- and the copy is read by rosbags."""
    from rosbags.rosbag2 import Reader
    from wmm_sim.bag import repair
    bag = Path(bag)
    target = bag
    magic = b'\x89MCAP0\r\n'
    closed = (bag / 'metadata.yaml').is_file() and all(
        f.stat().st_size >= 8 and f.read_bytes()[-8:] == magic for f in bag.glob('*.mcap'))
    if not closed:
        target = scratch / f'{bag.name}_repaired_{time.monotonic_ns()}'
        repair(bag, target)
    store = typestore()
    n = 0
    with Reader(target) as rb:
        for conn, _t, raw in rb.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            n += 1
    return n


# ---------------------------------------------------------------------------------------------- rig
class Rig:
    """Both controllers (processes, lockstep) + a recorder process, driven by a LockstepProbe that
    plays the sim. Shared by the controller-side rows of the matrix (one start-up for all of them)."""

    def __init__(self, rclpy, tmp: Path):
        self.tmp = Path(tmp)
        self.graph = RosGraph(self.tmp / 'logs')
        self.node = rclpy.create_node('wmm_fault_matrix_probe')
        self.probe = LockstepProbe(self.node)
        self.killed: List[object] = []          # processes killed on purpose
        self.bags: List[Path] = []
        try:
            self.ctrl = {exe: self.start_controller(exe) for exe in (MANIP, PLAT)}
            self.recorder = self.start_recorder()
            self.probe.wait_connected(report=self.report)
            self.probe.warm_up(new_run_start(), SensorSet(e=(0.004, 0.006, -0.1)), report=self.report)
        except BaseException:
            # the fixture's teardown never runs when set-up fails: never leave processes behind
            self.graph.stop_all()
            self.node.destroy_node()
            raise

    def report(self) -> str:
        """What a failed wait shows: every node's log (RosGraph.report) after the DDS graph as this
        probe sees it: for each recorded topic, its publishers and subscribers by node name, with the
        killed nodes' ghosts (their endpoints live until the lease expires) beside their successors."""
        lines = ['DDS graph seen by the probe (topic: publishers | subscribers):']
        for topic in sorted(set(RECORDED) - {topics.DIAGNOSTICS}):
            try:
                pubs = sorted(i.node_name for i in self.node.get_publishers_info_by_topic(topic))
                subs = sorted(i.node_name for i in self.node.get_subscriptions_info_by_topic(topic))
                lines.append(f'  {topic}: {", ".join(pubs) or "-"} | {", ".join(subs) or "-"}')
            except Exception as exc:  # noqa: BLE001 - the report must not fail
                lines.append(f'  {topic}: graph query failed: {exc}')
        return '\n'.join(lines) + '\n' + self.graph.report()

    def wait_gone(self, name: str, timeout: float = 30.0) -> None:
        """Until no node called ``name`` is left in the DDS graph: a node killed with SIGKILL lives on
        as a ghost until its participant's lease (5 s, the loopback profile) expires in every peer.

        Why before a replacement starts: a replacement started while its ghost lived (the same
        participant index, so the same locators, as the lowest free one) was, in 3 of 86 module runs
        here (2 with shared memory, 1 UDP only), deaf to a new sim's or the other controller's topics
        for 60 s, every link matched on both sides (3171c26's 'publishers matched/discovered'); the
        matrix checks that a node restarted after its crash rejoins, not Fast DDS under a ghost of the
        same name (0 of 40 module runs failed with this wait: suggestive, not proof)."""
        assert not self._wait_left({name}, timeout), (
            f'the killed {name} is still in the DDS graph after {timeout} s\n' + self.report())

    def _wait_left(self, names, timeout: float) -> set:
        """Spin until none of the nodes ``names`` is in the DDS graph, at most ``timeout`` s; those left."""
        deadline = time.monotonic() + timeout
        while names & set(self.node.get_node_names()) and time.monotonic() < deadline:
            self.probe.spin_once(0.1)
        return names & set(self.node.get_node_names())

    def start_controller(self, exe: str):
        self.wait_gone(exe)
        return self.graph.start('wmm_control', exe, name=exe, params=CTRL_PARAMS)

    def start_recorder(self):
        self.wait_gone(topics.RECORDER)
        bag = self.tmp / f'bag_{len(self.bags)}'
        self.bags.append(bag)
        return self.graph.start('wmm_sim', 'recorder', name=topics.RECORDER,
                                params={'output': str(bag), 'topics': RECORDED, 'report_period_s': 0.2,
                                        'flush_period_s': 0.1})

    def close(self, ghost_timeout: float = 30.0):
        """Stop everything, then wait (bounded) until the SIGKILLed nodes have left the DDS graph:
        their endpoints live on until the participant lease expires, and the next test module of
        the session must not count a ghost subscriber as a match."""
        try:
            self.graph.stop_all()
            left = self._wait_left({topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER, topics.RECORDER,
                                    topics.SIM}, ghost_timeout)
            if left:
                print(f'fault matrix: ghost node(s) {sorted(left)} still in the DDS graph after {ghost_timeout} s')
        finally:
            self.node.destroy_node()

    def rejoin(self, timeout: float = 30.0) -> None:
        """Warm up a new run after a (re)start: re-publish a step's set (repeats are ignored by the
        controllers) until both answer it, until both answer live commands three times in a row."""
        import time as _time
        deadline = _time.monotonic() + timeout
        good = 0
        for t, s in trajectory(3000, new_run_start()):
            while not self.probe.has(t):
                assert _time.monotonic() < deadline, 'no answer after the restart\n' + self.report()
                self.probe.publish(t, s)
                end = _time.monotonic() + 0.5
                while not self.probe.has(t) and _time.monotonic() < end:
                    self.probe.spin_once(0.01)
            out = {o: self.probe.by_stamp[o][t] for o in (ARM, TAU)}
            good = good + 1 if (is_live(out[ARM]) and is_live(out[TAU])) else 0
            if good >= 3:
                return

    # -- driving ------------------------------------------------------------------------------------
    def step(self, t, s, outputs=(ARM, TAU, MOTION), timeout=15.0):
        return self.probe.step(t, s, outputs, timeout=timeout, report=self.report)

    def wait(self, t, outputs=(ARM, TAU, MOTION), timeout=15.0):
        return self.probe.wait(t, outputs, timeout=timeout, report=self.report)

    def run_good(self, runs, outputs=(ARM, TAU, MOTION)):
        out = None
        for t, s in runs:
            out = self.step(t, s, outputs)
        return out

    def status(self, node, pred, since, timeout=15.0):
        return self.probe.wait_status(node, pred, since=since, timeout=timeout, report=self.report)

    def mark(self) -> int:
        return len(self.probe.diagnostics)

    def fault_named(self, node: str, since: int, *words: str, levels=(ERROR,)):
        """The first status of ``node`` since ``since`` at one of ``levels`` whose message has all ``words``."""
        return self.status(node, lambda st: st.level in levels and all(w in st.message for w in words), since)

    def call(self, srv_type, name, request, timeout=15.0):
        """An idempotent service call (parameters, e-stop reset): re-sent if the response is lost."""
        from wmm_test_support.graph_probe import call_idempotent
        client = self.node.create_client(srv_type, name)
        try:
            return call_idempotent(client, request, timeout, lambda dt: self.probe.spin_once(dt), name,
                                   self.report)
        finally:
            self.node.destroy_client(client)

    def set_params(self, node_name: str, values: dict):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self.call(SetParameters, f'/{node_name}/set_parameters', req).results

    def get_params(self, node_name: str, names: Sequence[str]):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        res = self.call(GetParameters, f'/{node_name}/get_parameters', GetParameters.Request(names=list(names)))
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}

    def reset_estop(self, nodes=(MANIP, PLAT)) -> str:
        """Reset the e-stop as the operator does (``ros2 run wmm_control estop_reset``: each controller's
        own ~/estop_reset, once); both must report the reset in their diagnostics. Returns the tool's output."""
        import subprocess
        from wmm_sim.process_graph import executable_path
        since = self.mark()
        res = subprocess.run([str(executable_path('wmm_control', 'estop_reset')), *nodes, '--timeout', '30'],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stdout + res.stderr + self.report()
        for n in nodes:
            self.status(n, lambda st: 'e-stop reset' in st.message, since, timeout=10.0)
        return res.stdout

    def reset_latch(self, nodes=(MANIP, PLAT)) -> list:
        """Each controller's ~/estop_reset once (it clears a latched fault too); the responses' messages."""
        from std_srvs.srv import Trigger
        out = []
        for n in nodes:
            res = self.call(Trigger, topics.estop_reset_service(n), Trigger.Request())
            assert res.success, res.message
            out.append(res.message)
        return out

    # -- invariants ---------------------------------------------------------------------------------
    def check_invariants(self):
        """Survivors alive without a traceback; every bag so far readable with rosbags."""
        check_processes(self.graph, self.killed)
        counts = {b.name: read_bag_everything(b, self.tmp) for b in self.bags}
        assert all(n > 0 for n in counts.values()), counts
        return counts


def check_processes(graph: RosGraph, killed: Iterable = ()) -> None:
    killed = list(killed)
    for p in graph.processes:
        if not any(p is k for k in killed):
            assert p.alive(), f'{p.label} died (exit {p.popen.returncode})\n' + graph.report()
        assert 'Traceback' not in p.log(), f'traceback in the log of {p.label}:\n{p.log()[-3000:]}'


def wait_for(pred, timeout: float, spin, what: str, report=None) -> None:
    from wmm_test_support.graph_probe import wait_until
    wait_until(pred, timeout, spin, what, on_timeout=report)
