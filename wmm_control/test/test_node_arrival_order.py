"""Lockstep bookkeeping of the controller nodes in-process: the result does not depend on the order in
which one stamp's sensor messages and the other controller's feedback arrive (doc/ARCHITECTURE.md),
repeats are computed once, and the outputs equal the pure maths. The nodes' subscription callbacks
are called directly (no DDS), so every interleaving is exercised deterministically."""
import math
import random

import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from wmm_msgs.msg import JointVelocityCommand, PlatformMotion, TrackingError, WheelEncoders

from wmm_control import params, topics
from wmm_control.estimation import PlatformMotionEstimator
from wmm_control.manipulator_controller import ManipulatorController
from wmm_control.nodes.manipulator_controller import ManipulatorControllerNode
from wmm_control.nodes.platform_controller import PlatformControllerNode
from wmm_control.sliding_mode import PlatformController

NS = 1_000_000_000
DT = 10_000_000
N = 25


class Capture:
    def __init__(self):
        self.msgs = []

    def publish(self, msg):
        # the nodes reuse their message objects: keep the values, not the object
        self.msgs.append(_values(msg))

    def get_subscription_count(self):
        return 1      # the capture is the subscriber (tools-only topics are sent only when matched)


def _values(msg):
    if hasattr(msg, 'velocity'):
        return (msg.header.stamp.sec, msg.header.stamp.nanosec, tuple(msg.velocity), msg.safe_stop)
    if hasattr(msg, 'right_torque'):
        return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.right_torque, msg.left_torque, msg.safe_stop)
    if hasattr(msg, 'valid'):
        return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.v, msg.w, msg.valid, msg.safe_stop)
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.e4, msg.s1, msg.s2)


def _stamped(msg, t):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, NS)
    return msg


def sensors(k):
    t = 1000 * NS + k * DT
    s = k * DT / NS
    te = _stamped(TrackingError(e1=0.004 * math.cos(5 * s), e2=0.006 - 0.01 * s, e3=-0.1 + 0.2 * s,
                                valid=True), t)
    js = _stamped(JointState(name=list(topics.JOINT_NAMES),
                             position=[math.pi / 4 + 0.03 * math.sin(4 * s), math.pi / 2 - 0.02 * s,
                                       -math.pi / 4 + 0.05 * s]), t)
    enc = _stamped(WheelEncoders(right_ticks=3 * k, left_ticks=2 * k, ticks_per_rev=4096, valid=True), t)
    return t, te, js, enc


def arm_feedback(k):
    """A synthetic arm command stamped t_k (what the manipulator node would have answered)."""
    m = JointVelocityCommand()
    m.velocity = [0.01 * math.sin(k), -0.02 + 0.001 * k, 0.005]
    return _stamped(m, 1000 * NS + k * DT)


def motion_feedback(k):
    m = PlatformMotion(valid=True)
    m.v, m.w = 0.0075 + 0.0001 * k, 0.002 * math.cos(k)
    return _stamped(m, 1000 * NS + k * DT)


def make(node_cls, name):
    node = node_cls(parameter_overrides=[Parameter('trigger', value='synced'),
                                         Parameter('input_timeout_s', value=0.05)])
    caps = {}
    for attr in ('_pub', '_tau_pub', '_motion_pub', '_err_pub'):
        if hasattr(node, attr):
            caps[attr] = Capture()
            setattr(node, attr, caps[attr])
    cbs = {s.topic_name: s.callback for s in node.subscriptions}
    return node, caps, cbs


def feed(cb, k):
    """Deliver the sensor set of step k to every sensor subscription the node has, in order."""
    t, te, js, enc = sensors(k)
    for topic, msg in ((topics.TRACKING_ERROR, te), (topics.JOINT_STATES, js), (topics.WHEEL_ENCODERS, enc)):
        if topic in cb:
            cb[topic](msg)


def run_platform(order_seed):
    node, caps, cb = make(PlatformControllerNode, 'p')
    rng = random.Random(order_seed)
    try:
        for k in range(N):
            t, te, js, enc = sensors(k)
            batch = [(topics.JOINT_STATES, js), (topics.WHEEL_ENCODERS, enc), (topics.TRACKING_ERROR, te)]
            if k:
                batch.append((topics.ARM_JOINT_VELOCITY_CMD, arm_feedback(k - 1)))
            if order_seed is not None:
                rng.shuffle(batch)
                if rng.random() < 0.3:                  # a repeat of one message of this stamp
                    batch.append(rng.choice(batch))
            for topic, msg in batch:
                cb[topic](msg)
        return {k: v.msgs for k, v in caps.items()}, node.steps
    finally:
        node.destroy_node()


def run_manipulator(order_seed):
    node, caps, cb = make(ManipulatorControllerNode, 'm')
    rng = random.Random(order_seed)
    try:
        for k in range(N):
            t, te, js, enc = sensors(k)
            batch = [(topics.TRACKING_ERROR, te), (topics.JOINT_STATES, js)]
            if k:
                batch.append((topics.PLATFORM_MOTION, motion_feedback(k - 1)))
            if order_seed is not None:
                rng.shuffle(batch)
                if rng.random() < 0.3:
                    batch.append(rng.choice(batch))
            for topic, msg in batch:
                cb[topic](msg)
        return {k: v.msgs for k, v in caps.items()}, node.steps
    finally:
        node.destroy_node()


@pytest.fixture(scope='module')
def canonical(rclpy_session):
    return run_platform(None), run_manipulator(None)


def test_outputs_match_the_pure_maths(canonical):
    (plat, plat_steps), (manip, manip_steps) = canonical
    assert plat_steps == N and manip_steps == N
    prof = params.load_profile('production')
    pc, mc = PlatformController(prof), ManipulatorController(prof)
    est = PlatformMotionEstimator.from_profile(prof)
    for k in range(N):
        t, te, js, enc = sensors(k)
        dt = 0.01
        v, w = est.update(enc.right_ticks, enc.left_ticks, enc.ticks_per_rev, t / NS)
        th = tuple(js.position)
        rates = tuple(arm_feedback(k - 1).velocity) if k else (0.0, 0.0, 0.0)
        p = pc.step(th, rates, v, w, dt)
        est.set_torque(p.tau_rw, p.tau_lw)
        mot = motion_feedback(k - 1) if k else None
        m = mc.step((te.e1, te.e2, te.e3), th, mot.v if mot else 0.0, mot.w if mot else 0.0, dt)
        sec, nsec = divmod(t, NS)
        assert plat['_tau_pub'][k] == (sec, nsec, p.tau_rw, p.tau_lw, False)
        assert plat['_motion_pub'][k] == (sec, nsec, v, w, True, False)
        assert manip['_pub'][k] == (sec, nsec, tuple(m.theta_dot), False)


@pytest.mark.parametrize('seed', range(12))
def test_arrival_order_and_repeats_do_not_change_the_result(canonical, seed):
    (plat, plat_steps), (manip, manip_steps) = canonical
    got_plat, steps_p = run_platform(seed)
    got_manip, steps_m = run_manipulator(seed)
    assert (steps_p, steps_m) == (N, N)          # each stamp computed exactly once
    assert got_plat == plat                      # bit for bit
    assert got_manip == manip


def test_a_missing_input_waits_until_a_later_stamp_then_gives_up_safely(rclpy_session):
    node, caps, cb = make(PlatformControllerNode, 'p')
    try:
        for k in range(3):
            t, te, js, enc = sensors(k)
            for topic, msg in ((topics.JOINT_STATES, js), (topics.WHEEL_ENCODERS, enc),
                               (topics.TRACKING_ERROR, te)):
                cb[topic](msg)
            if k < 2:
                cb[topics.ARM_JOINT_VELOCITY_CMD](arm_feedback(k))
        # stamp 3 without encoders: nothing is answered while nothing later has come ...
        t3, te, js, _ = sensors(3)
        cb[topics.JOINT_STATES](js)
        cb[topics.TRACKING_ERROR](te)
        cb[topics.ARM_JOINT_VELOCITY_CMD](arm_feedback(2))
        assert len(caps['_tau_pub'].msgs) == 3
        # ... the encoders send stamp 4: stamp 3's reading was lost -> safe answer for 3, then 4 runs
        t4, te4, js4, enc4 = sensors(4)
        cb[topics.WHEEL_ENCODERS](enc4)
        tau = caps['_tau_pub'].msgs
        assert len(tau) == 4 and tau[3][:2] == divmod(t3, NS) and tau[3][2:] == (0.0, 0.0, True)
        cb[topics.ARM_JOINT_VELOCITY_CMD](arm_feedback(3))
        cb[topics.JOINT_STATES](js4)
        cb[topics.TRACKING_ERROR](te4)
        assert len(tau) == 5 and tau[4][:2] == divmod(t4, NS) and tau[4][4] is False
    finally:
        node.destroy_node()


def test_an_inputs_first_message_arriving_late_is_taken_without_a_crash(rclpy_session):
    """The encoders are silent while the other sensors go on: the controller gives up on them (safe stop)
    and steps on; then the encoders' FIRST message arrives, stamped before the last step. It is a late
    message of a live input, not a crash (seen once in a fresh-clone make test: TypeError comparing the
    stamp with the None of a never-seen input, the platform controller died)."""
    node, caps, cb = make(PlatformControllerNode, 'p')
    try:
        for k in range(15):                          # > input_timeout_s (0.1 s) of stamps without encoders
            t, te, js, _ = sensors(k)
            cb[topics.JOINT_STATES](js)
            cb[topics.TRACKING_ERROR](te)
            cb[topics.ARM_JOINT_VELOCITY_CMD](arm_feedback(k))
        tau = caps['_tau_pub'].msgs
        assert tau and all(m[4] is True for m in tau)          # given up on: safe stops
        prev = node._prev
        assert prev is not None and prev >= 1000 * NS + 13 * DT
        _, _, _, enc = sensors(12)               # the encoders' first message, late (within input_timeout_s)
        cb[topics.WHEEL_ENCODERS](enc)
        n = len(tau)
        t, te, js, enc = sensors(15)
        for topic, msg in ((topics.JOINT_STATES, js), (topics.WHEEL_ENCODERS, enc), (topics.TRACKING_ERROR, te)):
            cb[topic](msg)
        assert len(tau) > n and tau[-1][:2] == divmod(t, NS)   # and it goes on stepping
    finally:
        node.destroy_node()


def test_joint_states_are_read_by_name(rclpy_session):
    """JointState in another order (or with extra joints) gives the same command; a missing joint is a
    fault with a safe stop that names it."""
    outs = []
    for variant in ('contract', 'shuffled', 'missing'):
        node, caps, cb = make(ManipulatorControllerNode, 'm')
        try:
            t, te, js, _ = sensors(3)
            if variant == 'shuffled':
                pos = dict(zip(js.name, js.position))
                names = ['gripper', 'joint_3', 'joint_1', 'joint_2']
                pos['gripper'] = 9.0
                js = _stamped(JointState(name=names, position=[pos[n] for n in names]), t)
            elif variant == 'missing':
                js = _stamped(JointState(name=['joint_1', 'joint_3'], position=[0.7, -0.7]), t)
            cb[topics.TRACKING_ERROR](te)
            cb[topics.JOINT_STATES](js)
            outs.append(caps['_pub'].msgs[-1])
            if variant == 'missing':
                assert 'joint_2' in node._message
        finally:
            node.destroy_node()
    assert outs[0] == outs[1] and outs[0][3] is False
    assert outs[2][2:] == ((0.0, 0.0, 0.0), True)


def test_feedback_lost_before_matching_is_given_up_once_a_newer_one_arrives():
    """The start-up race: the platform's motion stamped t_0 was sent before the two nodes had matched,
    so it never arrives; motion stamped t_1 does (reliable, in order: t_0 is lost for good). The
    manipulator must answer t_1 with a safe stop naming the lost feedback instead of waiting forever
    (the sim only re-sends t_1), and step normally again from t_2."""
    node, caps, cb = make(ManipulatorControllerNode, 'm')
    try:
        feed(cb, 0)
        feed(cb, 1)
        assert len(caps['_pub'].msgs) == 1                   # t_0 answered, t_1 waits for motion t_0
        cb[topics.TRACKING_ERROR](sensors(1)[1])             # the sim's re-send: still waiting
        assert len(caps['_pub'].msgs) == 1
        cb[topics.PLATFORM_MOTION](motion_feedback(1))       # newer feedback: t_0's is lost
        out = caps['_pub'].msgs
        assert len(out) == 2 and out[1][:2] == divmod(sensors(1)[0], NS) and out[1][-1] is True
        assert 'lost' in node._message and topics.PLATFORM_MOTION in node._message
        feed(cb, 2)
        assert len(out) == 3 and out[2][-1] is False         # live again with motion t_1
    finally:
        node.destroy_node()


def test_both_feedbacks_lost_give_up_when_the_set_is_re_sent():
    """Both nodes' t_0 feedback lost (neither can answer t_1, so no newer feedback ever comes): the
    sim's re-send of t_1's set, later than input_timeout_s (wall) after it was complete, makes the
    manipulator answer t_1 with a safe stop; an immediate repeat (a duplicate) does not."""
    node, caps, cb = make(ManipulatorControllerNode, 'm')
    try:
        feed(cb, 0)
        feed(cb, 1)
        cb[topics.JOINT_STATES](sensors(1)[2])               # a duplicate right away: keep waiting
        assert len(caps['_pub'].msgs) == 1
        import time
        time.sleep(0.1)                                      # > input_timeout_s (0.05 s): the sim's re-send
        cb[topics.TRACKING_ERROR](sensors(1)[1])
        out = caps['_pub'].msgs
        assert len(out) == 2 and out[1][-1] is True and 're-sent' in node._message
        # a message lost in transport is not a fault that latches (issue 14): t_2 runs again
        cb[topics.PLATFORM_MOTION](motion_feedback(1))
        feed(cb, 2)
        assert len(out) == 3 and out[2][-1] is False and node._latched is None
    finally:
        node.destroy_node()


@pytest.mark.parametrize('which', ['manipulator', 'platform'])
def test_an_answer_lost_to_discovery_is_sent_again_when_the_set_is_re_sent(which):
    """The sim re-sends t_0's set because our answer never reached it (our writer had not matched its
    reader yet): the node sends the same answer again, unchanged, and does not compute t_0 twice. An
    immediate duplicate of the set does not trigger it."""
    import time
    cls = ManipulatorControllerNode if which == 'manipulator' else PlatformControllerNode
    node, caps, cb = make(cls, which)
    out = caps['_pub' if which == 'manipulator' else '_tau_pub'].msgs
    try:
        feed(cb, 0)
        js = sensors(0)[2]
        assert len(out) == 1 and node.steps == 1
        cb[topics.JOINT_STATES](js)                          # a duplicate right away: nothing
        assert len(out) == 1
        time.sleep(0.1)                                      # > input_timeout_s: the sender's re-send
        cb[topics.JOINT_STATES](js)
        assert len(out) == 2 and out[1] == out[0] and node.steps == 1
        if which == 'platform':
            assert caps['_motion_pub'].msgs[-1] == caps['_motion_pub'].msgs[0]
    finally:
        node.destroy_node()
