"""Issue 14, controller side, in-process (the nodes' subscription callbacks called directly, no DDS):
one machine state (each controller obeys the other's safe_stop, the motion feedback carries validity),
the fault latch with its reset, the resume ramp, the e-stop latch rules and the weld-cycle gate."""
import sys
import time
from pathlib import Path

import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from wmm_msgs.msg import CycleCommand, JointVelocityCommand, PlatformMotion

from wmm_control import params, topics
from wmm_control.nodes.common import ERROR, OK
from wmm_control.nodes.manipulator_controller import ManipulatorControllerNode
from wmm_control.nodes.platform_controller import PlatformControllerNode
from wmm_control.validity import invalid_joint_values

sys.path.insert(0, str(Path(__file__).parent))
from test_node_arrival_order import DT, NS, Capture, _stamped, make, sensors  # noqa: E402

T0 = 1000 * NS


def arm_cmd(k, safe_stop=False, rates=(0.01, -0.02, 0.005)):
    m = JointVelocityCommand(safe_stop=safe_stop)
    m.velocity = [0.0, 0.0, 0.0] if safe_stop else list(rates)
    return _stamped(m, T0 + k * DT)


def motion(k, valid=True, safe_stop=False):
    return _stamped(PlatformMotion(v=0.0075, w=0.001, valid=valid, safe_stop=safe_stop), T0 + k * DT)


def cycle(k, enable=True, cycle_id=1):
    return _stamped(CycleCommand(enable=enable, cycle_id=cycle_id, v_r=0.0075, phase='weld'), T0 + k * DT)


def platform_step(cb, k, fb=None, enc_ticks_per_rev=None, theta=None, enc_valid=True):
    t, te, js, enc = sensors(k)
    if theta is not None:
        js.position = list(theta)
    if enc_ticks_per_rev is not None:
        enc.ticks_per_rev = enc_ticks_per_rev
    enc.valid = enc_valid
    if fb is not None:
        cb[topics.ARM_JOINT_VELOCITY_CMD](fb)
    for topic, msg in ((topics.JOINT_STATES, js), (topics.WHEEL_ENCODERS, enc), (topics.TRACKING_ERROR, te)):
        cb[topic](msg)


def manip_step(cb, k, fb=None, valid=True, theta=None):
    t, te, js, enc = sensors(k % 100)          # plausible values; the stamp keeps increasing
    _stamped(te, T0 + k * DT)
    _stamped(js, T0 + k * DT)
    te.valid = valid
    if theta is not None:
        js.position = list(theta)
    if fb is not None:
        cb[topics.PLATFORM_MOTION](fb)
    cb[topics.TRACKING_ERROR](te)
    cb[topics.JOINT_STATES](js)


def reset(node):
    return node._on_estop_reset(Trigger.Request(), Trigger.Response())


@pytest.fixture
def platform(rclpy_session):
    node, caps, cb = make(PlatformControllerNode, 'p')
    yield node, caps, cb
    node.destroy_node()


@pytest.fixture
def manip(rclpy_session):
    node, caps, cb = make(ManipulatorControllerNode, 'm')
    yield node, caps, cb
    node.destroy_node()


# ------------------------------------------------------------------ finding 1: obey the other's safe_stop
def test_platform_obeys_the_arms_safe_stop_within_one_period(platform):
    """Issue 14 finding 1: arm command with safe_stop in -> zero torques with safe_stop out (the old
    node answered (+0.047, +0.037) N m with safe_stop = False), naming the source, not latched."""
    node, caps, cb = platform
    for k in range(4):
        platform_step(cb, k, arm_cmd(k - 1) if k else None)
    tau = caps['_tau_pub'].msgs
    assert not tau[-1][4]
    platform_step(cb, 4, arm_cmd(3, safe_stop=True))
    assert tau[4][2:] == (0.0, 0.0, True), tau[4]
    assert node._level == ERROR and topics.MANIPULATOR_CONTROLLER in node._message
    assert 'safe_stop' in node._message
    mot = caps['_motion_pub'].msgs[4]
    assert mot[5] is False          # following, not its own fault: the arm may resume first
    # the arm resumes: the platform resumes too (it only followed), from rest (ramp)
    platform_step(cb, 5, arm_cmd(4))
    platform_step(cb, 6, arm_cmd(5))
    assert tau[5][2:] == (0.0, 0.0, False) and tau[6][4] is False and tau[6][2] != 0.0


def test_platform_does_not_run_away_with_the_arm_frozen_off_posture(platform):
    """The closed-loop run-away of finding 1: arm frozen 0.1 rad off its good posture (its controller
    in safe stop). Old code: the sliding mode kept accelerating the platform. Now: zero torques from
    the first stamp after the arm's safe_stop, for 10 s of stamps."""
    node, caps, cb = platform
    g = params.GOOD_POSTURE
    frozen = (g[0] + 0.1, g[1], g[2])
    platform_step(cb, 0, None, theta=frozen)
    for k in range(1, 1001):
        platform_step(cb, k, arm_cmd(k - 1, safe_stop=True), theta=frozen)
    tau = caps['_tau_pub'].msgs
    assert all(m[2:] == (0.0, 0.0, True) for m in tau[1:]), [m for m in tau[1:] if m[2:] != (0.0, 0.0, True)][:3]


def test_manipulator_obeys_the_platforms_safe_stop_and_invalid_motion(manip):
    node, caps, cb = manip
    for k in range(3):
        manip_step(cb, k, motion(k - 1) if k else None)
    out = caps['_pub'].msgs
    assert out[-1][3] is False
    manip_step(cb, 3, motion(2, safe_stop=True))
    assert out[3][2:] == ((0.0, 0.0, 0.0), True)
    assert topics.PLATFORM_CONTROLLER in node._message and 'safe_stop' in node._message
    manip_step(cb, 4, motion(3, valid=False))        # a stale estimate is never taken as fresh
    assert out[4][2:] == ((0.0, 0.0, 0.0), True) and 'valid = false' in node._message
    manip_step(cb, 5, motion(4))
    assert out[5][3] is False                         # followed only: resumes (from rest)


# ------------------------------------------------------------------ finding 3: motion carries validity
def test_platform_motion_is_invalid_and_safe_stop_while_the_encoders_are_bad(platform):
    """Finding 3: the old node re-stamped the last estimate as a fresh TwistStamped while in safe stop."""
    node, caps, cb = platform
    for k in range(3):
        platform_step(cb, k, arm_cmd(k - 1) if k else None)
    platform_step(cb, 3, arm_cmd(2), enc_ticks_per_rev=0)
    mot = caps['_motion_pub'].msgs
    assert mot[2][4:] == (True, False)
    assert mot[3][4:] == (False, True), mot[3]


# ------------------------------------------------------------------ board fault: samples marked invalid
NAN3 = invalid_joint_values(3)


def test_a_joint_sample_marked_invalid_stops_the_arm_at_its_stamp_and_latches(manip):
    """A board fault at the joint sensor driver: its sample goes out with NaN positions (the JointState
    convention). The arm stops at that very stamp, names the topic and the driver, and stays stopped
    when good samples come back, until the reset (the old driver dropped the sample: a stop only after
    input_timeout_s)."""
    node, caps, cb = manip
    for k in range(3):
        manip_step(cb, k, motion(k - 1) if k else None)
    out = caps['_pub'].msgs
    assert out[2][3] is False
    manip_step(cb, 3, motion(2), theta=NAN3)
    assert out[3][2:] == ((0.0, 0.0, 0.0), True)
    assert node._level == ERROR and topics.JOINT_STATES in node._message
    assert topics.JOINT_SENSOR_DRIVER in node._message and 'marked invalid' in node._message
    for k in range(4, 8):                          # valid samples again: latched
        manip_step(cb, k, motion(k - 1))
    assert all(m[2:] == ((0.0, 0.0, 0.0), True) for m in out[3:8])
    assert 'latched' in node._message and topics.JOINT_SENSOR_DRIVER in node._message
    assert reset(node).success
    manip_step(cb, 8, motion(7))
    assert out[8][3] is False


def test_samples_marked_invalid_stop_the_platform_at_their_stamp_and_latch(platform):
    """WheelEncoders.valid = false (base board fault) and a JointState of NaNs (joint board fault):
    zero torques with safe_stop and PlatformMotion valid = false + safe_stop at that stamp, latched."""
    node, caps, cb = platform
    for k in range(3):
        platform_step(cb, k, arm_cmd(k - 1) if k else None)
    tau, mot = caps['_tau_pub'].msgs, caps['_motion_pub'].msgs
    assert tau[2][4] is False
    platform_step(cb, 3, arm_cmd(2), enc_valid=False)
    assert tau[3][2:] == (0.0, 0.0, True) and mot[3][4:] == (False, True)
    assert topics.WHEEL_ENCODERS in node._message and topics.BASE_DRIVER in node._message
    for k in range(4, 7):
        platform_step(cb, k, arm_cmd(k - 1))
    assert all(m[2:] == (0.0, 0.0, True) for m in tau[3:7]) and 'latched' in node._message
    assert reset(node).success
    platform_step(cb, 7, arm_cmd(6))
    platform_step(cb, 8, arm_cmd(7), theta=NAN3)
    assert tau[7][4] is False and tau[8][2:] == (0.0, 0.0, True)
    assert topics.JOINT_STATES in node._message and topics.JOINT_SENSOR_DRIVER in node._message


# ------------------------------------------------------------------ finding 2: latch, reset, ramp
def test_a_fault_latches_until_reset_and_the_resume_is_a_ramp_from_rest(platform):
    """Finding 2: the first good step after a fault used to resume at once (0 -> 0.43 N m)."""
    node, caps, cb = platform
    for k in range(3):
        platform_step(cb, k, arm_cmd(k - 1) if k else None)
    platform_step(cb, 3, arm_cmd(2), enc_ticks_per_rev=0)      # a fault seen by the platform
    for k in range(4, 10):                                     # good input again: stays stopped
        platform_step(cb, k, arm_cmd(k - 1))
    tau = caps['_tau_pub'].msgs
    assert all(m[2:] == (0.0, 0.0, True) for m in tau[3:10])
    assert node._level == ERROR and 'latched' in node._message and topics.WHEEL_ENCODERS in node._message
    res = reset(node)
    assert res.success and 'fault latch cleared' in res.message and topics.WHEEL_ENCODERS in res.message
    for k in range(10, 70):
        platform_step(cb, k, arm_cmd(k - 1))
    resumed = [m[2] for m in tau[10:70]]
    assert tau[10][2:] == (0.0, 0.0, False)                    # no step on resume: from rest
    assert all(not m[4] for m in tau[10:70])
    steps = [abs(b - a) for a, b in zip(resumed, resumed[1:])]
    full = max(abs(x) for x in resumed)
    assert full > 0.0 and max(steps) < 0.2 * full, (max(steps), full)


def test_reset_with_nothing_latched_says_so(manip):
    node, caps, cb = manip
    res = reset(node)
    assert res.success and res.message == 'e-stop was not latched'


# ------------------------------------------------------------------ finding 4: e-stop rules
def test_reset_is_refused_while_the_estop_is_pressed(manip):
    node, caps, cb = manip
    for k in range(2):
        manip_step(cb, k, motion(k - 1) if k else None)
    cb[topics.ESTOP](Bool(data=True))
    manip_step(cb, 2, motion(1))
    assert caps['_pub'].msgs[-1][3] is True
    res = reset(node)
    assert not res.success and 'pressed' in res.message
    manip_step(cb, 3, motion(2))
    assert caps['_pub'].msgs[-1][3] is True and 'e-stop' in node._message
    cb[topics.ESTOP](Bool(data=False))
    manip_step(cb, 4, motion(3))
    assert caps['_pub'].msgs[-1][3] is True                  # released: still latched
    res = reset(node)
    assert res.success and 'e-stop cleared' in res.message
    manip_step(cb, 5, motion(4))
    assert caps['_pub'].msgs[-1][3] is False


def test_estop_heartbeat_silence_counts_as_pressed(rclpy_session):
    node = ManipulatorControllerNode(parameter_overrides=[
        Parameter('trigger', value='synced'), Parameter('input_timeout_s', value=0.05),
        Parameter('require_estop_heartbeat', value=True), Parameter('estop_heartbeat_timeout_s', value=0.05)])
    try:
        node._pub = cap = Capture()
        cb = {s.topic_name: s.callback for s in node.subscriptions}
        k = 0
        deadline = time.monotonic() + 30.0
        while True:                                  # the heartbeat beats: live commands
            cb[topics.ESTOP](Bool(data=False))
            manip_step(cb, k, motion(k - 1) if k else None)
            k += 1
            if k >= 3:
                break
        assert cap.msgs[-1][3] is False
        while not cap.msgs[-1][3]:                   # silence: within the timeout (wall) it counts as pressed
            assert time.monotonic() < deadline, 'no safe stop without the heartbeat'
            manip_step(cb, k, motion(k - 1))
            k += 1
        assert 'heartbeat' in node._message
        res = reset(node)
        assert not res.success and 'heartbeat' in res.message
        cb[topics.ESTOP](Bool(data=False))           # the heartbeat is back: reset accepted
        assert reset(node).success
        manip_step(cb, k, motion(k - 1))
        assert cap.msgs[-1][3] is False
    finally:
        node.destroy_node()


def test_estop_pressed_before_the_controller_started_is_latched(rclpy_session):
    """Finding 4: a controller started after the press was not latched (volatile topic). A
    transient-local e-stop publisher hands it the state (the controller also reads it volatile)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    src = rclpy.create_node('wmm_test_estop_source')
    pub = src.create_publisher(Bool, topics.ESTOP, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    pub.publish(Bool(data=True))
    node = ManipulatorControllerNode(parameter_overrides=[Parameter('trigger', value='synced')])
    ex = SingleThreadedExecutor()
    ex.add_node(src)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + 20.0
        while not node._estop:
            assert time.monotonic() < deadline, 'the late joiner did not get the latched e-stop'
            ex.spin_once(timeout_sec=0.05)
        assert node._estop_pressed and not reset(node).success
    finally:
        ex.shutdown()
        node.destroy_node()
        src.destroy_node()


# ------------------------------------------------------------------ gating: CycleCommand
def make_gated(cls):
    node = cls(parameter_overrides=[Parameter('trigger', value='synced'), Parameter('input_timeout_s', value=0.05),
                                    Parameter('require_cycle', value=True)])
    node._pub = cap = Capture()
    cb = {s.topic_name: s.callback for s in node.subscriptions}
    return node, cap, cb


def test_cycle_gate_idle_enable_and_a_new_cycle_id_rearms(rclpy_session):
    node, cap, cb = make_gated(ManipulatorControllerNode)
    try:
        out = cap.msgs
        manip_step(cb, 0)                                   # no CycleCommand yet: idle, not a fault
        assert out[0][2:] == ((0.0, 0.0, 0.0), False) and node._level == OK and node._message.startswith('idle')
        cb[topics.CYCLE](cycle(0, enable=False))
        manip_step(cb, 1, motion(0))
        assert out[1][2:] == ((0.0, 0.0, 0.0), False) and 'enable = false' in node._message
        for k in range(2, 40):                              # enabled (stamped t_{k-1}): moves, from rest
            cb[topics.CYCLE](cycle(k - 1))
            manip_step(cb, k, motion(k - 1))
        assert out[2][2] == (0.0, 0.0, 0.0) and not out[2][3] and any(v != 0.0 for v in out[39][2])
        steps = [max(abs(a - b) for a, b in zip(p[2], q[2])) for p, q in zip(out[2:40], out[3:40])]
        assert max(steps) < 0.2 * max(abs(v) for v in out[39][2])
        cb[topics.CYCLE](cycle(39))
        manip_step(cb, 40, motion(39), valid=False)         # a fault: latched
        for k in range(41, 44):
            cb[topics.CYCLE](cycle(k - 1))
            manip_step(cb, k, motion(k - 1))
        assert out[43][3] is True and 'latched' in node._message
        for k in range(44, 47):                             # a new weld goal re-arms
            cb[topics.CYCLE](cycle(k - 1, cycle_id=2))
            manip_step(cb, k, motion(k - 1))
        assert out[44][2:] == ((0.0, 0.0, 0.0), False) and out[46][3] is False
        cb[topics.CYCLE](cycle(46, enable=False))           # disabled again: still, idle
        manip_step(cb, 47, motion(46))
        assert out[47][2:] == ((0.0, 0.0, 0.0), False) and node._level == OK
    finally:
        node.destroy_node()


def test_without_require_cycle_the_cycle_topic_is_ignored(manip):
    node, caps, cb = manip
    cb[topics.CYCLE](cycle(0, enable=False))
    for k in range(3):
        manip_step(cb, k, motion(k - 1) if k else None)
    assert caps['_pub'].msgs[-1][3] is False and any(v != 0.0 for v in caps['_pub'].msgs[-1][2])


# ------------------------------------------------------------------ finding 8: counter reset
def test_encoder_counter_reset_is_a_fault_not_a_run_at_the_rate_limit(platform):
    """Finding 8: after a tick jump the old estimator reported tens of m/s, then the arm was driven at
    its rate limit while it decayed. Now: a latched fault, motion invalid, and after the reset the
    estimate restarts at rest from the new counts (small, valid)."""
    node, caps, cb = platform
    for k in range(5):
        platform_step(cb, k, arm_cmd(k - 1) if k else None)
    t, te, js, enc = sensors(5)
    enc.right_ticks, enc.left_ticks = enc.right_ticks - 1_000_000, enc.left_ticks - 1_000_000
    cb[topics.ARM_JOINT_VELOCITY_CMD](arm_cmd(4))
    for topic, msg in ((topics.JOINT_STATES, js), (topics.WHEEL_ENCODERS, enc), (topics.TRACKING_ERROR, te)):
        cb[topic](msg)
    mot, tau = caps['_motion_pub'].msgs, caps['_tau_pub'].msgs
    assert tau[5][2:] == (0.0, 0.0, True) and mot[5][4:] == (False, True)
    assert 'jump' in node._message and 'estimator restarted' in node._message
    assert abs(mot[5][2]) < 0.05                      # never a run-away estimate passed on
    assert reset(node).success
    for k in range(6, 12):                            # counts continue from the reset value
        t, te, js, enc = sensors(k)
        enc.right_ticks -= 1_000_000
        enc.left_ticks -= 1_000_000
        cb[topics.ARM_JOINT_VELOCITY_CMD](arm_cmd(k - 1))
        for topic, msg in ((topics.JOINT_STATES, js), (topics.WHEEL_ENCODERS, enc), (topics.TRACKING_ERROR, te)):
            cb[topic](msg)
    assert all(abs(m[2]) < 0.05 and m[4] for m in mot[6:12]), mot[6:12]


# ------------------------------------------------------------------ finding 9: joint soft limits
def test_manipulator_does_not_command_a_joint_past_its_soft_limit(manip):
    """Finding 9: the controllers knew no joint limits (only |th| <= 2 pi)."""
    node, caps, cb = manip
    p = params.load_profile('production').safety
    hi2 = p.joint_2_max - p.joint_limit_margin
    node.controller.step = _fixed_step(node.controller.step, (0.0, 0.8, -0.8))   # the law pushes joint_2 up
    t, te, js, _ = sensors(0)
    js.position = [js.position[0], hi2 + 0.001, js.position[2]]
    cb[topics.TRACKING_ERROR](te)
    cb[topics.JOINT_STATES](js)
    out = caps['_pub'].msgs
    assert out[0][2][1] == 0.0 and out[0][2][2] == -0.8 and out[0][3] is False, out[0]
    assert 'soft limit' in node._message and 'joint_2' in node._message
    node.controller.step = _fixed_step(node.controller.step, (0.0, -0.8, 0.0))  # away from it: free
    manip_step_theta(cb, 1, motion(0), (js.position[0], hi2 + 0.001, js.position[2]))
    assert out[1][2][1] == -0.8


def _fixed_step(step, rates):
    inner = getattr(step, '__wrapped__', step)

    def fixed(*a, **kw):
        c = inner(*a, **kw)
        c.theta_dot = tuple(rates)
        c.saturated = c.near_singular = False
        return c
    fixed.__wrapped__ = inner
    return fixed


def manip_step_theta(cb, k, fb, theta):
    t, te, js, enc = sensors(k)
    js.position = list(theta)
    cb[topics.PLATFORM_MOTION](fb)
    cb[topics.TRACKING_ERROR](te)
    cb[topics.JOINT_STATES](js)


def test_cycle_v_r_is_the_reference_speed_and_a_bad_one_is_a_fault(rclpy_session):
    node, cap, cb = make_gated(ManipulatorControllerNode)
    try:
        manip_step(cb, 0)
        m = cycle(0)
        m.v_r = 0.02
        cb[topics.CYCLE](m)
        manip_step(cb, 1, motion(0))
        assert node.controller.v_R == 0.02 and cap.msgs[1][3] is False
        m = cycle(1)
        m.v_r = 5.0
        cb[topics.CYCLE](m)
        manip_step(cb, 2, motion(1))
        assert cap.msgs[2][3] is True and topics.CYCLE in node._message and 'v_R' in node._message
    finally:
        node.destroy_node()


def test_reference_speed_setter_validates():
    from wmm_control.manipulator_controller import ManipulatorController
    mc = ManipulatorController(params.load_profile('production'))
    mc.set_reference_speed(0.01)
    assert mc.v_R == 0.01
    mc.set_reference_speed(-0.005)          # the reference backing up (the weld cycle's arc_recovery)
    assert mc.v_R == -0.005
    for bad in (float('nan'), -0.2, 1.0, float('-inf')):
        with pytest.raises(ValueError):
            mc.set_reference_speed(bad)


def test_lockstep_waits_for_the_cycle_command_like_feedback_and_silence_while_enabled_is_a_fault(rclpy_session):
    """Synced: the CycleCommand stamped t_{k-1} is awaited like the other controller's feedback (its
    arrival after t_k's sensors must not turn the step into an idle one); once cycles have come, a
    supervisor gone silent while enabling is a fault, not an idle."""
    node, cap, cb = make_gated(ManipulatorControllerNode)
    try:
        out = cap.msgs
        manip_step(cb, 0)
        cb[topics.CYCLE](cycle(0))
        manip_step(cb, 1, motion(0))
        assert len(out) == 2 and out[1][3] is False
        manip_step(cb, 2, motion(1))                 # sensors first ...
        assert len(out) == 2                         # ... the step waits for the cycle of t_1
        cb[topics.CYCLE](cycle(1))
        assert len(out) == 3 and out[2][3] is False and not node._message.startswith('idle')
        k = 3
        while len(out) < 4:                          # the supervisor is silent: t_3 waits until the
            assert k < 20                            # newest cycle is input_timeout_s of stamps old
            manip_step(cb, k, motion(k - 1))
            k += 1
        assert k - 1 == 7                            # 50 ms of 10 ms stamps after the last cycle (t_1)
        assert out[3][3] is True and topics.CYCLE in node._message and 'enabled' in node._message
    finally:
        node.destroy_node()


# ------------------------------------------------------------------ lockstep start: the feedback link
class _FeedbackWriter:
    """A stand-in of the feedback publisher: matched to ``matched`` readers (DDS pairwise matching)."""

    def __init__(self, capture, topic):
        self.capture, self.topic_name, self.matched = capture, topic, 0

    def publish(self, msg):
        self.capture.publish(msg)

    def get_subscription_count(self):
        return self.matched


class _Info:
    def __init__(self, node_name):
        self.node_name = node_name


def _writers(node, caps, names):
    """Each of ``names`` (a node's output publishers) replaced by a _FeedbackWriter on its topic."""
    topic_of = {'_tau_pub': topics.BASE_WHEEL_TORQUE_CMD, '_motion_pub': topics.PLATFORM_MOTION,
                '_err_pub': topics.PLATFORM_ERROR, '_pub': topics.ARM_JOINT_VELOCITY_CMD}
    out = {}
    for n in names:
        cap = caps.get(n) or Capture()
        out[n] = _FeedbackWriter(cap, topic_of[n])
        setattr(node, n, out[n])
    return out


def test_t0_waits_until_its_answers_reach_their_readers(rclpy_session, monkeypatch):
    """t_0 answers lost to pairwise discovery, each seen in a fresh-clone make test: the feedback (t_1 a
    safe stop), the platform's motion to the sim's series (row 0 NaN). t_0 is answered only once, on
    every output topic, the expected readers are discovered (the other controller on the feedback, the
    node that sent the sensors on the command) and every discovered reader is matched, or after
    T0_MATCH_WAIT_S; the answer is the same either way (deterministic)."""
    node, caps, cb = make(PlatformControllerNode, 'p')
    try:
        w = _writers(node, caps, ('_tau_pub', '_motion_pub', '_err_pub'))
        discovered = {topics.BASE_WHEEL_TORQUE_CMD: [], topics.PLATFORM_MOTION: [], topics.PLATFORM_ERROR: []}
        monkeypatch.setattr(node, 'get_subscriptions_info_by_topic',
                            lambda topic: list(discovered[next(k for k in discovered if topic.endswith(k))]))
        monkeypatch.setattr(node, 'get_publishers_info_by_topic', lambda topic: [_Info('the_sim')])
        monkeypatch.setattr(node, 'T0_MATCH_WAIT_S', 60.0)
        platform_step(cb, 0)
        node._supervise()
        assert w['_tau_pub'].capture.msgs == [], 'answered t_0 before its feedback could arrive'
        discovered[topics.PLATFORM_MOTION][:] = [_Info(topics.MANIPULATOR_CONTROLLER), _Info(topics.RECORDER)]
        w['_motion_pub'].matched = 2
        node._supervise()
        assert w['_tau_pub'].capture.msgs == [], 'answered t_0 before the sensors\' sender read its torque'
        discovered[topics.BASE_WHEEL_TORQUE_CMD][:] = [_Info('the_sim')]
        discovered[topics.PLATFORM_ERROR][:] = [_Info('the_sim')]
        w['_tau_pub'].matched = 1
        node._supervise()
        assert w['_tau_pub'].capture.msgs == [], 'answered t_0 before the sim\'s error reader matched'
        w['_err_pub'].matched = 1
        node._supervise()                       # the supervisor tick retries the waiting t_0
        assert len(w['_tau_pub'].capture.msgs) == 1 and len(w['_motion_pub'].capture.msgs) == 1
        platform_step(cb, 1, fb=arm_cmd(0))     # later steps are not gated
        assert len(w['_tau_pub'].capture.msgs) == 2
    finally:
        node.destroy_node()


def test_t0_waits_for_the_weld_supervisor_when_the_cycle_gates(rclpy_session, monkeypatch):
    """require_cycle: the weld supervisor reads both commands ("controllers alive"); a t_0 command lost
    to it left its checks failing while the lockstep sim held sim time for a goal (no goal in 120 s)."""
    node = ManipulatorControllerNode(parameter_overrides=[
        Parameter('trigger', value='synced'), Parameter('require_cycle', value=True)])
    try:
        cap = Capture()
        w = _FeedbackWriter(cap, topics.ARM_JOINT_VELOCITY_CMD)
        node._pub = w
        cb = {s.topic_name: s.callback for s in node.subscriptions}
        readers = [_Info(topics.PLATFORM_CONTROLLER), _Info('the_sim')]
        monkeypatch.setattr(node, 'get_subscriptions_info_by_topic', lambda topic: list(readers))
        monkeypatch.setattr(node, 'get_publishers_info_by_topic', lambda topic: [_Info('the_sim')])
        monkeypatch.setattr(node, 'T0_MATCH_WAIT_S', 60.0)
        w.matched = 2
        manip_step(cb, 0)
        node._supervise()
        assert cap.msgs == [], 'answered t_0 before the weld supervisor could read it'
        readers.append(_Info(topics.WELD_SUPERVISOR))
        node._supervise()
        assert cap.msgs == [], 'answered t_0 before the weld supervisor\'s reader matched'
        w.matched = 3
        node._supervise()
        assert len(cap.msgs) == 1
    finally:
        node.destroy_node()


def test_t0_does_not_wait_forever_for_a_feedback_reader(rclpy_session, monkeypatch):
    node, caps, cb = make(ManipulatorControllerNode, 'm')
    try:
        node._pub = _FeedbackWriter(caps['_pub'], topics.ARM_JOINT_VELOCITY_CMD)
        monkeypatch.setattr(node, 'get_subscriptions_info_by_topic', lambda topic: [])   # never discovered
        monkeypatch.setattr(node, 'get_publishers_info_by_topic', lambda topic: [])
        monkeypatch.setattr(node, 'T0_MATCH_WAIT_S', 0.05)
        manip_step(cb, 0)
        assert node._pub.capture.msgs == []
        time.sleep(0.06)                         # the bound is wall time by design
        node._supervise()
        assert len(node._pub.capture.msgs) == 1 and not node._pub.capture.msgs[0][-1]    # not a safe stop
    finally:
        node.destroy_node()
