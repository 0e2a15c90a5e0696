"""Fault matrix, driver side: the installed drivers against the pty board emulators (wmm_sim.emulators).

The emulators run as threads in this process (their device-model API injects the wire faults and reads
what the motors were given); each driver is its own process. The drivers run on the wall clock (the
robot has no sim time), so the 'zero' check here is on the board: the command the motors hold right
after the fault, no wall-clock timing assertion. Rows: serial port vanishes and returns, garbage and
corrupted frames, commands beyond the limits (clamped or refused), touch sensor lost contact; the weld
board: the arc fails to ignite, the arc drops mid-weld, its port vanishes, its driver is killed.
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
from wmm_test_support.graph_probe import wait_until  # noqa: E402
from wmm_sim import emulators as E  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]
FAST = {'reconnect_backoff_min_s': 0.1, 'reconnect_backoff_max_s': 0.5, 'diagnostics_period_s': 0.2}
INV = 'driver alive, no traceback'


def _msg(topic):
    return topics.message_class(topics.TOPIC_BY_NAME[topic].type)


# --------------------------------------------------------------------------------------- port vanishes
@pytest.mark.fault_matrix(fault='serial port vanishes and returns (base board)',
                          checked='board outputs zero at once; ERROR "port lost ... motors commanded to zero"; '
                                  f'reconnects by itself, torques and encoders flow again; {INV}')
def test_serial_port_vanishes_and_returns(ros_graph, ros_node, emulators, tmp_path):
    from wmm_msgs.msg import WheelTorqueCommand
    emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), watchdog_s=0.3, integrate=True)
    emu.set_sensor_state(right_speed=0.3, left_speed=0.3)
    enc = ros_node.collect(topics.WHEEL_ENCODERS, _msg(topics.WHEEL_ENCODERS))
    diag = Diag(ros_node, topics.BASE_DRIVER)
    pub = ros_node.node.create_publisher(WheelTorqueCommand, topics.BASE_WHEEL_TORQUE_CMD, topics.QOS_DEPTH)
    ros_graph.start('wmm_drivers', 'base_driver', name=topics.BASE_DRIVER,
                    params={'port': emu.path, 'autostart': True, 'command_timeout_s': 5.0, **FAST})
    ros_node.wait_for_subscribers(topics.BASE_WHEEL_TORQUE_CMD, graph=ros_graph)
    cmd = WheelTorqueCommand()
    cmd.right_torque, cmd.left_torque = 0.4, -0.2

    def drive_until(pred, what):
        wait_until(lambda: (pub.publish(cmd), pred())[1], 15.0, ros_node.spin, what, on_timeout=ros_graph.report)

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
    F.check_processes(ros_graph)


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
            m.velocity = [float(v) for v in vals]
            return m
        good, over, nan = (0.05, -0.1, 0.05), (0.05, -2.5, 0.05), (math.nan, 0.0, 0.0)
    else:
        emu = emulators(E.BaseBoardEmulator, link_path=str(tmp_path / 'base'), watchdog_s=5.0)
        name, exe, port, limit_param, limit = topics.BASE_DRIVER, 'base_driver', emu.path, 'max_wheel_torque', 5.0
        topic, cls = topics.BASE_WHEEL_TORQUE_CMD, WheelTorqueCommand

        def make(vals):
            m = cls()
            m.right_torque, m.left_torque = (float(v) for v in vals)
            return m
        good, over, nan = (0.4, -0.2), (0.4, -50.0), (math.inf, 0.0)
    diag = Diag(ros_node, name)
    pub = ros_node.node.create_publisher(cls, topic, topics.QOS_DEPTH)
    ros_graph.start('wmm_drivers', exe, name=name,
                    params={'port': port, 'autostart': True, 'command_timeout_s': 5.0, limit_param: limit, **FAST})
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
