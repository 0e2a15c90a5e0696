"""The sim node's lockstep protocol, against a fake controller in the test process.

The fake plays both controllers: it holds the sensor sets the sim publishes and answers (or does not
answer) with commands stamped as it chooses. The sim must publish t_{k+1} only after BOTH commands
stamped t_k arrived, ignore commands with any other stamp, and finish the weld with exit code 0 and
a complete series.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from wmm_control import topics
from wmm_sim.sim_core import load_series

pytestmark = pytest.mark.graph

RATE = 50.0
DURATION = 0.2                   # 10 control periods -> rows t_0 .. t_10
N_STEPS = int(round(DURATION * RATE))
NS = 1_000_000_000


def _t(k: int) -> int:
    return int(round(k * NS / RATE))


@pytest.fixture
def fake(ros_node):
    from sensor_msgs.msg import JointState
    from wmm_msgs.msg import JointVelocityCommand, TrackingError, WheelEncoders, WheelTorqueCommand
    node = ros_node.node
    f = type('Fake', (), {})()
    f.probe = ros_node
    f.errors = ros_node.collect(topics.TRACKING_ERROR, TrackingError)
    f.joints = ros_node.collect(topics.JOINT_STATES, JointState)
    f.encoders = ros_node.collect(topics.WHEEL_ENCODERS, WheelEncoders)
    f.arm = node.create_publisher(JointVelocityCommand, topics.ARM_JOINT_VELOCITY_CMD, topics.QOS_DEPTH)
    f.base = node.create_publisher(WheelTorqueCommand, topics.BASE_WHEEL_TORQUE_CMD, topics.QOS_DEPTH)

    def stamp_of(m):
        return m.header.stamp.sec * NS + m.header.stamp.nanosec

    def send_arm(t_ns, rates=(0.0, 0.0, 0.0)):
        m = JointVelocityCommand()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, NS)
        m.velocity = list(rates)
        f.arm.publish(m)

    def send_base(t_ns, tau=(0.0, 0.0)):
        m = WheelTorqueCommand()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, NS)
        m.right_torque, m.left_torque = tau
        f.base.publish(m)

    def stamps():
        return [stamp_of(m) for m in f.errors]

    f.stamp_of, f.send_arm, f.send_base, f.stamps = stamp_of, send_arm, send_base, stamps
    return f


def _start_sim(ros_graph, tmp_path, **extra):
    params = dict(duration_s=DURATION, control_rate_hz=RATE, sensors='ideal',
                  expect_subscribers=[f'{topics.TRACKING_ERROR}=1', f'{topics.JOINT_STATES}=1',
                                      f'{topics.WHEEL_ENCODERS}=1'],
                  expect_publishers=[f'{topics.ARM_JOINT_VELOCITY_CMD}=1', f'{topics.BASE_WHEEL_TORQUE_CMD}=1'],
                  startup_settle_s=0.2, series_path=str(tmp_path / 'series.npz'),
                  stats_path=str(tmp_path / 'stats.json'))
    params.update(extra)
    return ros_graph.start('wmm_sim', 'sim', name=topics.SIM, params=params)


def _wait_stamp(fake, t_ns, graph, timeout=30.0):
    from wmm_test_support.graph_probe import wait_until
    wait_until(lambda: t_ns in fake.stamps(), timeout, fake.probe.spin, f'sensor set stamped {t_ns / NS:.3f} s',
               on_timeout=graph.report)


def test_lockstep_waits_for_both_commands_with_the_right_stamp(ros_graph, ros_node, fake, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    diags = ros_node.collect(topics.DIAGNOSTICS, DiagnosticArray)
    proc = _start_sim(ros_graph, tmp_path, stall_warn_s=0.3, resend_after_s=0.5)
    _wait_stamp(fake, _t(0), ros_graph)
    # every sensor of t_0 is there, stamped exactly t_0
    ros_node.wait_for_messages(topics.JOINT_STATES, 1, graph=ros_graph)
    ros_node.wait_for_messages(topics.WHEEL_ENCODERS, 1, graph=ros_graph)
    assert fake.stamp_of(fake.joints[0]) == _t(0) and fake.stamp_of(fake.encoders[0]) == _t(0)

    # only the arm command: the sim must not advance
    fake.send_arm(_t(0))
    ros_node.spin_for(1.0)
    # not advanced; after resend_after_s the same set of t_0 was published once more (start-up losses)
    assert fake.stamps() == [_t(0), _t(0)], 'advanced without the wheel-torque command (or no resend)'
    # a torque command with a wrong stamp (the future step, and an old one) does not count
    fake.send_base(_t(1))
    fake.send_base(_t(0) + 1)
    ros_node.spin_for(1.0)
    assert fake.stamps() == [_t(0), _t(0)], 'advanced on a command stamped for another step'
    # the wait is reported as a stall naming the missing command (the sim never skips the step)
    stalls = [st for d in diags for st in d.status if st.name == topics.SIM and 'stalled' in st.message]
    assert stalls and stalls[-1].level == DiagnosticStatus.WARN
    assert topics.BASE_WHEEL_TORQUE_CMD in stalls[-1].message
    assert topics.ARM_JOINT_VELOCITY_CMD not in stalls[-1].message
    # the right stamp completes the set: exactly one new step
    fake.send_base(_t(0))
    _wait_stamp(fake, _t(1), ros_graph)
    ros_node.spin_for(0.2)
    assert list(dict.fromkeys(fake.stamps())) == [_t(0), _t(1)] and fake.stamps().count(_t(0)) == 2

    # answer the rest of the weld in order: one step per complete answer, never skipping
    for k in range(1, N_STEPS + 1):
        _wait_stamp(fake, _t(k), ros_graph)
        fake.send_base(_t(k), (0.01, 0.01))
        fake.send_arm(_t(k))
    proc.wait(30)
    assert proc.popen.returncode == 0, ros_graph.report()
    assert list(dict.fromkeys(fake.stamps())) == [_t(k) for k in range(N_STEPS + 1)]

    series = load_series(tmp_path / 'series.npz')
    assert len(series['t']) == N_STEPS + 1
    np.testing.assert_allclose(series['t'], np.arange(N_STEPS + 1) / RATE)
    assert series['tau_rw'][0] == 0.0 and np.all(series['tau_rw'][1:] == 0.01)
    # the torque moved the platform forward (the commands were applied, zero-order hold)
    assert series['v_P'][-1] > 0.0
    stats = json.loads((tmp_path / 'stats.json').read_text())
    assert stats['completed'] and stats['steps'] == N_STEPS + 1
    assert stats['ignored_commands'] >= 2 and stats['stalls'] >= 1 and stats['resends'] >= 1
    ros_node.spin_for(0.3)
    final = [st for d in diags for st in d.status if st.name == topics.SIM][-1]
    assert final.level == DiagnosticStatus.OK and final.message.startswith('weld complete')


@pytest.mark.parametrize('param, value, words', [
    ('seam', 'no_such_seam', ['no_such_seam', 'straight_arc_1m']),
    ('sensors', 'perfect', ['perfect', 'ideal', 'quantised']),
    ('control_rate_hz', 5000.0, ['control_rate_hz']),
    ('duration_s', 'long', ['duration_s']),
    ('mode', 'fast', ['fast', 'lockstep', 'realtime']),
    ('expect_subscribers', ['/wmm/tracking_error'], ['expect_subscribers', "'/topic=count'"]),
    ('weld_inject', 'arc_drop@-0.1', ['weld_inject', 'distance', '>= 0']),
])
def test_bad_parameter_exits_2_with_one_clear_line(ros_graph, tmp_path, param, value, words):
    proc = _start_sim(ros_graph, tmp_path, **{param: value})
    proc.wait(30)
    assert proc.popen.returncode == 2, proc.log()
    log = proc.log()
    assert 'Traceback' not in log
    for w in words:
        assert w in log, log


def test_nan_command_is_applied_as_zero_and_reported(ros_graph, ros_node, fake, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    diags = ros_node.collect(topics.DIAGNOSTICS, DiagnosticArray)
    proc = _start_sim(ros_graph, tmp_path)
    for k in range(N_STEPS + 1):
        _wait_stamp(fake, _t(k), ros_graph)
        fake.send_arm(_t(k), (float('nan'), 0.0, 0.0))
        fake.send_base(_t(k), (float('nan'), 0.0))
    proc.wait(30)
    assert proc.popen.returncode == 0, ros_graph.report()
    ros_node.spin_for(0.2)
    messages = [s.message for d in diags for s in d.status if s.name == topics.SIM]
    assert any('not finite' in m for m in messages), messages
    stats = json.loads((tmp_path / 'stats.json').read_text())
    assert stats['command_faults'] == N_STEPS
    series = load_series(tmp_path / 'series.npz')
    assert np.all(np.isfinite(series['X_P'])) and series['v_P'][-1] == 0.0


@pytest.mark.parametrize('mode', ['realtime', 'hil'])
def test_real_time_and_hil_start_only_once_the_graph_is_up(ros_graph, ros_node, fake, tmp_path, mode):
    """Real time waits for the graph before t_0 as lockstep does (a weld whose first periods run before
    the controllers are up starts uncontrolled); with --hil also until every board port streams
    (every driver active). Here one expected publisher never comes, and with hil no driver runs."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    diags = ros_node.collect(topics.DIAGNOSTICS, DiagnosticArray)
    clocks = ros_node.collect(topics.CLOCK, Clock)
    extra = dict(mode='realtime', expect_publishers=['/wmm/test/never=1'])
    if mode == 'hil':
        extra = dict(hil=True, hil_dir=str(tmp_path / 'hil'))
    proc = _start_sim(ros_graph, tmp_path, **extra)
    want = 'not streaming' if mode == 'hil' else '/wmm/test/never: 0/1 publishers'

    def waiting():
        return [st for d in diags for st in d.status if st.name == topics.SIM and want in st.message]
    from wmm_test_support.graph_probe import wait_until
    wait_until(lambda: bool(waiting()), 20, ros_node.spin, f'a diagnostic naming {want!r}',
               on_timeout=ros_graph.report)
    ros_node.spin_for(1.0)                  # well past startup_settle_s: still nothing may start
    assert proc.alive() and not clocks and not fake.stamps(), 'the sim started before the graph was up'
    if mode == 'hil':
        assert all(n in waiting()[-1].message for n in ('touch', 'arm_joints', 'arm_motors', 'base'))
