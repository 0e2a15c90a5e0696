"""A controller node in synced lockstep, in this process, its inputs fed in a chosen order: a new run
(the sensor stamps go back) is not disturbed by the other node's late answer to the old run."""
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from wmm_control.nodes.platform_controller import PlatformControllerNode
from wmm_msgs.msg import JointVelocityCommand, TrackingError, WheelEncoders

NS = 1_000_000_000
DT = 10_000_000                 # 100 Hz stamps


def _stamp(msg, t):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, NS)
    return msg


def _sensors(node, t):
    js = JointState(name=['joint_1', 'joint_2', 'joint_3'], position=[0.785, 1.57, -0.785],
                    velocity=[0.0, 0.0, 0.0])
    enc = WheelEncoders(right_ticks=0, left_ticks=0, ticks_per_rev=4096, valid=True)
    te = TrackingError(e1=0.004, e2=0.006, e3=-0.1, valid=True)
    for i, msg in enumerate((js, enc, te)):
        node._sensor_callback(i)(_stamp(msg, t))


def _arm_answer(t):
    return _stamp(JointVelocityCommand(velocity=[0.0, 0.0, 0.0]), t)


@pytest.fixture
def platform(rclpy_session):
    node = PlatformControllerNode(parameter_overrides=[
        Parameter('profile', value='production'), Parameter('trigger', value='synced'),
        Parameter('input_timeout_s', value=0.05), Parameter('control_rate_hz', value=100.0)])
    node._t0_links_matched = lambda p: True       # no readers in this process: t_0 needs none here
    out = []
    node._tau_pub.publish = lambda msg: out.append((msg.header.stamp.sec * NS + msg.header.stamp.nanosec,
                                                     msg.safe_stop))
    yield node, out
    node.destroy_node()


def test_a_late_answer_of_the_old_run_is_not_taken_for_the_new_runs_feedback(platform):
    node, out = platform
    old = 500 * NS
    _sensors(node, old)                           # the old run, t_0 and t_1 answered with feedback
    node._on_feedback(_arm_answer(old))
    _sensors(node, old + DT)
    assert [s for _, s in out] == [False, False], out
    new = 100 * NS                                # the new run: stamps went back, the node restarts
    _sensors(node, new)
    node._on_feedback(_arm_answer(old + DT))      # the other node's answer to the old t_1, late
    _sensors(node, new + DT)                      # t_1 of the new run: t_0's feedback still in flight
    assert [t for t, _ in out] == [old, old + DT, new], out    # so t_1 waits for it ...
    node._on_feedback(_arm_answer(new))           # ... which comes: a live step, no safe stop
    assert out[-1] == (new + DT, False), out


def test_an_answer_one_step_ahead_is_still_feedback(platform):
    node, out = platform
    t0 = 300 * NS
    _sensors(node, t0)
    node._on_feedback(_arm_answer(t0))
    node._on_feedback(_arm_answer(t0 + DT))       # the other node already answered t_1 (ours in flight)
    _sensors(node, t0 + DT)
    _sensors(node, t0 + 2 * DT)                   # needs the answer to t_1: it is there
    assert out == [(t0, False), (t0 + DT, False), (t0 + 2 * DT, False)], out
