"""Process-level tests: the installed drivers against the pty board emulators (wmm_sim.emulators).

The emulators run as threads in the test process (their device-model API sets the sensor state and
reads the applied motor outputs); each driver is its own process started by ``ros_graph``.
"""
import math

import pytest

from wmm_control import topics
from wmm_test_support.graph_probe import DiagnosticsWatch as Diag
from wmm_test_support.graph_probe import call_idempotent, lifecycle_transition, wait_until

pytestmark = pytest.mark.graph

from wmm_sim import emulators as E  # noqa: E402
from wmm_drivers import conversions as C  # noqa: E402
from wmm_drivers import protocol as P  # noqa: E402

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402

ERR, OK_ = DiagnosticStatus.ERROR, DiagnosticStatus.OK     # bytes in rclpy
FAST = {'reconnect_backoff_min_s': 0.1, 'reconnect_backoff_max_s': 0.5, 'diagnostics_period_s': 0.2}
# the emulated motor boards here keep long watchdogs (commands pause between steps): allow them
LONG_WD = {'max_board_watchdog_ms': 10000}


def msg_type(topic):
    return topics.message_class(topics.TOPIC_BY_NAME[topic].type)


def test_touch_driver_publishes_eq48_and_flags_lost_contact(ros_graph, ros_node, emulators, tmp_path):
    r = 0.01545
    emu = emulators(E.TouchBoardEmulator, link_path=str(tmp_path / 'touch'))
    e2, e3 = 0.006, math.radians(-15.0)
    emu.set_tracking_error(e2, e3)
    errs = ros_node.collect(topics.TRACKING_ERROR, msg_type(topics.TRACKING_ERROR))
    raws = ros_node.collect(topics.TOUCH_SENSOR_RAW, msg_type(topics.TOUCH_SENSOR_RAW))
    ros_graph.start('wmm_drivers', 'touch_sensor_driver', name=topics.TOUCH_SENSOR_DRIVER,
                    params={'port': emu.path, 'autostart': True, 'calibration.roller_radius': r, **FAST})
    ros_node.wait_for_messages(topics.TRACKING_ERROR, 5, graph=ros_graph)
    ros_node.wait_for_messages(topics.TOUCH_SENSOR_RAW, 5, graph=ros_graph)
    cal = C.TouchSensorCalibration()
    m = errs[-1]
    assert m.valid
    assert m.e3 == pytest.approx(e3, abs=cal.rotary_1_gain)
    assert m.e1 == pytest.approx(-r * math.sin(e3), abs=r * cal.rotary_1_gain)     # Eq. 48
    assert m.e2 == pytest.approx(e2, abs=cal.linear_gain + r * cal.rotary_1_gain)
    assert raws[-1].in_range and raws[-1].adc_max == cal.adc_max
    assert (raws[-1].adc_rotary_1, raws[-1].adc_rotary_2, raws[-1].adc_linear) == emu.adc()

    emu.set_tracking_error(e2, e3, contact=False)        # roller arm at its end stop
    n = len(errs)
    wait_until(lambda: len(errs) > n + 3 and not errs[-1].valid and not raws[-1].in_range, 10, ros_node.spin,
               'valid=false and in_range=false')
    bad = errs[-1]
    assert (bad.e1, bad.e2, bad.e3) == (0.0, 0.0, 0.0)


def test_wire_faults_counted_and_nothing_invalid_published(ros_graph, ros_node, emulators, tmp_path):
    emu = emulators(E.TouchBoardEmulator, link_path=str(tmp_path / 'touch'), seed=3)
    emu.set_tracking_error(0.002, 0.1)
    cal = C.TouchSensorCalibration()
    want = C.tracking_error_from_reading(C.touch_sensor_from_adc(*emu.adc(), cal), cal)
    errs = ros_node.collect(topics.TRACKING_ERROR, msg_type(topics.TRACKING_ERROR))
    diag = Diag(ros_node, topics.TOUCH_SENSOR_DRIVER)
    ros_graph.start('wmm_drivers', 'touch_sensor_driver', name=topics.TOUCH_SENSOR_DRIVER,
                    params={'port': emu.path, 'autostart': True, **FAST})
    ros_node.wait_for_messages(topics.TRACKING_ERROR, 3, graph=ros_graph)
    emu.inject('bad_crc', count=5)
    emu.inject('truncated', count=5)
    emu.inject('garbage', count=5)
    st = diag.wait(lambda s: int(Diag.value(s, 'frames_rejected') or 0) >= 10
                   and int(Diag.value(s, 'rejected_crc') or 0) >= 5, 'rejected frames in diagnostics', ros_graph)
    assert Diag.value(st, 'state') == 'active'
    n = len(errs)
    wait_until(lambda: len(errs) > n + 5, 10, ros_node.spin, 'data after the faults')
    # every published value is the one the board measured: nothing corrupted got through
    assert all(m.valid and (m.e1, m.e2, m.e3) == pytest.approx(want, abs=1e-9) for m in errs)
    ros_graph.assert_alive()


def test_port_vanishes_zero_motors_error_and_reconnect(ros_graph, ros_node, emulators, tmp_path):
    from wmm_msgs.msg import WheelTorqueCommand
    emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), watchdog_s=0.3, integrate=True)
    emu.set_sensor_state(right_speed=0.3, left_speed=0.3)
    enc = ros_node.collect(topics.WHEEL_ENCODERS, msg_type(topics.WHEEL_ENCODERS))
    odom = ros_node.collect(topics.ODOM, msg_type(topics.ODOM))
    diag = Diag(ros_node, topics.BASE_DRIVER)
    pub = ros_node.node.create_publisher(WheelTorqueCommand, topics.BASE_WHEEL_TORQUE_CMD, topics.QOS_DEPTH)
    ros_graph.start('wmm_drivers', 'base_driver', name=topics.BASE_DRIVER,
                    params={'port': emu.path, 'autostart': True, 'command_timeout_s': 5.0,
                            'expected_publisher': ros_node.node.get_name(), **LONG_WD, **FAST})
    ros_node.wait_for_subscribers(topics.BASE_WHEEL_TORQUE_CMD, graph=ros_graph)
    ros_node.wait_for_messages(topics.ODOM, 5, graph=ros_graph)

    def command(tau=(0.4, -0.2)):
        m = WheelTorqueCommand()
        m.header.stamp = ros_node.node.get_clock().now().to_msg()   # only fresh commands are forwarded
        m.right_torque, m.left_torque = tau
        pub.publish(m)

    def drive_until(pred, what, timeout=15.0):
        def ok():
            command()
            return pred()
        wait_until(ok, timeout, ros_node.spin, what, on_timeout=ros_graph.report)

    drive_until(lambda: emu.last_command() == pytest.approx((0.4, -0.2)), 'torques at the board')
    assert enc[-1].right_speed > 0 and odom[-1].twist.twist.linear.x > 0
    emu.inject('vanish', duration=1.5)
    assert emu.last_command() == (0.0, 0.0)             # the board lost power with its port
    st = diag.wait(lambda s: s.level == ERR and 'lost' in s.message, 'ERROR diagnostic', ros_graph)
    assert 'motors commanded to zero' in st.message
    wait_until(lambda: not emu.vanished, 10, ros_node.spin, 'port back')
    # commands keep flowing: the driver must reconnect by itself and the board must see them again
    drive_until(lambda: emu.last_command() == pytest.approx((0.4, -0.2)), 'torques after reconnect')
    st = diag.wait(lambda s: s.level == OK_ and int(Diag.value(s, 'reconnects')) >= 1, 'OK after reconnect',
                   ros_graph)
    n = len(enc)
    wait_until(lambda: len(enc) > n + 5, 10, ros_node.spin, 'encoders after reconnect')
    ros_graph.assert_alive()


def test_command_stream_stops_board_outputs_zero(ros_graph, ros_node, emulators, tmp_path):
    from wmm_msgs.msg import JointVelocityCommand
    emu = emulators(E.ArmBoardEmulator, joints_path=str(tmp_path / 'arm_j'), motors_path=str(tmp_path / 'arm_m'),
                    watchdog_s=0.2)
    pub = ros_node.node.create_publisher(JointVelocityCommand, topics.ARM_JOINT_VELOCITY_CMD, topics.QOS_DEPTH)
    # a long driver-side timeout: the zero must come from the board's own watchdog
    ros_graph.start('wmm_drivers', 'arm_driver', name=topics.ARM_DRIVER,
                    params={'port': emu.paths()['arm_motors'], 'autostart': True, 'command_timeout_s': 10.0,
                            'expected_publisher': ros_node.node.get_name(), **LONG_WD, **FAST})
    ros_node.wait_for_subscribers(topics.ARM_JOINT_VELOCITY_CMD, graph=ros_graph)

    def stamped(m):
        m.header.stamp = ros_node.node.get_clock().now().to_msg()   # only fresh commands are forwarded
        return m
    cmd = JointVelocityCommand()
    cmd.velocity = [0.05, -0.1, 0.05]

    def ok():
        pub.publish(stamped(cmd))
        return emu.last_command() == pytest.approx((0.05, -0.1, 0.05), abs=1e-6)
    wait_until(ok, 15, ros_node.spin, 'joint rates at the board', on_timeout=ros_graph.report)
    trips = emu.watchdog_trips
    wait_until(lambda: emu.last_command() == (0.0, 0.0, 0.0), 5, ros_node.spin, 'watchdog zero')
    assert emu.watchdog_trips == trips + 1
    # a malformed (NaN) command is refused by the driver: zero goes out instead
    wait_until(lambda: (pub.publish(stamped(cmd)), emu.last_command() != (0.0, 0.0, 0.0))[1], 10, ros_node.spin,
               'nonzero')
    bad = JointVelocityCommand()
    bad.velocity = [float('nan'), 0.0, 0.0]
    wait_until(lambda: (pub.publish(stamped(bad)), emu.last_command() == (0.0, 0.0, 0.0))[1], 10, ros_node.spin,
               'NaN -> zero')
    ros_graph.assert_alive()


def test_wrong_port_and_wrong_board_fail_configure_with_one_sentence(ros_graph, ros_node, emulators, tmp_path):
    emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'))
    d_touch = Diag(ros_node, topics.TOUCH_SENSOR_DRIVER)
    d_joint = Diag(ros_node, topics.JOINT_SENSOR_DRIVER)
    p1 = ros_graph.start('wmm_drivers', 'touch_sensor_driver', name=topics.TOUCH_SENSOR_DRIVER,
                         params={'port': str(tmp_path / 'nothing_here'), 'autostart': True, **FAST})
    p2 = ros_graph.start('wmm_drivers', 'joint_sensor_driver', name=topics.JOINT_SENSOR_DRIVER,
                         params={'port': emu.path, 'autostart': True, 'hello_timeout_s': 0.5, **FAST})
    st = d_touch.wait(lambda s: s.level == ERR, 'touch ERROR', ros_graph)
    assert st.message == (f'configure failed: cannot open serial port {tmp_path / "nothing_here"} at 115200 baud: '
                          f'no such file or directory.')
    st = d_joint.wait(lambda s: s.level == ERR, 'joint ERROR', ros_graph)
    assert st.message == (f'configure failed: serial port {emu.path} is the base board, not the arm board (joint sensors): '
                          f'check the port parameter.')
    for proc, text in ((p1, 'configure failed: cannot open serial port'),
                       (p2, 'configure failed: serial port ' + emu.path + ' is the base board')):
        wait_until(lambda: text in proc.log(), 10, ros_node.spin, 'log line', on_timeout=ros_graph.report)
        lines = [ln for ln in proc.log().splitlines() if 'configure failed' in ln]
        assert len(lines) == 1, lines        # said once, not once per retry
    assert Diag.value(d_touch.last(), 'state') == 'unconfigured'
    ros_graph.assert_alive()                 # a bad port is a diagnostic, not a crash


def test_lifecycle_services_and_stale_stream(ros_graph, ros_node, emulators, tmp_path):
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    emu = emulators(E.ArmBoardEmulator, joints_path=str(tmp_path / 'arm_j'), motors_path=str(tmp_path / 'arm_m'),
                    integrate=True)
    js = ros_node.collect(topics.JOINT_STATES, msg_type(topics.JOINT_STATES))
    diag = Diag(ros_node, topics.JOINT_SENSOR_DRIVER)
    name = topics.JOINT_SENSOR_DRIVER
    ros_graph.start('wmm_drivers', 'joint_sensor_driver', name=name,
                    params={'port': emu.paths()['arm_joints'], **FAST})
    change = ros_node.node.create_client(ChangeState, f'/{name}/change_state')
    get = ros_node.node.create_client(GetState, f'/{name}/get_state')
    wait_until(lambda: change.service_is_ready() and get.service_is_ready(), 20, ros_node.spin, 'services',
               on_timeout=ros_graph.report)

    def call(client, req):          # get_state and set_parameters: idempotent, re-sent if a reply is lost
        return call_idempotent(client, req, 20, ros_node.spin, client.srv_name, ros_graph.report)

    def transition(tid, goal):
        lifecycle_transition(change, get, tid, goal, 20, ros_node.spin, ros_graph.report)

    assert call(get, GetState.Request()).current_state.id == State.PRIMARY_STATE_UNCONFIGURED
    transition(Transition.TRANSITION_CONFIGURE, State.PRIMARY_STATE_INACTIVE)
    assert not emu.streaming(P.BoardKind.ARM_JOINTS)
    transition(Transition.TRANSITION_ACTIVATE, State.PRIMARY_STATE_ACTIVE)
    assert call(get, GetState.Request()).current_state.id == State.PRIMARY_STATE_ACTIVE
    ros_node.wait_for_messages(topics.JOINT_STATES, 5, graph=ros_graph)
    m = js[-1]
    assert tuple(m.name) == topics.JOINT_NAMES
    assert tuple(m.position) == pytest.approx((math.pi / 4, math.pi / 2, -math.pi / 4), abs=1e-3)
    assert tuple(m.velocity) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)

    # configure-time parameters are refused while configured; live ones are taken
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    setp = ros_node.node.create_client(SetParameters, f'/{name}/set_parameters')
    wait_until(setp.service_is_ready, 20, ros_node.spin, 'set_parameters')

    def set_param(pname, pv):
        return call(setp, SetParameters.Request(parameters=[Parameter(name=pname, value=pv)])).results[0]
    res = set_param('port', ParameterValue(type=ParameterType.PARAMETER_STRING, string_value='/dev/null'))
    assert not res.successful and 'read at configure' in res.reason
    assert set_param('stale_timeout_s', ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                       double_value=0.2)).successful
    res = set_param('stale_timeout_s', ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0))
    assert not res.successful                 # outside the declared range

    emu.inject('stall', duration=2.0)
    diag.wait(lambda s: s.level == ERR and s.message.startswith('stale'), 'stale diagnostic', ros_graph)
    diag.wait(lambda s: s.level == OK_, 'recovered after the stall', ros_graph)

    # th2 = 0 is outside the joint limits (singular arm): rejected, not published, ERROR diagnostic
    emu.set_sensor_state((math.pi / 4, 0.0, -math.pi / 4))
    diag.wait(lambda s: s.level == ERR and 'joint_2' in s.message, 'joint limit diagnostic', ros_graph)
    n = len(js)
    diag.wait(lambda s: int(Diag.value(s, 'samples_rejected')) > 10, 'more rejected samples', ros_graph)
    ros_node.spin_for(0.1)
    assert all(m.position[1] > 0.04 for m in js[n:])
    emu.set_sensor_state((math.pi / 4, math.pi / 2, -math.pi / 4))
    diag.wait(lambda s: s.level == OK_, 'back in range', ros_graph)

    transition(Transition.TRANSITION_DEACTIVATE, State.PRIMARY_STATE_INACTIVE)
    wait_until(lambda: not emu.streaming(P.BoardKind.ARM_JOINTS), 5, ros_node.spin, 'stream stopped')
    transition(Transition.TRANSITION_CLEANUP, State.PRIMARY_STATE_UNCONFIGURED)
    assert call(get, GetState.Request()).current_state.id == State.PRIMARY_STATE_UNCONFIGURED
    ros_graph.assert_alive()


def test_samples_stamped_on_the_board_clock_and_a_board_reset_is_survived(ros_graph, ros_node, emulators, tmp_path):
    """The stamp is the board's device time mapped to ROS time (conversions.DeviceClockMapper): a
    board that has been up for 1000 s still gives stamps on the ROS clock; when it resets (device
    time back to 0) the driver restarts the mapping and its estimators, keeps publishing, never
    stamps back in time, and counts the reset in its diagnostics."""
    emu = emulators(E.ArmBoardEmulator, joints_path=str(tmp_path / 'arm_j'), motors_path=str(tmp_path / 'arm_m'))
    emu._t0 -= 1000.0                                    # device clock: 1000 s of uptime
    js = ros_node.collect(topics.JOINT_STATES, msg_type(topics.JOINT_STATES))
    diag = Diag(ros_node, topics.JOINT_SENSOR_DRIVER)
    ros_graph.start('wmm_drivers', 'joint_sensor_driver', name=topics.JOINT_SENSOR_DRIVER,
                    params={'port': emu.paths()['arm_joints'], 'autostart': True, **FAST})
    ros_node.wait_for_messages(topics.JOINT_STATES, 20, graph=ros_graph)
    stamp = lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # noqa: E731
    now = ros_node.node.get_clock().now().nanoseconds * 1e-9
    assert abs(stamp(js[-1]) - now) < 1.0              # ROS time, not the board's uptime
    n = len(js)
    emu._t0 = emu.clock()                               # the board resets: device time restarts at 0
    st = diag.wait(lambda s: int(Diag.value(s, 'device_clock_resets') or 0) >= 1, 'the reset in diagnostics',
                   ros_graph)
    wait_until(lambda: len(js) > n + 20, 10, ros_node.spin, 'samples after the reset')
    now = ros_node.node.get_clock().now().nanoseconds * 1e-9
    assert abs(stamp(js[-1]) - now) < 1.0
    stamps = [stamp(m) for m in js]
    assert all(b >= a for a, b in zip(stamps, stamps[1:]))
    assert tuple(js[-1].velocity) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)   # the estimator restarted
    assert Diag.value(st, 'handler_errors') == '0'
    ros_graph.assert_alive()


def test_use_sim_time_driver_starts_and_reports_before_any_clock(ros_graph, ros_node, emulators, tmp_path):
    """With use_sim_time and no /clock yet (the sim starts its clock only once every board streams),
    autostart and the diagnostics run on the steady clock: the driver activates and streams anyway."""
    emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'))
    diag = Diag(ros_node, topics.BASE_DRIVER)
    ros_graph.start('wmm_drivers', 'base_driver', name=topics.BASE_DRIVER,
                    params={'port': emu.path, 'autostart': True, 'use_sim_time': True, **FAST})
    wait_until(lambda: emu.streaming(), 20, ros_node.spin, 'the board stream enabled by the driver '
               '(configure + activate with a frozen sim clock)', on_timeout=ros_graph.report)
    n = len(diag.statuses)
    diag.wait(lambda s: True, 'diagnostics from the driver with no /clock', ros_graph, timeout=10)
    assert ros_node.node.count_publishers(topics.CLOCK) == 0     # nothing else advanced the clock
    assert len(diag.statuses) > n
