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


# what a supervisor's stream may lack in these tests before the interlock drops the arc: far above a
# test process's scheduling gaps (the robot's two control periods are measured by the bench)
STREAM_TIMEOUT_S = 0.3


class _ClosedAtTeardown:
    """Lets the ``emulators`` fixture close ``obj`` at teardown (it stops what it started)."""

    def __init__(self, obj):
        self.obj = obj

    def start(self):
        return self

    def stop(self):
        self.obj.close()


class Rig:
    """The weld driver on an emulated board, fed by a supervisor stand-in (the expected publisher)."""

    def __init__(self, ros_graph, ros_node, emulators, tmp_path, watchdog_s=10.0, **params):
        from std_msgs.msg import Bool
        from wmm_msgs.msg import WeldState
        from wmm_test_support.weld_standin import SupervisorStandIn
        self.graph, self.node = ros_graph, ros_node
        self.emu = emulators(E.WeldBoardEmulator, link_path=str(tmp_path / 'weld'), watchdog_s=watchdog_s,
                             power=POWER)
        self.states = ros_node.collect(topics.WELD_STATE, WeldState)
        self.diag = Diag(ros_node, topics.WELD_DRIVER)
        self.estop_pub = ros_node.node.create_publisher(Bool, topics.ESTOP, topics.QOS_DEPTH)
        self.Bool = Bool
        self.sup = SupervisorStandIn(ros_node)
        emulators(_ClosedAtTeardown, obj=self.sup)
        params = {'stream_timeout_s': STREAM_TIMEOUT_S, **params}
        self.proc = ros_graph.start('wmm_drivers', 'weld_driver', name=topics.WELD_DRIVER,
                                    params={'port': self.emu.path, 'autostart': True, **FAST,
                                            # the 10 s board watchdog of these tests is far above the
                                            # robot's limit (250 ms): allowed here only
                                            'max_board_watchdog_ms': int(watchdog_s * 1000) + 1, **params})
        ros_node.wait_for_subscribers(topics.WELD_COMMAND, graph=ros_graph)
        ros_node.wait_for_subscribers(topics.CYCLE, graph=ros_graph)
        ros_node.wait_for_subscribers(topics.PLATFORM_MOTION, graph=ros_graph)
        ros_node.wait_for_subscribers(topics.ESTOP, graph=ros_graph)
        ros_node.wait_for_messages(topics.WELD_STATE, 3, graph=ros_graph)

    def command(self, gas, arc):
        self.sup.want(gas, arc)

    def stream_until(self, gas, arc, pred, what, timeout=15.0):
        """Stream the command (as the supervisor does) until ``pred()``."""
        self.sup.want(gas, arc)
        wait_until(pred, timeout, self.node.spin, what, on_timeout=self.graph.report)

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
    rig.sup.silence()                     # the supervisor goes silent
    wait_until(lambda: rig.emu.outputs() == (False, False), 10, ros_node.spin, 'arc and gas off after the timeout',
               on_timeout=ros_graph.report)
    assert rig.emu.watchdog_trips == trips
    st = rig.diag.wait(lambda s: s.level == WARN_ and 'no weld command' in s.message, 'WARN naming the stale command',
                       ros_graph, since=since)
    assert int(Diag.value(st, 'stale_events')) >= 1
    wait_until(lambda: rig.states[-1].command_blocked and not rig.states[-1].arc_on, 10, ros_node.spin,
               'state says blocked, contactor open')
    # the stream comes back with the arc on: no re-strike until a command with arc_on = false
    rig.sup.resume()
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


# ------------------------------------------------------------------------------ the arc's authority
def _never_strikes(rig, seconds, what):
    """For ``seconds``: the contactor stays open on the board (read every 10 ms)."""
    import time
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        assert not rig.emu.outputs()[1], what
        rig.node.spin(0.01)


def test_a_node_that_is_not_the_supervisor_cannot_strike_the_arc(ros_graph, ros_node, emulators, tmp_path):
    from wmm_test_support.weld_standin import SupervisorStandIn
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, command_timeout_s=5.0)
    rogue = SupervisorStandIn(ros_node, name='drv_probe', rate_hz=20.0)   # re-arm, then arc on, with a cycle
    emulators(_ClosedAtTeardown, obj=rogue)
    rogue.want(True, False)
    rig.diag.wait(lambda s: int(Diag.value(s, 'commands_refused') or 0) > 5, 'rogue commands refused', ros_graph)
    rogue.want(True, True)
    _never_strikes(rig, 2.0, 'a command from /drv_probe closed the contactor')
    st = rig.diag.wait(lambda s: '/drv_probe' in (Diag.value(s, 'last_refusal') or ''), 'the refusal names the node',
                       ros_graph)
    # our silent stand-in is a second publisher of the topics: the rogue's messages are an authority fault
    assert 'authority' in Diag.value(st, 'refusals_by_reason') and rig.emu.outputs() == (False, False)


def test_a_second_publisher_with_the_supervisors_name_is_a_fault(ros_graph, ros_node, emulators, tmp_path):
    from wmm_test_support.weld_standin import SupervisorStandIn
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, command_timeout_s=5.0)
    rig.sup.post_flow_s = 2.0
    rig.strike()
    impostor = SupervisorStandIn(ros_node, name=topics.WELD_SUPERVISOR, rate_hz=20.0)
    emulators(_ClosedAtTeardown, obj=impostor)
    impostor.want(True, True)
    wait_until(lambda: not rig.emu.outputs()[1], 20, ros_node.spin, 'contactor open on the second publisher',
               on_timeout=ros_graph.report)
    assert rig.emu.outputs()[0], 'the gas post flow shields the pool after the arc was dropped'
    st = rig.diag.wait(lambda s: s.level == ERR and 'publishers' in s.message, 'ERROR naming two publishers', ros_graph)
    assert 'two publishers' in st.message or '2 publishers' in st.message
    assert int(Diag.value(st, 'refusals_by_reason').split('authority ')[1].split(',')[0]) >= 1
    _never_strikes(rig, 1.0, 'the arc came back with two supervisors in the graph')


def test_commands_stamped_in_the_past_are_refused(ros_graph, ros_node, emulators, tmp_path):
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, command_timeout_s=0.5)
    rig.sup.stamp_offset_s = -2.0                  # a replay of a recorded stream, from the right name
    rig.command(True, False)
    st = rig.diag.wait(lambda s: 'stale' in (Diag.value(s, 'refusals_by_reason') or ''), 'stale commands counted',
                       ros_graph)
    assert 'stamped 2.' in Diag.value(st, 'last_refusal')
    rig.command(True, True)
    _never_strikes(rig, 1.0, 'a command stamped 2 s ago closed the contactor')
    assert rig.emu.outputs() == (False, False)


def _supervisor_killed(rig):
    rig.sup.silence()


def _platform_safe_stop(rig):
    rig.sup.safe_stop['platform'] = True


def _platform_stands_still(rig):
    rig.sup.v = 0.0


def _motion_invalid(rig):
    rig.sup.motion_valid = False


@pytest.mark.parametrize('cause, why', [(_supervisor_killed, 'stream stopped'),
                                        (_platform_safe_stop, 'platform controller is in safe stop'),
                                        (_platform_stands_still, 'stood still'),
                                        (_motion_invalid, 'motion estimate is invalid')])
def test_the_interlock_drops_the_arc_of_a_robot_that_stopped(ros_graph, ros_node, emulators, tmp_path, cause, why):
    # command_timeout_s 10 s and a 10 s board watchdog: the drop can only be the interlock's
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, watchdog_s=10.0, command_timeout_s=10.0)
    rig.sup.post_flow_s, rig.sup.max_standstill_s = 1.5, 0.3
    rig.strike()
    since = len(rig.diag.statuses)
    cause(rig)
    wait_until(lambda: not rig.emu.outputs()[1], 10, ros_node.spin, f'contactor open ({why})',
               on_timeout=ros_graph.report)
    assert rig.emu.outputs()[0], 'gas post flow after the abnormal arc off'
    st = rig.diag.wait(lambda s: s.level == ERR and why in s.message, f'ERROR naming why: {why}', ros_graph,
                       since=since)
    assert int(Diag.value(st, 'abnormal_arc_offs')) == 1
    wait_until(lambda: rig.emu.outputs() == (False, False), 10, ros_node.spin, 'gas off after the post flow')


@pytest.mark.parametrize('phase', ['arc_start', 'travel', 'ramp_down', 'crater_fill'])
def test_estop_in_each_arc_phase_drops_arc_and_gas_without_post_flow(ros_graph, ros_node, emulators, tmp_path,
                                                                     phase):
    rig = Rig(ros_graph, ros_node, emulators, tmp_path, watchdog_s=10.0, command_timeout_s=10.0)
    rig.sup.phase_with_arc, rig.sup.post_flow_s = phase, 5.0
    rig.sup.v = 0.0 if phase in ('arc_start', 'crater_fill') else 0.0075
    rig.strike()
    rig.estop(True)
    # the supervisor keeps asking for both: the e-stop wins at once, the gas too (no post flow)
    wait_until(lambda: rig.emu.outputs() == (False, False), 10, ros_node.spin, f'arc and gas off on e-stop in {phase}',
               on_timeout=ros_graph.report)
    st = rig.diag.wait(lambda s: 'e-stop' in s.message, 'the e-stop on /diagnostics', ros_graph)
    assert int(Diag.value(st, 'abnormal_arc_offs')) == 0          # not a drop with post flow: all off
    rig.estop(False)
