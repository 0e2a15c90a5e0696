"""Process-level tests of weld_driver against the weld board emulator on a pty (wmm_sim.emulators).

The emulator runs as a thread in the test process (its device model says what the relays do and
what the power source reads); the driver is its own process. Every "off" here is read on the board
(its relays), and where it matters the zero is proven to come from the right layer: the driver's
gate (stale command, e-stop, deactivate: the board's watchdog is made too long to be the cause) or
the board itself (driver killed: a fault row in wmm_sim/test/test_fault_drivers.py, with the power
source's faults and the vanished port, which use the :class:`Rig` of this file).
"""
import signal

import pytest

from wmm_control import topics
from wmm_test_support.graph_probe import DiagnosticsWatch as Diag
from wmm_test_support.graph_probe import lifecycle_transition, wait_until

pytestmark = pytest.mark.graph

from wmm_sim import emulators as E  # noqa: E402
from wmm_sim.power_source import PowerSourceConfig  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402

ERR, WARN_, OK_ = DiagnosticStatus.ERROR, DiagnosticStatus.WARN, DiagnosticStatus.OK
FAST = {'reconnect_backoff_min_s': 0.1, 'reconnect_backoff_max_s': 0.5, 'diagnostics_period_s': 0.2}
POWER = PowerSourceConfig(ignition_delay_s=0.05, current_a=160.0, voltage_v=22.0, open_circuit_voltage_v=55.0,
                          current_noise_a=0.0, voltage_noise_v=0.0)


class Rig:
    def __init__(self, ros_graph, ros_node, emulators, tmp_path, watchdog_s=10.0, **params):
        from std_msgs.msg import Bool
        from wmm_msgs.msg import WeldCommand, WeldState
        self.graph, self.node = ros_graph, ros_node
        self.emu = emulators(E.WeldBoardEmulator, link_path=str(tmp_path / 'weld'), watchdog_s=watchdog_s,
                             power=POWER)
        self.states = ros_node.collect(topics.WELD_STATE, WeldState)
        self.diag = Diag(ros_node, topics.WELD_DRIVER)
        self.cmd_pub = ros_node.node.create_publisher(WeldCommand, topics.WELD_COMMAND, topics.QOS_DEPTH)
        self.estop_pub = ros_node.node.create_publisher(Bool, topics.ESTOP, topics.QOS_DEPTH)
        self.WeldCommand, self.Bool = WeldCommand, Bool
        self.proc = ros_graph.start('wmm_drivers', 'weld_driver', name=topics.WELD_DRIVER,
                                    params={'port': self.emu.path, 'autostart': True, **FAST,
                                            # the 10 s board watchdog of these tests is far above the
                                            # robot's limit (250 ms): allowed here only
                                            'max_board_watchdog_ms': int(watchdog_s * 1000) + 1, **params})
        ros_node.wait_for_subscribers(topics.WELD_COMMAND, graph=ros_graph)
        ros_node.wait_for_subscribers(topics.ESTOP, graph=ros_graph)
        ros_node.wait_for_messages(topics.WELD_STATE, 3, graph=ros_graph)

    def command(self, gas, arc):
        m = self.WeldCommand()
        m.header.stamp = self.node.node.get_clock().now().to_msg()
        m.gas_on, m.arc_on = gas, arc
        self.cmd_pub.publish(m)

    def stream_until(self, gas, arc, pred, what, timeout=15.0):
        """Publish the command stream (as the supervisor does) until ``pred()``."""
        wait_until(lambda: (self.command(gas, arc), pred())[1], timeout, self.node.spin, what,
                   on_timeout=self.graph.report)

    def estop(self, on):
        self.estop_pub.publish(self.Bool(data=on))

    def strike(self):
        self.stream_until(True, False, lambda: self.emu.outputs() == (True, False), 'gas on (pre-flow)')
        self.stream_until(True, True, lambda: self.states and self.states[-1].arc_established, 'arc established')


def test_weld_driver_forwards_gas_and_arc_and_publishes_the_power_source(ros_graph, ros_node, emulators, tmp_path):
    rig = Rig(ros_graph, ros_node, emulators, tmp_path)
    assert rig.emu.outputs() == (False, False)
    first = rig.states[-1]
    assert not (first.gas_on or first.arc_on or first.arc_established) and first.valid
    rig.diag.wait(lambda s: s.level == OK_ and 'idle' in s.message, 'OK idle before any command', ros_graph)
    # a stream that starts with the arc on does not strike (re-arm by arc_on = false first)
    rig.stream_until(True, True, lambda: rig.states[-1].command_blocked and 'arc_on' in rig.states[-1].reason,
                     'blocked: started with the arc on')
    assert rig.emu.outputs() == (False, False)
    rig.strike()
    s = rig.states[-1]
    assert s.gas_on and s.arc_on and s.arc_established and s.valid and not s.board_fault
    assert s.current == pytest.approx(160.0, abs=0.07) and s.voltage == pytest.approx(22.0, abs=0.01)
    assert s.header.stamp.sec > 0 and not s.command_blocked and s.reason == ''
    assert any(m.arc_on and not m.arc_established and m.voltage == pytest.approx(55.0, abs=0.01)
               for m in rig.states), 'the open-circuit phase before ignition is published'
    rig.diag.wait(lambda s: s.level == OK_ and 'arc established' in s.message, 'OK arc established', ros_graph)
    rig.stream_until(True, False, lambda: rig.emu.outputs() == (True, False), 'arc off, gas post-flow')
    rig.stream_until(False, False, lambda: rig.emu.outputs() == (False, False), 'gas off')
    ros_graph.assert_alive()


def test_stale_command_drops_arc_and_gas_in_the_driver(ros_graph, ros_node, emulators, tmp_path):
    # board watchdog 10 s: the off below can only come from the driver's command_timeout_s
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, watchdog_s=10.0, command_timeout_s=0.3)
    rig.strike()
    trips = rig.emu.watchdog_trips
    since = len(rig.diag.statuses)
    # the supervisor goes silent
    wait_until(lambda: rig.emu.outputs() == (False, False), 10, ros_node.spin, 'arc and gas off after the timeout',
               on_timeout=ros_graph.report)
    assert rig.emu.watchdog_trips == trips
    st = rig.diag.wait(lambda s: s.level == WARN_ and 'no weld command' in s.message, 'WARN naming the stale command',
                       ros_graph, since=since)
    assert int(Diag.value(st, 'stale_events')) >= 1
    wait_until(lambda: rig.states[-1].command_blocked and not rig.states[-1].arc_on, 10, ros_node.spin,
               'state says blocked, contactor open')
    # the stream comes back with the arc on: no re-strike until a command with arc_on = false
    rig.stream_until(True, True, lambda: 're-arm' in rig.states[-1].reason, 'blocked until re-armed')
    assert rig.emu.outputs() == (False, False)
    rig.strike()
    ros_graph.assert_alive()


def test_estop_drops_arc_and_gas_and_needs_a_re_arm(ros_graph, ros_node, emulators, tmp_path):
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, watchdog_s=10.0, command_timeout_s=5.0)
    rig.strike()
    rig.estop(True)
    # the supervisor keeps asking for the arc: the e-stop wins
    rig.stream_until(True, True, lambda: rig.emu.outputs() == (False, False), 'arc and gas off on e-stop')
    rig.diag.wait(lambda s: s.level == WARN_ and 'e-stop' in s.message, 'WARN e-stop', ros_graph)
    rig.stream_until(True, True, lambda: rig.states[-1].command_blocked and 'e-stop' in rig.states[-1].reason,
                     'state says e-stop')
    rig.estop(False)
    rig.stream_until(True, True, lambda: 're-arm' in rig.states[-1].reason, 'released: blocked until re-armed')
    assert rig.emu.outputs() == (False, False)
    rig.strike()
    ros_graph.assert_alive()


def test_deactivate_drops_arc_and_gas_and_activate_needs_a_re_arm(ros_graph, ros_node, emulators, tmp_path):
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    # board watchdog 10 s: the off can only come from the driver's deactivate
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, watchdog_s=10.0, command_timeout_s=5.0)
    rig.strike()
    change = ros_node.node.create_client(ChangeState, f'/{topics.WELD_DRIVER}/change_state')
    get = ros_node.node.create_client(GetState, f'/{topics.WELD_DRIVER}/get_state')

    def transition(tid, goal):
        lifecycle_transition(change, get, tid, goal, 20, ros_node.spin, ros_graph.report)
    trips = rig.emu.watchdog_trips
    transition(Transition.TRANSITION_DEACTIVATE, State.PRIMARY_STATE_INACTIVE)
    wait_until(lambda: rig.emu.outputs() == (False, False), 10, ros_node.spin, 'arc and gas off at deactivate')
    assert rig.emu.watchdog_trips == trips
    for _ in range(5):
        rig.command(True, True)                          # ignored while inactive
    transition(Transition.TRANSITION_ACTIVATE, State.PRIMARY_STATE_ACTIVE)
    rig.stream_until(True, True, lambda: 're-arm' in rig.states[-1].reason if rig.states else False,
                     'blocked after activate until re-armed')
    assert rig.emu.outputs() == (False, False)
    rig.strike()
    ros_graph.assert_alive()
