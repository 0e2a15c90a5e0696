"""Fault matrix, driver side: the installed drivers against the pty board emulators (wmm_sim.emulators).

The emulators run as threads in this process (their device-model API injects the wire faults and reads
what the motors were given); each driver is its own process. The drivers run on the wall clock (the
robot has no sim time), so the 'zero' check here is on the board: the command the motors hold right
after the fault, no wall-clock timing assertion. Rows: serial port vanishes and returns, garbage and
corrupted frames, commands beyond the limits (clamped or refused), touch sensor lost contact; the weld
board: the arc fails to ignite, the arc drops mid-weld, its port vanishes, its driver is killed;
and the drivers as the last line (issue 14): stale / unstamped / safe_stop / second-publisher commands,
bags/sample played with its command topics (refused by our player, refused by the drivers from any
other player), the e-stop, a motor board without a safe watchdog (at
configure and after a reconnect), board fault flags, a foreign last_cmd_sequence, read-only limits,
a board reset with the port open (re-enabled, ticks continuous), the namespaced expected publisher.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import fault_helpers as F  # noqa: E402

from wmm_control import topics  # noqa: E402
from wmm_test_support.graph_probe import DiagnosticsWatch as Diag  # noqa: E402
from wmm_test_support.graph_probe import call_idempotent, wait_exit, wait_until  # noqa: E402
from wmm_sim import emulators as E  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]
FAST = {'reconnect_backoff_min_s': 0.1, 'reconnect_backoff_max_s': 0.5, 'diagnostics_period_s': 0.2}
# the emulated motor boards here keep long watchdogs (commands pause between steps): allow them
LONG_WD = {'max_board_watchdog_ms': 10000}
INV = 'driver alive, no traceback'


def _msg(topic):
    return topics.message_class(topics.TOPIC_BY_NAME[topic].type)


# --------------------------------------------------------------------------------------- port vanishes
@pytest.mark.fault_matrix(fault='serial port vanishes and returns (base board, power-cycled: counters from 0)',
                          checked='board outputs zero at once; ERROR "port lost ... motors commanded to zero"; '
                                  'reconnects by itself, torques and encoders flow again; published ticks never '
                                  f'jump (issue 14 finding 8); {INV}')
def test_serial_port_vanishes_and_returns(ros_graph, ros_node, emulators, tmp_path):
    from wmm_msgs.msg import WheelTorqueCommand
    emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), watchdog_s=0.3, integrate=True)
    emu.set_sensor_state(right_angle=50.0, left_angle=40.0, right_speed=0.3, left_speed=0.3)
    enc = ros_node.collect(topics.WHEEL_ENCODERS, _msg(topics.WHEEL_ENCODERS))
    diag = Diag(ros_node, topics.BASE_DRIVER)
    pub = ros_node.node.create_publisher(WheelTorqueCommand, topics.BASE_WHEEL_TORQUE_CMD, topics.QOS_DEPTH)
    ros_graph.start('wmm_drivers', 'base_driver', name=topics.BASE_DRIVER,
                    params={'port': emu.path, 'autostart': True, 'command_timeout_s': 5.0,
                            'expected_publisher': ros_node.node.get_name(), **LONG_WD, **FAST})
    ros_node.wait_for_subscribers(topics.BASE_WHEEL_TORQUE_CMD, graph=ros_graph)

    def cmd():
        m = WheelTorqueCommand()
        m.header.stamp = _now(ros_node)           # the drivers forward only fresh commands (issue 14)
        m.right_torque, m.left_torque = 0.4, -0.2
        return m

    def drive_until(pred, what):
        wait_until(lambda: (pub.publish(cmd()), pred())[1], 15.0, ros_node.spin, what, on_timeout=ros_graph.report)

    drive_until(lambda: emu.last_command() == pytest.approx((0.4, -0.2)), 'torques at the board')
    since = len(diag.statuses)
    emu.inject('vanish', duration=1.5)
    assert emu.last_command() == (0.0, 0.0)       # the motors hold zero from the moment the port is gone
    st = diag.wait(lambda s: s.level == F.ERROR and 'lost' in s.message, 'ERROR naming the lost port',
                   ros_graph, since=since)
    assert 'motors commanded to zero' in st.message
    wait_until(lambda: not emu.vanished, 10, ros_node.spin, 'port back')
    drive_until(lambda: emu.last_command() == pytest.approx((0.4, -0.2)), 'torques after the reconnect')
    diag.wait(lambda s: s.level == F.OK and int(Diag.value(s, 'reconnects')) >= 1, 'OK after reconnect', ros_graph)
    n = len(enc)
    wait_until(lambda: len(enc) > n + 5, 10, ros_node.spin, 'encoders after the reconnect')
    _assert_ticks_continuous(enc)
    F.check_processes(ros_graph)


def _assert_ticks_continuous(enc):
    """Wheels at 0.3 rad/s and 4096 ticks/rev: ~2 ticks per 10 ms; a restarted counter would show as
    a step of thousands (back to the board's new count)."""
    per_rev = enc[-1].ticks_per_rev
    for a, b in zip(enc, enc[1:]):
        for side in ('right_ticks', 'left_ticks'):
            step = getattr(b, side) - getattr(a, side)
            assert 0 <= step <= per_rev // 8, f'{side} jumped by {step} ticks'


# --------------------------------------------------------------------------------------- corrupted frames
@pytest.mark.fault_matrix(fault='garbage and corrupted frames (touch board: bad CRC, truncated, garbage)',
                          checked='rejected and counted, WARN names them; nothing corrupted published '
                                  f'(every E_T is the measured one); stream goes on, back to OK; {INV}')
def test_garbage_and_corrupted_frames(ros_graph, ros_node, emulators, tmp_path):
    from wmm_drivers import conversions as C
    emu = emulators(E.TouchBoardEmulator, link_path=str(tmp_path / 'touch'), seed=7)
    emu.set_tracking_error(0.002, 0.1)
    cal = C.TouchSensorCalibration()
    want = C.tracking_error_from_reading(C.touch_sensor_from_adc(*emu.adc(), cal), cal)
    errs = ros_node.collect(topics.TRACKING_ERROR, _msg(topics.TRACKING_ERROR))
    diag = Diag(ros_node, topics.TOUCH_SENSOR_DRIVER)
    ros_graph.start('wmm_drivers', 'touch_sensor_driver', name=topics.TOUCH_SENSOR_DRIVER,
                    params={'port': emu.path, 'autostart': True, **FAST})
    ros_node.wait_for_messages(topics.TRACKING_ERROR, 3, graph=ros_graph)
    since = len(diag.statuses)
    for fault in ('bad_crc', 'truncated', 'garbage'):
        emu.inject(fault, count=5)
    st = diag.wait(lambda s: s.level == F.WARN and 'corrupted frames rejected' in s.message
                   and int(Diag.value(s, 'frames_rejected') or 0) >= 10, 'WARN naming the rejected frames',
                   ros_graph, since=since)
    assert 'crc' in st.message and Diag.value(st, 'state') == 'active'
    n = len(errs)
    wait_until(lambda: len(errs) > n + 5, 10, ros_node.spin, 'data after the faults')
    assert all(m.valid and (m.e1, m.e2, m.e3) == pytest.approx(want, abs=1e-9) for m in errs)
    diag.wait(lambda s: s.level == F.OK, 'OK once the line is clean again', ros_graph)
    F.check_processes(ros_graph)


# --------------------------------------------------------------------------------------- beyond limits
@pytest.mark.parametrize('board', ['arm', 'base'])
@pytest.mark.fault_matrix(fault='command beyond the limits sent to a driver (JointVelocityCommand / '
                                'WheelTorqueCommand)',
                          checked='refused: zero at the board for that very command, WARN names the limit; '
                                  f'NaN refused too; next valid command forwarded; {INV}')
def test_command_beyond_limits_is_refused(ros_graph, ros_node, emulators, tmp_path, board):
    from wmm_msgs.msg import JointVelocityCommand, WheelTorqueCommand
    if board == 'arm':
        emu = emulators(E.ArmBoardEmulator, joints_path=str(tmp_path / 'arm_j'), motors_path=str(tmp_path / 'arm_m'),
                        watchdog_s=5.0)
        name, exe, port, limit_param, limit = topics.ARM_DRIVER, 'arm_driver', emu.paths()['arm_motors'], \
            'max_joint_rate', 2.0
        topic, cls = topics.ARM_JOINT_VELOCITY_CMD, JointVelocityCommand

        def make(vals):
            m = cls()
            m.header.stamp = _now(ros_node)
            m.velocity = [float(v) for v in vals]
            return m
        good, over, nan = (0.05, -0.1, 0.05), (0.05, -2.5, 0.05), (math.nan, 0.0, 0.0)
    else:
        emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), watchdog_s=5.0)
        name, exe, port, limit_param, limit = topics.BASE_DRIVER, 'base_driver', emu.path, 'max_wheel_torque', 5.0
        topic, cls = topics.BASE_WHEEL_TORQUE_CMD, WheelTorqueCommand

        def make(vals):
            m = cls()
            m.header.stamp = _now(ros_node)
            m.right_torque, m.left_torque = (float(v) for v in vals)
            return m
        good, over, nan = (0.4, -0.2), (0.4, -50.0), (math.inf, 0.0)
    diag = Diag(ros_node, name)
    pub = ros_node.node.create_publisher(cls, topic, topics.QOS_DEPTH)
    ros_graph.start('wmm_drivers', exe, name=name,
                    params={'port': port, 'autostart': True, 'command_timeout_s': 5.0, limit_param: limit,
                            'expected_publisher': ros_node.node.get_name(), **LONG_WD, **FAST})
    ros_node.wait_for_subscribers(topic, graph=ros_graph)
    zero = tuple(0.0 for _ in good)

    def send_until(vals, want, what):
        wait_until(lambda: (pub.publish(make(vals)), emu.last_command() == pytest.approx(want, abs=1e-6))[1],
                   15.0, ros_node.spin, what, on_timeout=ros_graph.report)

    send_until(good, good, 'a valid command at the board')
    for bad, words in ((over, ('exceeds', limit_param)), (nan, ('non-finite',))):
        since = len(diag.statuses)
        pub.publish(make(bad))                     # ONE bad command: the board must hold zero after it
        wait_until(lambda: emu.last_command() == zero, 10.0, ros_node.spin, f'zero at the board after {bad}',
                   on_timeout=ros_graph.report)
        st = diag.wait(lambda s: s.level == F.WARN and all(w in s.message for w in words),
                       f'WARN naming the refusal of {bad}', ros_graph, since=since)
        assert int(Diag.value(st, 'commands_refused')) >= 1
        assert all(abs(v) <= limit for v in emu.last_command())
        send_until(good, good, 'the next valid command forwarded')
    F.check_processes(ros_graph)


# --------------------------------------------------------------------------------------- lost contact
@pytest.mark.fault_matrix(fault='touch sensor out of range at the driver (roller arm at its end stop)',
                          checked='E_T published as zeros with valid=false (controllers stop on it, see the '
                                  f'controller row); WARN names it; valid again on contact; {INV}')
def test_touch_driver_lost_contact(ros_graph, ros_node, emulators, tmp_path):
    emu = emulators(E.TouchBoardEmulator, link_path=str(tmp_path / 'touch'))
    emu.set_tracking_error(0.006, math.radians(-15.0))
    errs = ros_node.collect(topics.TRACKING_ERROR, _msg(topics.TRACKING_ERROR))
    diag = Diag(ros_node, topics.TOUCH_SENSOR_DRIVER)
    ros_graph.start('wmm_drivers', 'touch_sensor_driver', name=topics.TOUCH_SENSOR_DRIVER,
                    params={'port': emu.path, 'autostart': True, **FAST})
    ros_node.wait_for_messages(topics.TRACKING_ERROR, 3, graph=ros_graph)
    assert errs[-1].valid
    since = len(diag.statuses)
    emu.set_tracking_error(0.006, math.radians(-15.0), contact=False)
    wait_until(lambda: not errs[-1].valid, 10, ros_node.spin, 'valid=false', on_timeout=ros_graph.report)
    assert (errs[-1].e1, errs[-1].e2, errs[-1].e3) == (0.0, 0.0, 0.0)
    diag.wait(lambda s: s.level == F.WARN and 'out of range' in s.message, 'WARN naming the lost contact',
              ros_graph, since=since)
    emu.set_tracking_error(0.006, math.radians(-15.0), contact=True)
    wait_until(lambda: errs[-1].valid, 10, ros_node.spin, 'valid again', on_timeout=ros_graph.report)
    F.check_processes(ros_graph)


# --------------------------------------------------------------------------------------- weld board
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'wmm_drivers' / 'test'))
from test_weld_driver_graph import Rig  # noqa: E402


@pytest.mark.fault_matrix(fault='weld board: the arc fails to ignite (power source fault)',
                          checked='contactor closed, no "arc established", 0 A at open-circuit voltage on '
                                  '/wmm/weld/state for 30+ samples (>> ignition delay): the supervisor sees it; '
                                  f'the next strike ignites; {INV}')
def test_weld_arc_fails_to_ignite(ros_graph, ros_node, emulators, tmp_path):
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, watchdog_s=0.3, command_timeout_s=5.0)
    rig.emu.inject('no_ignition', count=1)
    rig.stream_until(True, False, lambda: rig.emu.outputs() == (True, False), 'gas on')
    n = len(rig.states)
    rig.stream_until(True, True, lambda: sum(1 for m in rig.states[n:] if m.arc_on) > 30, 'contactor closed')
    on = [m for m in rig.states[n:] if m.arc_on]
    assert not any(m.arc_established for m in on) and all(m.current == 0.0 and m.voltage > 50.0 for m in on)
    rig.stream_until(True, False, lambda: not rig.states[-1].arc_on, 'contactor open')
    rig.strike()
    F.check_processes(ros_graph)


@pytest.mark.fault_matrix(fault='weld board: the arc drops mid-weld (power source fault)',
                          checked='board: ErrorReport(ARC_LOST) + flags.FAULT, no re-strike by itself; '
                                  '/wmm/weld/state board_fault with arc_established false and 0 A; ERROR '
                                  f'"arc lost" on /diagnostics; clears when the contactor opens; {INV}')
def test_weld_arc_drops_mid_weld(ros_graph, ros_node, emulators, tmp_path):
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, watchdog_s=0.3, command_timeout_s=5.0)
    rig.strike()
    since = len(rig.diag.statuses)
    rig.emu.inject('arc_drop')
    rig.stream_until(True, True, lambda: rig.states[-1].board_fault, 'board fault on the weld state')
    s = rig.states[-1]
    assert s.arc_on and not s.arc_established and s.current == 0.0
    rig.diag.wait(lambda st: st.level == F.ERROR and 'arc lost' in st.message, 'ERROR arc lost', ros_graph,
                  since=since)
    st = rig.diag.wait(lambda st: int(Diag.value(st, 'board_error_ARC_LOST') or 0) == 1, 'ARC_LOST counted', ros_graph)
    assert int(Diag.value(st, 'arc_lost_events')) == 1
    rig.stream_until(True, True, lambda: True, 'keep asking for the arc')
    assert not rig.emu.state().arc_established                       # no re-strike by itself
    rig.stream_until(True, False, lambda: not rig.states[-1].board_fault, 'fault clears with the contactor open')
    rig.strike()
    F.check_processes(ros_graph)


@pytest.mark.fault_matrix(fault='weld board port vanishes mid-weld',
                          checked='relays open at once (board); ERROR "port lost ... arc and gas commanded off"; '
                                  'reconnects by itself; held off (no re-strike) until a command with '
                                  f'arc_on = false; {INV}')
def test_weld_board_port_vanishes_mid_weld(ros_graph, ros_node, emulators, tmp_path):
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, watchdog_s=0.3, command_timeout_s=5.0)
    rig.strike()
    since = len(rig.diag.statuses)
    rig.emu.inject('vanish', duration=1.5)
    assert rig.emu.outputs() == (False, False)
    st = rig.diag.wait(lambda s: s.level == F.ERROR and 'lost' in s.message, 'ERROR naming the lost port', ros_graph,
                       since=since)
    assert 'arc and gas commanded off' in st.message
    wait_until(lambda: not rig.emu.vanished, 10, ros_node.spin, 'port back')
    rig.stream_until(True, True, lambda: bool(rig.states) and 'port lost' in rig.states[-1].reason,
                     'blocked after the reconnect')
    assert rig.emu.outputs() == (False, False)
    rig.strike()
    F.check_processes(ros_graph)


@pytest.mark.fault_matrix(fault='weld driver killed mid-weld (SIGKILL)',
                          checked="the weld board's own watchdog opens both relays (arc and gas off), one trip; "
                                  'nothing else needed from the host')
def test_weld_driver_killed_mid_weld(ros_graph, ros_node, emulators, tmp_path):
    import signal
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, watchdog_s=0.2, command_timeout_s=5.0)
    rig.strike()
    trips = rig.emu.watchdog_trips
    rig.proc.signal(signal.SIGKILL)
    wait_until(lambda: rig.emu.outputs() == (False, False), 10, ros_node.spin, "the board's watchdog opens both relays")
    assert rig.emu.watchdog_trips == trips + 1
    assert not rig.emu.state().arc_on and not rig.emu.state().gas_on


# =============================================================================== issue 14: drivers last line
def _cmd_rig(board, emulators, tmp_path, **emu_kw):
    """(emu, driver name, executable, port, topic, make(vals, stamp, safe_stop))."""
    from wmm_msgs.msg import JointVelocityCommand, WheelTorqueCommand
    if board == 'arm':
        emu = emulators(E.ArmBoardEmulator, joints_path=str(tmp_path / 'arm_j'), motors_path=str(tmp_path / 'arm_m'),
                        **{'watchdog_s': 0.2, **emu_kw})

        def make(vals, stamp=None, safe_stop=False):
            m = JointVelocityCommand()
            m.velocity = [float(v) for v in vals]
            if stamp is not None:
                m.header.stamp = stamp
            m.safe_stop = safe_stop
            return m
        return (emu, topics.ARM_DRIVER, 'arm_driver', emu.paths()['arm_motors'], topics.ARM_JOINT_VELOCITY_CMD,
                JointVelocityCommand, make, (0.05, -0.1, 0.05))
    emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), **{'watchdog_s': 0.2, **emu_kw})

    def make(vals, stamp=None, safe_stop=False):
        m = WheelTorqueCommand()
        m.right_torque, m.left_torque = (float(v) for v in vals)
        if stamp is not None:
            m.header.stamp = stamp
        m.safe_stop = safe_stop
        return m
    return (emu, topics.BASE_DRIVER, 'base_driver', emu.path, topics.BASE_WHEEL_TORQUE_CMD, WheelTorqueCommand,
            make, (0.4, -0.2))


def _now(ros_node):
    return ros_node.node.get_clock().now().to_msg()


@pytest.mark.parametrize('board', ['arm', 'base'])
@pytest.mark.fault_matrix(fault='stale, unstamped, safe_stop and second-publisher commands at a driver '
                                '(issue 14 finding 5)',
                          checked='forwarded only when stamped within command_timeout_s, not safe_stop, from the '
                                  'expected node as the single publisher: else zero at the board, diagnostic names '
                                  f'why (ERROR naming both nodes for a second publisher); {INV}')
def test_driver_forwards_only_fresh_commands_from_its_single_expected_publisher(
        ros_graph, ros_node, rclpy_session, emulators, tmp_path, board):
    emu, name, exe, port, topic, cls, make, good = _cmd_rig(board, emulators, tmp_path, watchdog_s=0.2)
    zero = tuple(0.0 for _ in good)
    diag = Diag(ros_node, name)
    pub = ros_node.node.create_publisher(cls, topic, topics.QOS_DEPTH)
    ros_graph.start('wmm_drivers', exe, name=name,
                    params={'port': port, 'autostart': True, 'command_timeout_s': 0.5,
                            'expected_publisher': ros_node.node.get_name(), **LONG_WD, **FAST})
    ros_node.wait_for_subscribers(topic, graph=ros_graph)

    def send_until(msg_fn, want, what):
        wait_until(lambda: (pub.publish(msg_fn()), emu.last_command() == pytest.approx(want, abs=1e-6))[1],
                   15.0, ros_node.spin, what, on_timeout=ros_graph.report)

    fresh = lambda: make(good, _now(ros_node))  # noqa: E731
    send_until(fresh, good, 'a fresh command from the expected node at the board')
    for what, bad, words in (('unstamped', lambda: make(good), ('stale',)),
                             ('10 s old', lambda: make(good, _old(ros_node, 10.0)), ('stale',)),
                             ('safe_stop', lambda: make(good, _now(ros_node), safe_stop=True), ('safe_stop',))):
        since = len(diag.statuses)
        send_until(bad, zero, f'zero at the board for a {what} command')
        diag.wait(lambda s: s.level >= F.WARN and all(w in s.message for w in words),
                  f'diagnostic naming the {what} command', ros_graph, since=since)
        send_until(fresh, good, f'a fresh command forwarded again after the {what} one')
    # a second publisher on the command topic (a second controller started by mistake, a bag player)
    intruder = rclpy_session.create_node('intruder')
    try:
        ipub = intruder.create_publisher(cls, topic, topics.QOS_DEPTH)
        since = len(diag.statuses)
        send_until(lambda: (ipub.publish(make(good, _now(ros_node))), fresh())[1], zero,
                   'zero at the board with two publishers')
        st = diag.wait(lambda s: s.level == F.ERROR and 'intruder' in s.message, 'ERROR naming the second publisher',
                       ros_graph, since=since)
        assert ros_node.node.get_name() in st.message
    finally:
        intruder.destroy_node()
    send_until(fresh, good, 'forwarded again once the expected node is the single publisher')
    F.check_processes(ros_graph)


def _old(ros_node, age_s):
    from rclpy.duration import Duration
    return (ros_node.node.get_clock().now() - Duration(seconds=age_s)).to_msg()


def _motor_drivers_active(ros_graph, ros_node, emulators, tmp_path):
    arm = emulators(E.ArmBoardEmulator, joints_path=str(tmp_path / 'arm_j'), motors_path=str(tmp_path / 'arm_m'))
    base = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'))
    ros_graph.start('wmm_drivers', 'arm_driver', name=topics.ARM_DRIVER,
                    params={'port': arm.paths()['arm_motors'], 'autostart': True, **FAST})
    ros_graph.start('wmm_drivers', 'base_driver', name=topics.BASE_DRIVER,
                    params={'port': base.path, 'autostart': True, **FAST})
    ros_node.wait_for_subscribers(topics.ARM_JOINT_VELOCITY_CMD, graph=ros_graph)
    ros_node.wait_for_subscribers(topics.BASE_WHEEL_TORQUE_CMD, graph=ros_graph)
    wait_until(lambda: arm.streaming(E.P.BoardKind.ARM_MOTORS) and base.streaming(), 20, ros_node.spin,
               'both drivers active', on_timeout=ros_graph.report)
    return arm, base


MOTOR_COMMANDS = (topics.ARM_JOINT_VELOCITY_CMD, topics.BASE_WHEEL_TORQUE_CMD)


@pytest.mark.fault_matrix(fault='bags/sample played into the robot graph with its command topics '
                                '(player --play-commands; issue 14 finding 5)',
                          checked='the player refuses while the drivers are in the graph: exit 2, one error line '
                                  'naming the drivers, nothing published; the arm and wheel '
                                  f'motors are never given anything but zero; {INV}')
def test_player_refuses_to_play_commands_into_the_robot_graph(ros_graph, ros_node, emulators, tmp_path):
    from wmm_sim.process_graph import executable_path
    arm, base = _motor_drivers_active(ros_graph, ros_node, emulators, tmp_path)
    proc = ros_graph.start_command([str(executable_path('wmm_sim', 'player')), str(F.REPO / 'bags' / 'sample'),
                                    '--play-commands', '--topics', *MOTOR_COMMANDS,
                                    '--clock', 'off', '--wait-subscribers', '1', '--duration', '3'], 'player')
    wait_exit(proc, 60, ros_node.spin, 'player to refuse')
    log = proc.log()
    assert proc.popen.returncode == 2 and 'Traceback' not in log, log
    errors = [ln for ln in log.splitlines() if ln.startswith('player: error:')]
    # refused at the first driver discovered: it names the drivers seen by then
    assert len(errors) == 1 and any(f'/{d}' in errors[0] for d in (topics.ARM_DRIVER, topics.BASE_DRIVER)), log
    assert 'player: published' not in log
    assert arm.peak_applied == 0.0 and base.peak_applied == 0.0
    F.check_processes(ros_graph, killed=[proc])          # the player ended by itself


@pytest.mark.fault_matrix(fault='bags/sample command topics played by a tool that does not check the graph '
                                '(as ros2 bag play: node rosbag2_player, the recorded stamps)',
                          checked='the default expected publishers (the controllers) are not the player: the arm '
                                  'and wheel motors are never given anything but zero; ERROR names the player; '
                                  f'{INV}')
def test_bag_played_commands_never_reach_the_motors(ros_graph, ros_node, rclpy_session, emulators, tmp_path):
    from wmm_sim.bag import BagReader
    from wmm_sim.nodes.player import plan
    arm, base = _motor_drivers_active(ros_graph, ros_node, emulators, tmp_path)
    d_arm, d_base = Diag(ros_node, topics.ARM_DRIVER), Diag(ros_node, topics.BASE_DRIVER)
    the_plan = plan(BagReader(F.REPO / 'bags' / 'sample'), list(MOTOR_COMMANDS), duration_s=3, clock='off',
                    play_commands=True)
    rogue = rclpy_session.create_node('rosbag2_player')
    try:
        pubs = {t: rogue.create_publisher(topics.message_class(ty), t, topics.QOS_DEPTH)
                for t, ty in the_plan.types.items()}
        items = iter(())

        def play_one_and_check():
            nonlocal items
            item = next(items, None)
            if item is None:                             # played through: again (a looping player)
                items = the_plan.iter_items()
                item = next(items)
            pubs[item[1]].publish(item[2])               # the recorded CDR bytes, as a bag player sends them
            return all(any(st.level == F.ERROR and 'rosbag2_player' in st.message for st in d.statuses)
                       for d in (d_arm, d_base))
        wait_until(play_one_and_check, 30, ros_node.spin, 'arm and base ERROR naming the player',
                   on_timeout=ros_graph.report)
    finally:
        rogue.destroy_node()
    assert arm.peak_applied == 0.0 and base.peak_applied == 0.0
    F.check_processes(ros_graph)


@pytest.mark.parametrize('board', ['arm', 'base'])
@pytest.mark.fault_matrix(fault='e-stop pressed (/wmm/estop true) with a live command stream at a driver '
                                '(issue 14 finding 4)',
                          checked='the driver zeroes the board itself at the press, refuses commands while pressed '
                                  f'(ERROR "e-stop"); forwards again after release; {INV}')
def test_driver_zeroes_its_motors_on_the_estop(ros_graph, ros_node, emulators, tmp_path, board):
    from std_msgs.msg import Bool
    emu, name, exe, port, topic, cls, make, good = _cmd_rig(board, emulators, tmp_path, watchdog_s=5.0)
    zero = tuple(0.0 for _ in good)
    diag = Diag(ros_node, name)
    pub = ros_node.node.create_publisher(cls, topic, topics.QOS_DEPTH)
    estop = ros_node.node.create_publisher(Bool, topics.ESTOP, topics.QOS_DEPTH)
    ros_graph.start('wmm_drivers', exe, name=name,
                    params={'port': port, 'autostart': True, 'command_timeout_s': 5.0,
                            'expected_publisher': ros_node.node.get_name(), **LONG_WD, **FAST})
    ros_node.wait_for_subscribers(topic, graph=ros_graph)
    ros_node.wait_for_subscribers(topics.ESTOP, graph=ros_graph)
    wait_until(lambda: (pub.publish(make(good, _now(ros_node))), emu.last_command() == pytest.approx(good))[1],
               15.0, ros_node.spin, 'command at the board', on_timeout=ros_graph.report)
    since = len(diag.statuses)
    estop.publish(Bool(data=True))                 # no further command: the driver must zero by itself
    wait_until(lambda: emu.last_command() == zero, 10.0, ros_node.spin, 'zero at the board at the press',
               on_timeout=ros_graph.report)
    diag.wait(lambda s: s.level == F.ERROR and 'e-stop' in s.message, 'ERROR naming the e-stop', ros_graph,
              since=since)
    for _ in range(20):                            # commands while pressed: never forwarded
        pub.publish(make(good, _now(ros_node)))
        ros_node.spin_for(0.01)
        assert emu.last_command() == zero
    estop.publish(Bool(data=False))
    wait_until(lambda: (pub.publish(make(good, _now(ros_node))), emu.last_command() == pytest.approx(good))[1],
               15.0, ros_node.spin, 'forwarded after the release', on_timeout=ros_graph.report)
    F.check_processes(ros_graph)


@pytest.mark.parametrize('watchdog_s,words', [(0.0, 'no motor watchdog'), (60.0, '60000 ms')])
@pytest.mark.fault_matrix(fault='motor board announcing no watchdog (0 ms) or one above max_board_watchdog_ms '
                                '(issue 14 finding 6)',
                          checked='configure fails with one line naming the watchdog and the limit; the driver '
                                  f'never streams or commands the board; {INV}')
def test_motor_board_without_a_safe_watchdog_fails_configure(ros_graph, ros_node, emulators, tmp_path,
                                                             watchdog_s, words):
    emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), watchdog_s=watchdog_s)
    diag = Diag(ros_node, topics.BASE_DRIVER)
    proc = ros_graph.start('wmm_drivers', 'base_driver', name=topics.BASE_DRIVER,
                           params={'port': emu.path, 'autostart': True, 'max_board_watchdog_ms': 250, **FAST})
    st = diag.wait(lambda s: s.level == F.ERROR and 'watchdog' in s.message, 'ERROR naming the watchdog', ros_graph)
    assert words in st.message and 'max_board_watchdog_ms' in st.message
    assert Diag.value(st, 'state') == 'unconfigured'
    wait_until(lambda: 'configure failed' in proc.log(), 10, ros_node.spin, 'log line', on_timeout=ros_graph.report)
    assert len([ln for ln in proc.log().splitlines() if 'configure failed' in ln]) == 1
    assert not emu.streaming() and emu.commands_received == 0
    F.check_processes(ros_graph)


@pytest.mark.parametrize('board', ['touch', 'joints', 'base'])
@pytest.mark.fault_matrix(fault='board reports a hardware fault (FLAG_FAULT / OVERCURRENT / SENSOR_FAULT; '
                                'issue 14 finding 6)',
                          checked='ERROR diagnostic names it; every sample still published, marked invalid (touch: '
                                  'E_T valid=false, zeros; joints: NaN positions; base: WheelEncoders valid=false, '
                                  'no odom); base: motors zero, commands refused; '
                                  f'{INV}')
def test_board_fault_flags_raise_error_and_invalidate_samples(ros_graph, ros_node, emulators, tmp_path, board):
    if board == 'touch':
        emu = emulators(E.TouchBoardEmulator, link_path=str(tmp_path / 'touch'))
        name, exe, port, topic, code = (topics.TOUCH_SENSOR_DRIVER, 'touch_sensor_driver', emu.path,
                                        topics.TRACKING_ERROR, E.P.ErrorCode.SENSOR_FAULT)
    elif board == 'joints':
        emu = emulators(E.ArmBoardEmulator, joints_path=str(tmp_path / 'arm_j'), motors_path=str(tmp_path / 'arm_m'))
        name, exe, port, topic, code = (topics.JOINT_SENSOR_DRIVER, 'joint_sensor_driver', emu.paths()['arm_joints'],
                                        topics.JOINT_STATES, E.P.ErrorCode.SENSOR_FAULT)
    else:
        emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), watchdog_s=5.0)
        name, exe, port, topic, code = (topics.BASE_DRIVER, 'base_driver', emu.path, topics.WHEEL_ENCODERS,
                                        E.P.ErrorCode.OVERCURRENT)
    got = ros_node.collect(topic, _msg(topic))
    diag = Diag(ros_node, name)
    params = {'port': port, 'autostart': True, **FAST}
    if board == 'base':
        params.update(command_timeout_s=5.0, expected_publisher=ros_node.node.get_name(), **LONG_WD)
    ros_graph.start('wmm_drivers', exe, name=name, params=params)
    ros_node.wait_for_messages(topic, 5, graph=ros_graph)
    if board == 'base':
        from wmm_msgs.msg import WheelTorqueCommand
        pub = ros_node.node.create_publisher(WheelTorqueCommand, topics.BASE_WHEEL_TORQUE_CMD, topics.QOS_DEPTH)

        def cmd():
            m = WheelTorqueCommand()
            m.header.stamp = _now(ros_node)
            m.right_torque, m.left_torque = 0.4, -0.2
            return m
        wait_until(lambda: (pub.publish(cmd()), emu.last_command() == pytest.approx((0.4, -0.2)))[1], 15.0,
                   ros_node.spin, 'torques at the board', on_timeout=ros_graph.report)
    since = len(diag.statuses)
    emu.set_board_fault(code)
    st = diag.wait(lambda s: s.level == F.ERROR and code.name in s.message, f'ERROR naming {code.name}', ros_graph,
                   since=since)
    n = len(got)
    ros_node.spin_for(0.3)
    if board == 'touch':
        wait_until(lambda: len(got) > n + 3, 10, ros_node.spin, 'E_T keeps coming (invalid)')
        assert not got[-1].valid and (got[-1].e1, got[-1].e2, got[-1].e3) == (0.0, 0.0, 0.0)
    else:
        from wmm_control.validity import joint_state_marked_invalid
        invalid = (lambda m: joint_state_marked_invalid(m.position)) if board == 'joints' else (lambda m: not m.valid)
        wait_until(lambda: len(got) > n + 3, 10, ros_node.spin, 'samples keep coming (marked invalid)')
        assert invalid(got[-1]) and not any(invalid(m) for m in got[:1]), got[-1]
    if board == 'base':
        for _ in range(10):
            pub.publish(cmd())
            ros_node.spin_for(0.02)
        assert emu.last_command() == (0.0, 0.0)
        assert int(Diag.value(st, 'board_faults') or 0) >= 1
    F.check_processes(ros_graph)


# board fault at a sensor driver -> both controllers stop at the flagged sample's stamp (issue 14)
def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * F.NS + msg.header.stamp.nanosec


@pytest.mark.parametrize('board', ['joints', 'base'])
@pytest.mark.fault_matrix(fault='board fault at a sensor driver (joint encoders: SENSOR_FAULT, base: OVERCURRENT) '
                                'with both controllers in lockstep on the driver\'s stamps (issue 14)',
                          checked='the flagged sample is published marked invalid (joints: NaN positions, wheels: '
                                  'valid=false); the first command stamped at or after it is zero with safe_stop '
                                  '(joints: both controllers; base: the platform, the arm at the next step, '
                                  'following); the controllers\' ERROR names the driver; still zero after the board '
                                  'reset cleared the fault (latched) until ~/estop_reset, then live again; '
                                  f'{INV}')
def test_board_fault_at_a_sensor_driver_stops_both_controllers_at_its_stamp(ros_graph, ros_node, emulators,
                                                                            tmp_path, board):
    """Before, the joint sensor and base drivers dropped a faulted board's samples: the sensor set of
    that stamp never completed and the controllers stopped only after input_timeout_s (here 1 s of
    stamps, 50 steps). The test node plays the rest of the sensor set: for every sample of the driver
    it publishes the other sensors stamped the same, so the lockstep runs on the board's stamps."""
    from std_srvs.srv import Trigger
    from wmm_control.validity import joint_state_marked_invalid
    from wmm_test_support.lockstep_probe import LockstepProbe, SensorSet
    node = ros_node.node
    probe = LockstepProbe(node)
    if board == 'joints':
        emu = emulators(E.ArmBoardEmulator, joints_path=str(tmp_path / 'arm_j'), motors_path=str(tmp_path / 'arm_m'),
                        rate_hz=50.0)
        name, exe, port, topic, code = (topics.JOINT_SENSOR_DRIVER, 'joint_sensor_driver', emu.paths()['arm_joints'],
                                        topics.JOINT_STATES, E.P.ErrorCode.SENSOR_FAULT)
        invalid = lambda m: joint_state_marked_invalid(m.position)   # noqa: E731
        extra = {}
    else:
        emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), rate_hz=50.0)
        name, exe, port, topic, code = (topics.BASE_DRIVER, 'base_driver', emu.path, topics.WHEEL_ENCODERS,
                                        E.P.ErrorCode.OVERCURRENT)
        invalid = lambda m: not m.valid                               # noqa: E731
        extra = LONG_WD              # commands from the platform controller, which is started here
    samples = {}                     # stamp -> the driver's sample
    rest = SensorSet(e=(0.004, 0.006, -0.1))

    def relay(msg):
        t = _stamp_ns(msg)
        samples[t] = msg
        probe.publish(t, rest, skip=[topic])
    node.create_subscription(_msg(topic), topic, relay, topics.QOS_DEPTH)
    for ctrl in (F.MANIP, F.PLAT):
        ros_graph.start('wmm_control', ctrl, name=ctrl, params={**F.CTRL_PARAMS, 'input_timeout_s': 1.0})
    probe.wait_connected(report=ros_graph.report)
    ros_graph.start('wmm_drivers', exe, name=name, params={'port': port, 'autostart': True, **FAST, **extra})
    out = probe.by_stamp

    def answered():
        return [t for t in sorted(samples) if all(t in out[o] for o in (F.ARM, F.TAU, F.MOTION))]

    def live_from(after):
        ts = [t for t in answered() if t > after]
        return len(ts) >= 3 and all(not out[F.ARM][t].safe_stop and not out[F.TAU][t].safe_stop for t in ts[-3:])
    # The driver streams as soon as it is active; its first samples can reach the test's relay (which
    # then sends the rest of the set) before its writer has matched a controller's reader, and a
    # controller that gives up on them latches a stale-input fault (seen in a fresh-clone make test).
    # That start-up is not what this test is about: once the set flows, clear any latch as an
    # operator would (~/estop_reset) and start from live commands after it.
    probe.spin_until(lambda: len(answered()) >= 3, 60.0, 'the driver\'s stamps answered', ros_graph.report)
    for ctrl in (F.MANIP, F.PLAT):
        client = node.create_client(Trigger, topics.estop_reset_service(ctrl))
        assert call_idempotent(client, Trigger.Request(), 20, ros_node.spin, ctrl, ros_graph.report).success
    reset_at = max(samples)
    probe.spin_until(lambda: live_from(reset_at), 60.0, 'live commands on the driver\'s stamps', ros_graph.report)

    since = len(probe.diagnostics)
    emu.set_board_fault(code)
    flagged = lambda: [t for t in sorted(samples) if invalid(samples[t])]   # noqa: E731

    def answered_after_fault():
        f = flagged()
        return bool(f) and len([t for t in answered() if t > f[0]]) >= 3
    probe.spin_until(answered_after_fault, 30.0, 'commands at the flagged samples', ros_graph.report)
    t_f = flagged()[0]
    stamps = sorted(samples)
    before, after = [t for t in stamps if t < t_f][-1], [t for t in stamps if t > t_f][0]
    assert all(invalid(samples[t]) for t in stamps if t >= t_f), 'a sample after the fault published as valid'
    assert not out[F.ARM][before].safe_stop and not out[F.TAU][before].safe_stop, 'not live before the fault'

    def first_at_or_after(o, t):
        return out[o][min(s for s in out[o] if s >= t)]
    assert F.is_zero(first_at_or_after(F.TAU, t_f)), first_at_or_after(F.TAU, t_f)
    mot = first_at_or_after(F.MOTION, t_f)
    assert mot.safe_stop and (board == 'joints' or not mot.valid), mot   # valid: the wheels' estimate is sound
    # the arm reads the joints itself; the wheels only through the platform's motion feedback (t_{k-1})
    assert F.is_zero(first_at_or_after(F.ARM, t_f if board == 'joints' else after))
    assert all(F.is_zero(out[o][t]) for o in (F.ARM, F.TAU) for t in answered() if t > t_f)
    named = lambda n, *w: probe.wait_status(n, lambda st: st.level == F.ERROR and all(x in st.message for x in w),  # noqa: E731,E501
                                            since=since, report=ros_graph.report)
    named(F.PLAT, topic, name, 'marked invalid')
    named(F.MANIP, *((topic, name) if board == 'joints' else (F.PLAT,)))
    drv = [st for arr in probe.diagnostics[since:] for st in arr.status
           if st.name.startswith(name) and st.level == F.ERROR and code.name in st.message]
    assert drv, f'no ERROR of {name} naming {code.name}'

    # the board is reset (fault gone, valid samples again): the controllers stay at zero, latched
    emu.clear_board_fault()
    emu.inject('reset', duration=0.3)
    valid_after = lambda: [t for t in answered() if t > t_f and not invalid(samples[t])]   # noqa: E731
    probe.spin_until(lambda: len(valid_after()) >= 5, 30.0, 'valid samples after the board reset', ros_graph.report)
    assert all(F.is_zero(out[o][t]) for o in (F.ARM, F.TAU) for t in valid_after()), 'resumed by itself'
    named(F.PLAT, 'latched', name)
    last = valid_after()[-1]
    for ctrl in (F.MANIP, F.PLAT):
        client = node.create_client(Trigger, topics.estop_reset_service(ctrl))
        res = call_idempotent(client, Trigger.Request(), 15.0, ros_node.spin, ctrl, ros_graph.report)
        node.destroy_client(client)
        assert res.success, res.message
    probe.spin_until(lambda: live_from(last), 30.0, 'live commands after the reset', ros_graph.report)
    F.check_processes(ros_graph)


@pytest.mark.fault_matrix(fault='arm board applies a command this driver did not send (last_cmd_sequence '
                                'mismatch: another host; issue 14 finding 6)',
                          checked=f'ERROR "last_cmd_sequence" names it, zero sent to the board at once; {INV}')
def test_foreign_command_sequence_at_the_arm_board(ros_graph, ros_node, emulators, tmp_path):
    emu, name, exe, port, topic, cls, make, good = _cmd_rig('arm', emulators, tmp_path, watchdog_s=5.0)
    diag = Diag(ros_node, name)
    pub = ros_node.node.create_publisher(cls, topic, topics.QOS_DEPTH)
    ros_graph.start('wmm_drivers', exe, name=name,
                    params={'port': port, 'autostart': True, 'command_timeout_s': 5.0,
                            'expected_publisher': ros_node.node.get_name(), **LONG_WD, **FAST})
    ros_node.wait_for_subscribers(topic, graph=ros_graph)
    wait_until(lambda: (pub.publish(make(good, _now(ros_node))), emu.last_command() == pytest.approx(good))[1],
               15.0, ros_node.spin, 'command at the board', on_timeout=ros_graph.report)
    # no command of ours in flight any more (else the next one simply overwrites the foreign one)
    diag.wait(lambda s: Diag.value(s, 'last_command_age_s') not in (None, 'n/a')
              and float(Diag.value(s, 'last_command_age_s')) > 0.3, 'our commands drained', ros_graph)
    since = len(diag.statuses)
    emu.apply_foreign_command(777777, (0.3, 0.3, 0.3))
    wait_until(lambda: emu.last_command() == (0.0, 0.0, 0.0), 10.0, ros_node.spin, 'zero after the foreign command',
               on_timeout=ros_graph.report)
    diag.wait(lambda s: s.level == F.ERROR and 'last_cmd_sequence' in s.message, 'ERROR naming the mismatch',
              ros_graph, since=since)
    F.check_processes(ros_graph)


@pytest.mark.parametrize('board', ['arm', 'base'])
@pytest.mark.fault_matrix(fault='ros2 param set on a driver\'s limits and timeouts (issue 14 finding 7)',
                          checked='max_wheel_torque / max_joint_rate / command_timeout_s / expected_publisher / '
                                  'max_board_watchdog_ms refused as read-only; values unchanged; '
                                  f'a command over the old limit still refused; {INV}')
def test_driver_limits_are_read_only_at_run_time(ros_graph, ros_node, emulators, tmp_path, board):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    emu, name, exe, port, topic, cls, make, good = _cmd_rig(board, emulators, tmp_path, watchdog_s=5.0)
    limit = 'max_joint_rate' if board == 'arm' else 'max_wheel_torque'
    ros_graph.start('wmm_drivers', exe, name=name,
                    params={'port': port, 'autostart': True, 'expected_publisher': ros_node.node.get_name(),
                            **LONG_WD, **FAST})
    setp = ros_node.node.create_client(SetParameters, f'/{name}/set_parameters')
    getp = ros_node.node.create_client(GetParameters, f'/{name}/get_parameters')
    wait_until(lambda: setp.service_is_ready() and getp.service_is_ready(), 20, ros_node.spin, 'parameter services',
               on_timeout=ros_graph.report)
    iface = E.P.BoardKind.ARM_MOTORS if board == 'arm' else None
    wait_until(lambda: emu.streaming(iface), 20, ros_node.spin, 'driver active', on_timeout=ros_graph.report)

    def call(client, req):      # get, and set of a read-only parameter: idempotent, re-sent if a reply is lost
        return call_idempotent(client, req, 20, ros_node.spin, client.srv_name, ros_graph.report)
    D = ParameterType.PARAMETER_DOUBLE
    for pname, pv in ((limit, ParameterValue(type=D, double_value=20.0 if board == 'arm' else 100.0)),
                      ('command_timeout_s', ParameterValue(type=D, double_value=10.0)),
                      ('max_board_watchdog_ms', ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                                               integer_value=60000)),
                      ('expected_publisher', ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                            string_value='intruder'))):
        before = call(getp, GetParameters.Request(names=[pname])).values[0]
        res = call(setp, SetParameters.Request(parameters=[Parameter(name=pname, value=pv)])).results[0]
        assert not res.successful and 'read-only' in res.reason, (pname, res.reason)
        assert call(getp, GetParameters.Request(names=[pname])).values[0] == before
    F.check_processes(ros_graph)


@pytest.mark.fault_matrix(fault='base board resets with its port open (brown-out: silent, counters and clock '
                                'from 0; issue 14 findings 8 and 10)',
                          checked='the driver re-enables it by itself (new hello + StreamControl); published '
                                  'ticks never jump (offset kept); the reset is counted in the diagnostics; '
                                  f'{INV}')
def test_base_board_reset_is_re_enabled_and_ticks_stay_continuous(ros_graph, ros_node, emulators, tmp_path):
    emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), integrate=True)
    emu.set_sensor_state(right_angle=50.0, left_angle=40.0, right_speed=0.3, left_speed=0.3)
    enc = ros_node.collect(topics.WHEEL_ENCODERS, _msg(topics.WHEEL_ENCODERS))
    diag = Diag(ros_node, topics.BASE_DRIVER)
    ros_graph.start('wmm_drivers', 'base_driver', name=topics.BASE_DRIVER,
                    params={'port': emu.path, 'autostart': True, **FAST})
    ros_node.wait_for_messages(topics.WHEEL_ENCODERS, 10, graph=ros_graph)
    since = len(diag.statuses)
    emu.inject('reset', duration=0.3)
    wait_until(lambda: emu.resets >= 1 and not emu.rebooting, 10, ros_node.spin, 'the board back up')
    n = len(enc)
    wait_until(lambda: emu.streaming() and len(enc) > n + 20, 20, ros_node.spin,
               'samples after the reset (stream re-enabled by the driver)', on_timeout=ros_graph.report)
    diag.wait(lambda s: s.level == F.WARN and 'board reset' in s.message and 'no jump' in s.message
              and int(Diag.value(s, 'board_resets') or 0) >= 1, 'WARN announcing the reset', ros_graph, since=since)
    _assert_ticks_continuous(enc)
    F.check_processes(ros_graph)


@pytest.mark.fault_matrix(fault='motor board comes back from a reconnect announcing a watchdog above '
                                'max_board_watchdog_ms (firmware swapped; issue 14 finding 6)',
                          checked='board fault latched: ERROR names the watchdog, commands refused, the board held '
                                  f'at zero; {INV}')
def test_reconnect_to_a_board_without_a_safe_watchdog_latches_a_fault(ros_graph, ros_node, emulators, tmp_path):
    emu, name, exe, port, topic, cls, make, good = _cmd_rig('base', emulators, tmp_path, watchdog_s=0.2)
    diag = Diag(ros_node, name)
    pub = ros_node.node.create_publisher(cls, topic, topics.QOS_DEPTH)
    ros_graph.start('wmm_drivers', exe, name=name,
                    params={'port': port, 'autostart': True, 'command_timeout_s': 5.0,
                            'expected_publisher': ros_node.node.get_name(), **FAST})
    ros_node.wait_for_subscribers(topic, graph=ros_graph)
    wait_until(lambda: (pub.publish(make(good, _now(ros_node))), emu.last_command() == pytest.approx(good))[1],
               15.0, ros_node.spin, 'command at the board', on_timeout=ros_graph.report)
    since = len(diag.statuses)
    emu.watchdog_s = 60.0                       # the board that comes back announces 60 s
    emu.inject('vanish', duration=0.5)
    st = diag.wait(lambda s: s.level == F.ERROR and 'board fault' in s.message and '60000 ms' in s.message,
                   'ERROR naming the watchdog after the reconnect', ros_graph, since=since)
    assert int(Diag.value(st, 'reconnects')) >= 1
    for _ in range(20):
        pub.publish(make(good, _now(ros_node)))
        ros_node.spin_for(0.02)
    assert emu.last_command() == (0.0, 0.0) and emu.peak_applied == pytest.approx(max(map(abs, good)))
    F.check_processes(ros_graph)


@pytest.mark.fault_matrix(fault='a controller of another namespace (another robot) commands a namespaced driver '
                                '(issue 14 finding 5)',
                          checked='the default expected_publisher is relative: /robot1/base_driver takes torques '
                                  'from /robot1/platform_controller only; /platform_controller refused (zero, '
                                  f'ERROR naming it); {INV}')
def test_expected_publisher_follows_the_driver_namespace(ros_graph, ros_node, rclpy_session, emulators, tmp_path):
    """A driver in /robot1 listens on /robot1/wmm/...: the controller of ITS namespace drives it; a node of
    the same name from another namespace publishing on that topic is refused, named with its namespace."""
    emu, name, exe, port, topic, cls, make, good = _cmd_rig('base', emulators, tmp_path, watchdog_s=0.2)
    diag = Diag(ros_node, 'robot1/' + name)          # statuses of a namespaced node: '<ns>/<node>'
    ros_graph.start('wmm_drivers', exe, name=name, namespace='/robot1',
                    params={'port': port, 'autostart': True, 'command_timeout_s': 5.0, **FAST})
    ns_topic = topics.resolve(topic, 'robot1')
    ros_node.wait_for_subscribers(ns_topic, graph=ros_graph)
    wait_until(lambda: emu.streaming(), 20, ros_node.spin, 'driver active', on_timeout=ros_graph.report)
    for ns, forwarded in (('/', False), ('/robot1', True)):
        ctrl = rclpy_session.create_node(topics.PLATFORM_CONTROLLER, namespace=ns)
        try:
            pub = ctrl.create_publisher(cls, ns_topic, topics.QOS_DEPTH)
            ros_node.wait_for_publishers(ns_topic, 1, graph=ros_graph)
            if forwarded:
                wait_until(lambda: (pub.publish(make(good, _now(ros_node))),
                                    emu.last_command() == pytest.approx(good))[1],
                           15.0, ros_node.spin, f'torques from {ns} at the board', on_timeout=ros_graph.report)
            else:
                since = len(diag.statuses)
                st = diag.wait(lambda s: (pub.publish(make(good, _now(ros_node))), s.level == F.ERROR
                                          and '/platform_controller on' in s.message)[1],
                               'ERROR naming the foreign controller', ros_graph, since=since)
                assert '/robot1/platform_controller' in st.message
                assert emu.peak_applied == 0.0
        finally:
            ctrl.destroy_node()
        wait_until(lambda: ros_node.node.count_publishers(ns_topic) == 0, 20, ros_node.spin, 'publisher gone')
    F.check_processes(ros_graph)
