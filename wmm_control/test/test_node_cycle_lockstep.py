"""The weld-cycle gate (require_cycle: true) of both controller processes in lockstep: the probe plays
the sim and the weld supervisor (CycleCommand on /wmm/cycle stamped t_{k-1}, as the shared design
says). Disabled = zero commands without safe_stop and an OK 'idle' status; enabling ramps from rest;
a fault latches until a NEW cycle_id re-arms it."""
import itertools

import pytest

from wmm_control import topics
from wmm_test_support.lockstep_probe import NS, LockstepProbe, SensorSet
from wmm_sim.process_graph import RosGraph

import sys  # noqa: E402
from pathlib import Path  # noqa: E402
sys.path.insert(0, str(Path(__file__).parent))
from test_node_lockstep import ARM, DT_NS, MANIP, MOTION, PLAT, RATE_HZ, TAU, TIMEOUT_S, trajectory  # noqa: E402

pytestmark = pytest.mark.graph
OK = b'\x00'
_epochs = itertools.count()


def new_run_start() -> int:
    return (60_000 - 100 * next(_epochs)) * NS


class Gated:
    def __init__(self, graph, probe):
        self.graph, self.probe = graph, probe

    def step(self, t, s, enable=True, cycle_id=1):
        """The supervisor's CycleCommand of t_{k-1}, then the sensor set of t_k; the outputs of t_k."""
        if enable is not None:
            self.probe.cycle(t - DT_NS, enable, cycle_id)
        return self.probe.step(t, s, (ARM, TAU, MOTION), timeout=15.0, report=self.graph.report)

    def status(self, node, pred, since):
        return self.probe.wait_status(node, pred, since=since, timeout=15.0, report=self.graph.report)


@pytest.fixture(scope='module')
def gated(rclpy_session, tmp_path_factory):
    graph = RosGraph(tmp_path_factory.mktemp('cycle_logs'))
    node = rclpy_session.create_node('wmm_test_cycle_probe')
    try:
        for exe in (MANIP, PLAT):
            graph.start('wmm_control', exe, name=exe, params={
                'profile': 'production', 'trigger': 'synced', 'input_timeout_s': TIMEOUT_S,
                'control_rate_hz': RATE_HZ, 'require_cycle': True})
        probe = LockstepProbe(node)
        probe.wait_connected(report=graph.report)
        probe.spin_until(lambda: probe.pub_cycle.get_subscription_count() >= 2, 30.0, 'the cycle readers',
                         graph.report)
        g = Gated(graph, probe)
        # warm-up (stamps above every run's): enabled until both answer with live commands
        t, good = 100_000 * NS, 0
        while good < 3:
            out = g.step(t, SensorSet(e=(0.004, 0.006, -0.1)))
            good = good + 1 if (not out[ARM].safe_stop and not out[TAU].safe_stop
                                and any(v != 0.0 for v in out[ARM].velocity)) else 0
            t += DT_NS
            assert t < 100_000 * NS + 2000 * DT_NS, graph.report()
        yield g
    finally:
        node.destroy_node()
        graph.stop_all()


def live(out):
    return (not out[ARM].safe_stop and not out[TAU].safe_stop and any(v != 0.0 for v in out[ARM].velocity)
            and (out[TAU].right_torque, out[TAU].left_torque) != (0.0, 0.0))


def still(out):
    return (list(out[ARM].velocity) == [0.0, 0.0, 0.0] and (out[TAU].right_torque, out[TAU].left_torque)
            == (0.0, 0.0))


def test_disabled_is_idle_enable_moves_from_rest_disable_holds(gated):
    runs = trajectory(60, new_run_start())
    since = len(gated.probe.diagnostics)
    out = gated.step(*runs[0], enable=None)           # first stamp of a run: no cycle = disabled
    assert still(out) and not out[ARM].safe_stop and not out[TAU].safe_stop
    for n in (MANIP, PLAT):
        gated.status(n, lambda st: st.level == OK and st.message.startswith('idle'), since)
    first = gated.step(*runs[1])                      # enabled from t_1 on: starts from rest
    assert still(first) and not first[ARM].safe_stop
    for t, s in runs[2:40]:
        out = gated.step(t, s)
    assert live(out), gated.graph.report()
    since = len(gated.probe.diagnostics)
    out = gated.step(*runs[40], enable=False)
    assert still(out) and not out[ARM].safe_stop and not out[TAU].safe_stop
    for n in (MANIP, PLAT):
        gated.status(n, lambda st: st.level == OK and 'enable = false' in st.message, since)


def test_a_fault_stays_latched_in_the_same_cycle_and_a_new_cycle_id_rearms(gated):
    runs = trajectory(90, new_run_start())
    gated.step(*runs[0], enable=None)
    for t, s in runs[1:30]:
        out = gated.step(t, s, cycle_id=7)
    assert live(out)
    t, s = runs[30]
    since = len(gated.probe.diagnostics)
    out = gated.step(t, SensorSet(e=s.e, valid=False, theta=s.theta, ticks=s.ticks), cycle_id=7)
    assert out[ARM].safe_stop and out[TAU].safe_stop
    for t, s in runs[31:36]:                          # contact back, same weld goal: still latched
        out = gated.step(t, s, cycle_id=7)
        assert still(out) and (out[ARM].safe_stop or out[TAU].safe_stop)
    gated.status(MANIP, lambda st: 'latched' in st.message and topics.TRACKING_ERROR in st.message, since)
    for t, s in runs[36:80]:                          # the supervisor accepted a new goal: re-armed
        out = gated.step(t, s, cycle_id=8)
    assert live(out), gated.graph.report()
