"""Both controller nodes as processes in lockstep (trigger: synced), driven by the test as the sim would.

One pair of processes serves the whole module (starting them is the expensive part); every test starts
a new run with sensor stamps lower than any before, which restarts both nodes (fresh maths state), so
the tests do not depend on each other. The reference is H1's pure maths on the same inputs.
"""
import itertools
import math
import subprocess

import pytest

from wmm_control import params, topics
from wmm_control.estimation import PlatformMotionEstimator
from wmm_control.manipulator_controller import ManipulatorController
from wmm_test_support.lockstep_probe import NS, LockstepProbe, SensorSet
from wmm_control.sliding_mode import PlatformController
from wmm_sim.process_graph import RosGraph, executable_path
from wmm_test_support.graph_probe import GraphProbe, call_idempotent

pytestmark = pytest.mark.graph

ARM, TAU, MOTION, PERR = (topics.ARM_JOINT_VELOCITY_CMD, topics.BASE_WHEEL_TORQUE_CMD,
                          topics.PLATFORM_MOTION, topics.PLATFORM_ERROR)
MANIP, PLAT = topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER
RATE_HZ = 100.0
DT_NS = 10_000_000
TIMEOUT_S = 0.05
TOL = 1e-9
_epochs = itertools.count()


def new_run_start() -> int:
    """A stamp below every stamp used before in this module: both nodes restart on it."""
    return (50_000 - 100 * next(_epochs)) * NS


class Loop:
    def __init__(self, graph, probe, profile):
        self.graph, self.probe, self.profile = graph, probe, profile

    def step(self, t, s, outputs=(ARM, TAU, MOTION)):
        return self.probe.step(t, s, outputs, timeout=15.0, report=self.graph.report)

    def wait(self, t, outputs=(ARM, TAU, MOTION)):
        return self.probe.wait(t, outputs, timeout=15.0, report=self.graph.report)

    def status(self, node, pred, since):
        return self.probe.wait_status(node, pred, since=since, timeout=15.0, report=self.graph.report)

    def reset(self, nodes=(MANIP, PLAT)):
        """Each controller's ~/estop_reset (what `ros2 run wmm_control estop_reset` calls): the explicit
        reset that clears a latched fault (issue 14, finding 2). Returns the responses' messages."""
        from std_srvs.srv import Trigger
        from wmm_test_support.graph_probe import call_idempotent
        out = []
        for n in nodes:
            client = self.probe.node.create_client(Trigger, topics.estop_reset_service(n))
            try:
                res = call_idempotent(client, Trigger.Request(), 15.0, self.probe.spin_once, n, self.graph.report)
                assert res.success, res.message
                out.append(res.message)
            finally:
                self.probe.node.destroy_client(client)
        return out


@pytest.fixture(scope='module')
def loop(rclpy_session, tmp_path_factory):
    graph = RosGraph(tmp_path_factory.mktemp('lockstep_logs'))
    node = rclpy_session.create_node('wmm_test_lockstep_probe')
    try:
        for exe in (MANIP, PLAT):
            graph.start('wmm_control', exe, name=exe, params={
                'profile': 'production', 'trigger': 'synced', 'input_timeout_s': TIMEOUT_S,
                'control_rate_hz': RATE_HZ})
        probe = LockstepProbe(node)
        probe.wait_connected(report=graph.report)
        probe.warm_up(100_000 * NS, SensorSet(e=(0.004, 0.006, -0.1)), report=graph.report)
        yield Loop(graph, probe, params.load_profile('production'))
    finally:
        node.destroy_node()
        graph.stop_all()


def trajectory(n, t0):
    """A moving, plausible sensor sequence: arm near the good posture, platform at ~7.5 mm/s, turning."""
    g = params.load_profile('production').geometry
    tpr = 4096
    out = []
    for k in range(n):
        t = k * DT_NS / NS
        v, w = 0.0075 + 0.002 * math.sin(3 * t), 0.02 * math.cos(2 * t)
        ang_r = (v + g.b * w) / g.r * t
        ang_l = (v - g.b * w) / g.r * t
        out.append((t0 + k * DT_NS, SensorSet(
            e=(0.004 * math.cos(5 * t), 0.006 - 0.01 * t, -0.1 + 0.2 * t),
            theta=(math.pi / 4 + 0.03 * math.sin(4 * t), math.pi / 2 - 0.02 * t, -math.pi / 4 + 0.05 * t),
            ticks=(round(ang_r / (2 * math.pi) * tpr), round(ang_l / (2 * math.pi) * tpr)),
            ticks_per_rev=tpr)))
    return out


class Reference:
    """The pure maths on the same inputs, wired as Fig. 8 (feedback from the previous stamp)."""

    def __init__(self, profile, arm_feedback=True, motion_feedback=True):
        self.mc = ManipulatorController(profile)
        self.pc = PlatformController(profile)
        self.est = PlatformMotionEstimator.from_profile(profile)
        self.prev = None
        self.motion = (0.0, 0.0)
        self.rates = (0.0, 0.0, 0.0)
        self.arm_feedback, self.motion_feedback = arm_feedback, motion_feedback

    def step(self, t, s, motion_fb=None, rates_fb=None):
        dt = (t - self.prev) / NS if self.prev is not None else 1.0 / RATE_HZ
        v, w = self.est.update(s.ticks[0], s.ticks[1], s.ticks_per_rev, t / NS)
        motion = self.motion if motion_fb is None else motion_fb
        rates = self.rates if rates_fb is None else rates_fb
        if not self.motion_feedback:
            motion = (0.0, 0.0)
        if not self.arm_feedback:
            rates = (0.0, 0.0, 0.0)
        m = self.mc.step(s.e, s.theta, motion[0], motion[1], dt)
        p = self.pc.step(s.theta, rates, v, w, dt)
        self.est.set_torque(p.tau_rw, p.tau_lw)
        self.prev, self.motion, self.rates = t, (v, w), tuple(m.theta_dot)
        return m, p, (v, w)


def close(a, b, tol=TOL):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def test_outputs_equal_the_pure_maths_step_by_step(loop):
    t0 = new_run_start()
    ref = Reference(loop.profile)
    n_checked = 0
    for t, s in trajectory(40, t0):
        out = loop.step(t, s, (ARM, TAU, MOTION, PERR))
        m, p, (v, w) = ref.step(t, s)
        arm, tau, mot, perr = out[ARM], out[TAU], out[MOTION], out[PERR]
        assert not arm.safe_stop and not tau.safe_stop, loop.graph.report()
        assert close(arm.velocity, m.theta_dot), (t, list(arm.velocity), m.theta_dot)
        assert (arm.saturated, arm.near_singular) == (m.saturated, m.near_singular)
        assert close((tau.right_torque, tau.left_torque), (p.tau_rw, p.tau_lw)), (t, tau, p)
        assert tau.saturated == p.saturated
        assert close((mot.v, mot.w), (v, w)) and mot.valid and not mot.safe_stop
        assert close((perr.e4, perr.e5, perr.e6, perr.e4_dot, perr.e5_dot, perr.e6_dot, perr.s1, perr.s2,
                      perr.psi), (p.e4, p.e5, p.e6, p.e4_dot, p.e5_dot, p.e6_dot, p.s1, p.s2, p.psi))
        n_checked += 1
    assert n_checked == 40
    # the sequence really moves: a test on constant outputs would prove little
    assert max(abs(x) for x in m.theta_dot) > 1e-4 and abs(v) > 1e-3


def test_fig8_wiring_each_output_feeds_the_other_controller(loop):
    # the wiring by node name: endpoint info names a node only once its participant's node names
    # are discovered (before that: _NODE_NAME_UNKNOWN_), so wait for exactly these names
    probe = GraphProbe(loop.probe.node, loop.probe.executor)
    probe.wait_for_endpoints(MOTION, publishers={PLAT}, subscribers={MANIP}, graph=loop.graph)
    probe.wait_for_endpoints(ARM, publishers={MANIP}, subscribers={PLAT}, graph=loop.graph)
    # values: each node's command at t_k is the maths fed with the OTHER node's output stamped t_{k-1}
    t0 = new_run_start()
    ref = Reference(loop.profile)
    no_motion = Reference(loop.profile, motion_feedback=False)
    no_rates = Reference(loop.profile, arm_feedback=False)
    prev_out = None
    diff_arm = diff_tau = 0.0
    for t, s in trajectory(30, t0):
        out = loop.step(t, s)
        fb_m = fb_r = None
        if prev_out is not None:   # what the nodes really published one stamp before
            fb_m = (prev_out[MOTION].v, prev_out[MOTION].w)
            fb_r = tuple(prev_out[ARM].velocity)
        m, p, _ = ref.step(t, s, fb_m, fb_r)
        assert close(out[ARM].velocity, m.theta_dot) and close(
            (out[TAU].right_torque, out[TAU].left_torque), (p.tau_rw, p.tau_lw)), loop.graph.report()
        m0, _, _ = no_motion.step(t, s)
        _, p0, _ = no_rates.step(t, s)
        diff_arm = max(diff_arm, max(abs(a - b) for a, b in zip(out[ARM].velocity, m0.theta_dot)))
        diff_tau = max(diff_tau, abs(out[TAU].right_torque - p0.tau_rw), abs(out[TAU].left_torque - p0.tau_lw))
        prev_out = out
    # without the feedback the results would differ: the nodes really consume each other's output
    assert diff_arm > 1e-6 and diff_tau > 1e-6, (diff_arm, diff_tau)


def test_each_stamp_is_computed_exactly_once(loop):
    t0 = new_run_start()
    runs = trajectory(4, t0)
    loop.step(*runs[0])
    t1, s1 = runs[1]
    loop.probe.publish(t1, s1)
    loop.probe.publish(t1, s1)          # the whole set again
    loop.probe.publish(t1, s1, skip=(topics.TRACKING_ERROR,))   # and a partial repeat
    loop.wait(t1)
    loop.step(*runs[2])
    loop.step(*runs[3])
    for topic in (ARM, TAU, MOTION):
        counts = loop.probe.counts[topic]
        assert [counts.get(t, 0) for t, _ in runs] == [1, 1, 1, 1], topic


def test_stale_input_gives_zero_command_error_and_recovers(loop):
    t0 = new_run_start()
    runs = trajectory(22, t0)
    for t, s in runs[:4]:
        assert not loop.step(t, s)[TAU].safe_stop
    since = len(loop.probe.diagnostics)
    # the encoders go silent for longer than input_timeout_s (stamps: 10 ms apart, timeout 50 ms);
    # the other sensors move on (a stamp is given up on only once a later one has arrived)
    for t, s in runs[4:12]:
        loop.probe.publish(t, s, skip=(topics.WHEEL_ENCODERS,))
    t_last = runs[10][0]
    out = loop.wait(t_last, (TAU,))
    assert out[TAU].safe_stop and (out[TAU].right_torque, out[TAU].left_torque) == (0.0, 0.0)
    st = loop.status(PLAT, lambda st: st.level == b'\x02' and topics.WHEEL_ENCODERS in st.message, since)
    assert 'stale' in st.message
    # good input again -> the fault stays latched (issue 14, finding 2) ...
    out = loop.step(*runs[12])
    assert out[TAU].safe_stop and out[TAU].right_torque == 0.0
    loop.status(PLAT, lambda st: 'latched' in st.message and topics.WHEEL_ENCODERS in st.message, since)
    # ... until the explicit reset: commands resume (from rest), diagnostics leave ERROR
    loop.reset()
    since = len(loop.probe.diagnostics)
    for t, s in runs[13:19]:
        out = loop.step(t, s)
    assert not out[TAU].safe_stop and not out[ARM].safe_stop, loop.probe.latest_status(PLAT).message
    assert out[TAU].right_torque != 0.0
    loop.status(PLAT, lambda st: st.level != b'\x02', since)


@pytest.mark.parametrize('bad', ['nan_error', 'inf_joint', 'out_of_range_error', 'zero_ticks_per_rev'])
def test_bad_values_give_zero_command_error_and_recover(loop, bad):
    t0 = new_run_start()
    runs = trajectory(10, t0)
    for t, s in runs[:3]:
        loop.step(t, s)
    t, s = runs[3]
    th = s.theta
    bad_set = {
        'nan_error': SensorSet(e=(math.nan, 0.0, 0.0), theta=th, ticks=s.ticks),
        'inf_joint': SensorSet(e=s.e, theta=(th[0], math.inf, th[2]), ticks=s.ticks),
        'out_of_range_error': SensorSet(e=(0.0, 5.0, 0.0), theta=th, ticks=s.ticks),
        'zero_ticks_per_rev': SensorSet(e=s.e, theta=th, ticks=s.ticks, ticks_per_rev=0),
    }[bad]
    since = len(loop.probe.diagnostics)
    out = loop.step(t, bad_set)
    expect_arm_stop = bad != 'zero_ticks_per_rev'      # the arm does not read the encoders
    assert out[TAU].safe_stop and (out[TAU].right_torque, out[TAU].left_torque) == (0.0, 0.0)
    assert out[ARM].safe_stop == expect_arm_stop
    if expect_arm_stop:
        assert list(out[ARM].velocity) == [0.0, 0.0, 0.0]
        loop.status(MANIP, lambda st: st.level == b'\x02', since)
    topic = topics.WHEEL_ENCODERS if bad == 'zero_ticks_per_rev' else (
        topics.JOINT_STATES if bad == 'inf_joint' else topics.TRACKING_ERROR)
    loop.status(PLAT, lambda st: st.level == b'\x02' and topic in st.message, since)
    out = loop.step(*runs[4])                  # latched (finding 2) ...
    assert out[TAU].safe_stop
    loop.reset()                               # ... until the reset
    for t, s in runs[5:10]:
        out = loop.step(t, s)
    assert not out[TAU].safe_stop and not out[ARM].safe_stop


def test_tracking_error_invalid_zeroes_the_arm_command(loop):
    t0 = new_run_start()
    runs = trajectory(8, t0)
    for t, s in runs[:2]:
        assert not loop.step(t, s)[ARM].safe_stop
    t, s = runs[2]
    since = len(loop.probe.diagnostics)
    out = loop.step(t, SensorSet(e=s.e, valid=False, theta=s.theta, ticks=s.ticks))
    assert out[ARM].safe_stop and list(out[ARM].velocity) == [0.0, 0.0, 0.0]
    assert out[TAU].safe_stop
    st = loop.status(MANIP, lambda st: st.level == b'\x02', since)
    assert 'valid = false' in st.message
    assert loop.step(*runs[3])[ARM].safe_stop          # contact again: latched until the reset
    loop.reset()
    for t, s in runs[4:8]:
        out = loop.step(t, s)
    assert not out[ARM].safe_stop and any(v != 0.0 for v in out[ARM].velocity)


def test_estop_latches_until_reset(loop):
    from std_srvs.srv import Trigger
    t0 = new_run_start()
    runs = trajectory(12, t0)
    for t, s in runs[:2]:
        assert not loop.step(t, s)[ARM].safe_stop
    since = len(loop.probe.diagnostics)
    loop.probe.estop(True)
    for name in (MANIP, PLAT):
        loop.status(name, lambda st: st.level == b'\x02' and 'e-stop' in st.message, since)
    loop.probe.estop(False)            # releasing the button does not clear the latch
    for t, s in runs[2:6]:
        out = loop.step(t, s)
        assert out[ARM].safe_stop and out[TAU].safe_stop
        assert list(out[ARM].velocity) == [0.0, 0.0, 0.0] and out[TAU].right_torque == 0.0
    since = len(loop.probe.diagnostics)
    # what the operator runs: one command, each controller's own ~/estop_reset, one line per node
    res = subprocess.run([str(executable_path('wmm_control', 'estop_reset')), '--timeout', '30'],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert f'{MANIP}: ok: e-stop cleared' in res.stdout and f'{PLAT}: ok: e-stop cleared' in res.stdout, res.stdout
    for name in (MANIP, PLAT):
        loop.status(name, lambda st: 'e-stop reset' in st.message, since)
    # a second call is harmless and says so
    client = loop.probe.node.create_client(Trigger, topics.estop_reset_service(MANIP))
    try:   # a reset is idempotent: re-sent until its response arrives (a response lost to discovery)
        result = call_idempotent(client, Trigger.Request(), 15.0, loop.probe.spin_once, 'the e-stop reset',
                                 loop.graph.report)
        assert result.success and result.message == 'e-stop was not latched'
    finally:
        loop.probe.node.destroy_client(client)
    for t, s in runs[6:10]:
        out = loop.step(t, s)
    assert not out[ARM].safe_stop and not out[TAU].safe_stop


def test_estop_reset_names_a_node_that_does_not_answer():
    res = subprocess.run([str(executable_path('wmm_control', 'estop_reset')), 'no_such_controller',
                          '--timeout', '1'], capture_output=True, text=True, timeout=60)
    assert res.returncode == 1 and 'Traceback' not in res.stdout + res.stderr
    assert 'no_such_controller: FAILED: no service /no_such_controller/estop_reset within 1 s' in res.stdout
    bad = subprocess.run([str(executable_path('wmm_control', 'estop_reset')), '--timeout', '0'],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and '--timeout must be > 0' in bad.stderr


def test_a_stalled_lockstep_step_is_answered_safely_after_a_wall_clock_wait(loop):
    """The sim waits for our answer but one sensor never comes: no deadlock, a safe answer + ERROR."""
    t0 = new_run_start()
    runs = trajectory(9, t0)
    for t, s in runs[:2]:
        loop.step(t, s)
    t, s = runs[2]
    since = len(loop.probe.diagnostics)
    loop.probe.publish(t, s, skip=(topics.WHEEL_ENCODERS,))
    out = loop.wait(t, (ARM, TAU))
    assert out[TAU].safe_stop and not out[ARM].safe_stop     # the arm does not need the encoders
    st = loop.status(PLAT, lambda st: st.level == b'\x02' and topics.WHEEL_ENCODERS in st.message, since)
    assert 'wall' in st.message
    loop.reset()                               # a fault latches (issue 14, finding 2)
    for t, s in runs[3:9]:
        out = loop.step(t, s)
    assert not out[TAU].safe_stop and not out[ARM].safe_stop
