"""Fault matrix, weld-cycle side: the weld supervisor's abort and cancel paths that a probe can drive.

One real weld_supervisor process serves the module; its inputs are played by the scripted world
(test_support/wmm_test_support/weld_world.py, 50 Hz, wall stamps) with a schedule whose phases last long enough
(about a second) to inject a fault in a chosen phase when /wmm/cycle first shows it. Each row checks:

- the result: ABORTED (CANCELLED for a cancel) with the reason naming the fault and the phase;
- the arc off within one control period of the fault: the arc is off in every /wmm/weld/command from
  the second sample stamped at/after the fault on (the fault reaches the supervisor with the next
  sample at the latest, and the cycle switches the arc off in the step that sees it);
- the travel stopped: v_R = 0 from that step on, /wmm/cycle disabled at the end;
- the gas post-flow after an abort in a gas phase (gas on, arc off), then everything off;
- the reason on /diagnostics (ERROR 'last weld aborted: <reason>'); the supervisor alive.

The weld board's rows here play its WeldState from the probe (the arc fails to ignite, drops in
travel, the board's state stream stops); the same faults through the real weld-board driver and its
emulator (the port vanishing) belong to the weld-board side and the sim graph.
"""
from __future__ import annotations

import time

import pytest

pytest.importorskip('rclpy')

from wmm_control import topics  # noqa: E402
from wmm_test_support.graph_probe import DiagnosticsWatch, GraphProbe, wait_until  # noqa: E402
from wmm_sim.process_graph import RosGraph  # noqa: E402
from wmm_test_support.weld_world import World  # noqa: E402
from wmm_control.nodes.weld_client import send_goal, watch_goal_status  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]
_SLOW = """    pre_flow_s: 1.0
    acquire_dwell_s: 1.0
    acceleration: 0.01
    deceleration: 0.005
    crater_fill_s: 1.0
    post_flow_s: 1.0
    arc_establish_timeout_s: 3.0
"""
# slow: an arc lost in travel aborts (max_restarts 0); slow_restart: it is struck again behind the loss
OVERLAP = 0.005
SLOW = ('schedules:\n  slow:\n' + _SLOW + '    max_restarts: 0\n  slow_restart:\n' + _SLOW
        + f'    max_restarts: 2\n    restart_overlap: {OVERLAP}\n    restart_backtrack_speed: 0.005\n')
SENSOR_TIMEOUT_S = 0.3
COMMAND_TIMEOUT_S = 0.5
WELD_STATE_TIMEOUT_S = 0.5
ARC_ESTABLISH_TIMEOUT_S = 3.0
ARC_OFF = 'arc off within one control period, v_R 0'
AFTER = 'gas post-flow, all off, reason in result + /diagnostics, supervisor alive'


class Rig:
    def __init__(self, rclpy_session, tmp):
        from rclpy.action import ActionClient
        from wmm_msgs.action import Weld
        from wmm_control.nodes.specs import weld_supervisor_spec
        f = tmp / 'schedules.yaml'
        f.write_text(SLOW)
        self.graph = RosGraph(tmp / 'logs')
        spec = weld_supervisor_spec(schedule_file=str(f), extra_parameters={
            'sensor_timeout_s': SENSOR_TIMEOUT_S, 'command_timeout_s': COMMAND_TIMEOUT_S,
            'weld_state_timeout_s': WELD_STATE_TIMEOUT_S})
        self.proc = self.graph.start(spec.package, spec.executable, spec.name, params=spec.parameters)
        self.probe = GraphProbe.own(rclpy_session.create_node('wmm_test_weld_fault_matrix'))
        self.world = World(self.probe)
        self.world.board = True
        self.diag = DiagnosticsWatch(self.probe, topics.WELD_SUPERVISOR)
        self.Weld = Weld
        self.client = ActionClient(self.probe.node, Weld, topics.WELD_ACTION)
        self.goal_status = watch_goal_status(self.probe.node, topics.WELD_ACTION)
        wait_until(self.client.server_is_ready, 30, self.probe.spin, 'the weld action server',
                   on_timeout=self.graph.report)

    def ready(self):
        """Every input good again and the supervisor's checks passing."""
        w = self.world
        w.on_phase.clear()
        w.estop(False)
        w.ignite = w.joints = w.contact = w.touch = w.board = w.motion = True
        self.diag.wait(lambda s: self.diag.value(s, 'checks') == 'pass' and s.message.startswith(('idle', 'last',
                                                                                                   'goal')),
                       'every check passing', self.graph, timeout=30)

    def weld(self, length=0.02, schedule='slow', feedback=None):
        # 0.02 m at 7.5 mm/s: ~2.7 s of travel, past the speed ramps (2.8 mm up, 5.6 mm down) and every
        # timeout injected in travel (0.3-0.5 s); each row reaching crater fill welds it all in real time
        deadline = time.monotonic() + 20
        handle = send_goal(self.client, self.Weld, self.Weld.Goal(travel_speed=0.0075, length=length,
                                                                  schedule=schedule),
                           self.goal_status, self.probe.spin, lambda: time.monotonic() > deadline,
                           feedback_callback=feedback)
        assert handle is not None and handle.accepted, self.graph.report()
        return handle

    def result(self, handle):
        fut = handle.get_result_async()
        wait_until(fut.done, 60, self.probe.spin, 'the weld result', on_timeout=self.graph.report)
        return fut.result().result

    def inject_in(self, phase, action):
        """Run ``action`` when /wmm/cycle first shows ``phase``; returns a dict with the fault's time."""
        at = {}

        def fire():
            at['t'] = self.probe.node.get_clock().now().nanoseconds * 1e-9
            action()
        self.world.on_phase[phase] = fire
        return at

    def close(self):
        self.client.destroy()
        self.graph.stop_all()
        self.probe.close()


@pytest.fixture(scope='module')
def rig(rclpy_session, tmp_path_factory):
    r = Rig(rclpy_session, tmp_path_factory.mktemp('weld_fault_matrix'))
    try:
        yield r
    finally:
        r.close()


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _check_stop(rig, t_fault: float, gas_phase: bool, n_welds: int, n_cycles: int):
    """Arc off and v_R = 0 from the second sample stamped at/after ``t_fault`` on; post flow; all off."""
    w = rig.world
    wait_until(lambda: not w.cycles[-1].enable and not w.welds[-1].gas_on, 20, rig.probe.spin, 'everything off',
               on_timeout=rig.graph.report)
    wait_until(lambda: sum(1 for s in w.stamps if s >= t_fault) >= 3, 10, rig.probe.spin, 'samples after the fault')
    wait_until(lambda: w.welds and _stamp(w.welds[-1]) >= [s for s in w.stamps if s >= t_fault][1], 10,
               rig.probe.spin, 'the commands of those samples')
    t_off = [s for s in w.stamps if s >= t_fault][1]        # one control period after the fault's sample
    welds = [m for m in w.welds[n_welds:] if _stamp(m) >= t_off - 1e-6]
    cycles = [m for m in w.cycles[n_cycles:] if _stamp(m) >= t_off - 1e-6]
    assert welds and cycles
    assert not any(m.arc_on for m in welds), [(round(_stamp(m) - t_fault, 3), m.arc_on) for m in welds[:5]]
    assert all(m.v_r == 0.0 for m in cycles), [(round(_stamp(m) - t_fault, 3), m.v_r) for m in cycles[:5]]
    if gas_phase:
        assert any(m.gas_on and not m.arc_on for m in welds), 'no gas post-flow after the abort'
    assert rig.proc.alive(), rig.graph.report()


def _abort_row(rig, phase, inject, words, arm=None):
    rig.ready()
    w = rig.world
    if arm is not None:
        arm()
    n_welds, n_cycles, since = len(w.welds), len(w.cycles), len(rig.diag.statuses)
    at = rig.inject_in(phase, inject)
    handle = rig.weld()
    res = rig.result(handle)
    assert res.outcome == rig.Weld.Result.ABORTED, (res.outcome, res.reason)
    assert words in res.reason and phase in res.reason, res.reason
    assert 't' in at, 'the fault was never injected'
    _check_stop(rig, at['t'], phase != 'acquire', n_welds, n_cycles)
    st = rig.diag.wait(lambda s: s.message == f'last weld aborted: {res.reason}', 'the abort on /diagnostics',
                       rig.graph, since=since)
    from diagnostic_msgs.msg import DiagnosticStatus
    assert res.reason in st.message and st.level == DiagnosticStatus.ERROR, st.message
    return res


def _stream_stops_in_travel(rig, stream, timeout_s, check_reason):
    """The world's ``stream`` (a World flag) stops when /wmm/cycle first shows travel; ``check_reason(res)``
    asserts the result. The fault is the stream's age passing ``timeout_s``: from its last sample's stamp."""
    rig.ready()
    w = rig.world
    n_welds, n_cycles = len(w.welds), len(w.cycles)
    inj = rig.inject_in('travel', lambda: setattr(w, stream, False))
    res = rig.result(rig.weld())
    check_reason(res)
    t_fault = max(s for s in w.stamps if s <= inj['t']) + timeout_s
    _check_stop(rig, t_fault, True, n_welds, n_cycles)
    rig.diag.wait(lambda s: res.reason in s.message, 'the abort on /diagnostics', rig.graph, since=0)


@pytest.mark.parametrize('phase', ['acquire', 'pre_flow', 'arc_start', 'travel', 'ramp_down', 'crater_fill'])
@pytest.mark.fault_matrix(fault='weld cycle: e-stop in a phase', checked=f'ABORTED "e-stop in <phase>"; {ARC_OFF}; '
                          f'{AFTER}')
def test_estop_in_a_phase(rig, phase):
    hold = (lambda: setattr(rig.world, 'ignite', False)) if phase == 'arc_start' else None
    _abort_row(rig, phase, lambda: rig.world.estop(True), 'e-stop in', arm=hold)


@pytest.mark.fault_matrix(fault='weld cycle: a sensor goes stale in travel (joint states stop)',
                          checked=f'ABORTED "sensor stale in travel: joint sensors"; {ARC_OFF} after the '
                          f'timeout; {AFTER}')
def test_sensor_stale_in_travel(rig):
    def reason(res):
        assert res.outcome == rig.Weld.Result.ABORTED and 'sensor stale in travel' in res.reason, res.reason
        assert 'joint' in res.reason, res.reason
    _stream_stops_in_travel(rig, 'joints', SENSOR_TIMEOUT_S, reason)


@pytest.mark.fault_matrix(fault="weld cycle: the platform's motion goes silent in travel (commands still come)",
                          checked=f'ABORTED "controller silent in travel: platform motion"; {ARC_OFF} after '
                          f'command_timeout_s; {AFTER}')
def test_platform_motion_silent_in_travel(rig):
    """The measured speed decides that the travel stopped: its stream silent is a silent controller."""
    def reason(res):
        assert res.outcome == rig.Weld.Result.ABORTED, (res.outcome, res.reason)
        assert res.reason == 'controller silent in travel: platform motion', res.reason
    _stream_stops_in_travel(rig, 'motion', COMMAND_TIMEOUT_S, reason)


@pytest.mark.parametrize('phase', ['travel', 'crater_fill'])
@pytest.mark.fault_matrix(fault='weld cycle: touch-sensor contact lost mid-seam',
                          checked=f'ABORTED "touch sensor lost contact mid-seam" (not a seam end); {ARC_OFF}; '
                          f'{AFTER}')
def test_contact_lost_mid_seam(rig, phase):
    _abort_row(rig, phase, lambda: setattr(rig.world, 'contact', False), 'mid-seam')


@pytest.mark.parametrize('phase', ['acquire', 'pre_flow', 'arc_start', 'travel', 'crater_fill'])
@pytest.mark.fault_matrix(fault='weld cycle: cancel in a phase',
                          checked='CANCELLED "cancelled by the operator in <phase>"; the controlled stop '
                          '(travel ramps down + crater fill); all off; idle on /diagnostics')
def test_cancel_in_a_phase(rig, phase):
    rig.ready()
    w = rig.world
    if phase == 'arc_start':
        w.ignite = False
    n_cycles, since = len(w.cycles), len(rig.diag.statuses)
    handle = rig.weld()
    wait_until(lambda: w.cycles[-1].phase == phase, 30, rig.probe.spin, phase, on_timeout=rig.graph.report)
    cancel = handle.cancel_goal_async()
    wait_until(cancel.done, 20, rig.probe.spin, 'the cancel response')
    res = rig.result(handle)
    assert res.outcome == rig.Weld.Result.CANCELLED, (res.outcome, res.reason)
    assert f'cancelled by the operator in {phase}' in res.reason, res.reason
    wait_until(lambda: not w.cycles[-1].enable and not w.welds[-1].gas_on and not w.welds[-1].arc_on, 20,
               rig.probe.spin, 'everything off', on_timeout=rig.graph.report)
    phases = [c.phase for c in w.cycles[n_cycles:]]
    if phase == 'travel':
        assert 'ramp_down' in phases and 'crater_fill' in phases, phases
    c = w.cycles[n_cycles:]           # no step in v_R: |dv| <= the schedule's acceleration bound * dt
    steps = [(round(_stamp(b) - _stamp(a), 3), b.v_r - a.v_r) for a, b in zip(c, c[1:])
             if abs(b.v_r - a.v_r) > 0.01 * max(_stamp(b) - _stamp(a), 0.0) + 1e-9]
    assert not steps, steps
    rig.diag.wait(lambda s: s.message.startswith('idle (last weld CANCELLED'), 'idle on /diagnostics', rig.graph,
                  since=since)
    assert rig.proc.alive(), rig.graph.report()


@pytest.mark.fault_matrix(fault='weld cycle: the arc fails to ignite (scripted board state)',
                          checked=f'ABORTED "arc failed to ignite" after arc_establish_timeout_s; {ARC_OFF}; {AFTER}')
def test_arc_fails_to_ignite(rig):
    rig.ready()
    w = rig.world
    w.ignite = False
    n_welds, n_cycles = len(w.welds), len(w.cycles)
    seen = rig.inject_in('arc_start', lambda: None)
    res = rig.result(rig.weld())
    assert res.outcome == rig.Weld.Result.ABORTED and 'arc failed to ignite' in res.reason, res.reason
    # the fault: the timeout from the phase's start (which is no later than the probe saw it)
    _check_stop(rig, seen['t'] + ARC_ESTABLISH_TIMEOUT_S, True, n_welds, n_cycles)
    rig.diag.wait(lambda s: res.reason in s.message, 'the abort on /diagnostics', rig.graph, since=0)


@pytest.mark.fault_matrix(fault='weld cycle: the arc drops in travel, max_restarts 0 (scripted board state)',
                          checked=f'ABORTED "arc lost in travel"; {ARC_OFF}; {AFTER}')
def test_arc_drops_in_travel(rig):
    res = _abort_row(rig, 'travel', lambda: setattr(rig.world, 'ignite', False), 'arc lost in')
    assert res.restarts == 0 and not res.restart_lost_at


def _travelled(cycles, n0):
    """The reference's distance [m] since /wmm/cycle message ``n0``: sum of v_R dt over its stamps."""
    c = cycles[n0:]
    return sum(a.v_r * (_stamp(b) - _stamp(a)) for a, b in zip(c, c[1:]))


def _restart_weld(rig, after_loss=None, restrikes=True, feedback=None):
    """A slow_restart weld of 0.03 m whose arc goes out 0.01 m into the travel; the world's power
    source strikes again once the cycle is in arc_recovery (``restrikes``) or never. ``after_loss``:
    called once /wmm/cycle first shows arc_recovery. Returns (handle, the cycle messages since the goal,
    the loss's wall time)."""
    rig.ready()
    w = rig.world
    n0 = len(w.cycles)
    handle = rig.weld(length=0.03, schedule='slow_restart', feedback=feedback)
    wait_until(lambda: w.cycles[-1].phase == 'travel', 30, rig.probe.spin, 'travel', on_timeout=rig.graph.report)
    wait_until(lambda: _travelled(w.cycles, n0) >= 0.01, 30, rig.probe.spin, '0.01 m of travel',
               on_timeout=rig.graph.report)
    seen = {}

    def recovering():
        seen['t'] = rig.probe.node.get_clock().now().nanoseconds * 1e-9
        if restrikes:
            w.ignite = True
        if after_loss is not None:
            after_loss()
    w.on_phase['arc_recovery'] = recovering
    t_loss = rig.probe.node.get_clock().now().nanoseconds * 1e-9
    w.ignite = False                  # the arc goes out with the contactor closed
    return handle, n0, t_loss, seen


@pytest.mark.fault_matrix(fault='weld cycle: the arc drops once in travel, re-strikes (slow_restart)',
                          checked='arc_recovery: arc off within one control period, v_R to 0 then < 0 (backs up, '
                          'arc off), strike; COMPLETED with 1 restart, re-struck restart_overlap behind the loss '
                          '+-1 mm (the result\'s restart_lost_at / restart_restruck_at); all off')
def test_arc_drops_once_in_travel_and_is_struck_again_behind_it(rig):
    w = rig.world
    fb = []
    handle, n0, t_loss, seen = _restart_weld(rig, feedback=lambda m: fb.append(m.feedback))
    res = rig.result(handle)
    assert 'arc_recovery' in [f.phase for f in fb], sorted({f.phase for f in fb})   # the action's feedback
    assert not any(f.arc_on for f in fb if f.phase == 'arc_recovery' and f.travel_speed < 0)
    assert res.outcome == rig.Weld.Result.COMPLETED, (res.outcome, res.reason)
    assert res.restarts == 1 and len(res.restart_lost_at) == len(res.restart_restruck_at) == 1, res
    overlap = res.restart_lost_at[0] - res.restart_restruck_at[0]
    assert overlap == pytest.approx(OVERLAP, abs=0.001), (res.restart_lost_at, res.restart_restruck_at)
    assert res.restart_lost_at[0] >= 0.01 - 1e-6
    assert 't' in seen, 'no arc_recovery on /wmm/cycle'
    cycles = w.cycles[n0:]
    rec = [c for c in cycles if c.phase == 'arc_recovery']
    assert rec and min(c.v_r for c in rec) == pytest.approx(-0.005), [c.v_r for c in rec][::20]
    order = []
    for c in cycles:
        if not order or order[-1] != c.phase:
            order.append(c.phase)
    assert order[order.index('travel'):order.index('done') + 1] == [
        'travel', 'arc_recovery', 'travel', 'ramp_down', 'crater_fill', 'post_flow', 'done'], order
    # the arc off from the second sample after the loss until the re-strike, never while backing up
    welds = [m for m in w.welds if _stamp(m) >= t_loss]
    t_off = [s for s in w.stamps if s >= t_loss][1]
    first_on = next(_stamp(m) for m in welds if _stamp(m) > t_off and m.arc_on)
    assert not any(m.arc_on for m in welds if t_off <= _stamp(m) < first_on)
    backing = [_stamp(c) for c in rec if c.v_r < 0]
    assert backing and max(backing) < first_on
    wait_until(lambda: not w.cycles[-1].enable and not w.welds[-1].gas_on, 20, rig.probe.spin, 'everything off')
    assert rig.proc.alive(), rig.graph.report()


@pytest.mark.fault_matrix(fault='weld cycle: the arc drops in travel and never strikes again (slow_restart)',
                          checked='ABORTED "arc lost in travel ... not re-struck in arc_recovery after 2 strikes '
                          '(max_restarts 2 ...)" after max_restarts strikes of arc_establish_timeout_s; '
                          f'arc and motion off; {AFTER}')
def test_arc_that_never_restrikes_aborts_after_max_restarts(rig):
    w = rig.world
    since = len(rig.diag.statuses)
    handle, n0, t_loss, seen = _restart_weld(rig, restrikes=False)
    res = rig.result(handle)
    assert res.outcome == rig.Weld.Result.ABORTED, (res.outcome, res.reason)
    assert 'arc lost in travel at' in res.reason and 'not re-struck in arc_recovery after 2 strikes' in res.reason
    assert 'max_restarts 2' in res.reason and res.restarts == 0, res.reason
    strikes = 0
    prev = False
    for m in w.welds:
        if _stamp(m) >= t_loss:
            strikes += int(m.arc_on and not prev)
        prev = m.arc_on
    assert strikes == 2, strikes
    wait_until(lambda: not w.cycles[-1].enable and not w.welds[-1].gas_on and not w.welds[-1].arc_on, 20,
               rig.probe.spin, 'everything off', on_timeout=rig.graph.report)
    last_on = max(i for i, m in enumerate(w.welds) if m.arc_on)
    assert any(m.gas_on and not m.arc_on for m in w.welds[last_on + 1:]), 'no gas post-flow after the abort'
    rig.diag.wait(lambda st: st.message == f'last weld aborted: {res.reason}', 'the abort on /diagnostics',
                  rig.graph, since=since)
    assert rig.proc.alive(), rig.graph.report()


@pytest.mark.fault_matrix(fault='weld cycle: e-stop while the arc is being recovered (backing up)',
                          checked=f'ABORTED "e-stop in arc_recovery"; {ARC_OFF}; {AFTER}')
def test_estop_during_the_arc_recovery(rig):
    w = rig.world
    n_welds, n_cycles, since = len(w.welds), len(w.cycles), len(rig.diag.statuses)
    at = {}

    def estop():
        at['t'] = rig.probe.node.get_clock().now().nanoseconds * 1e-9
        w.estop(True)
    handle, n0, t_loss, seen = _restart_weld(rig, after_loss=estop)
    res = rig.result(handle)
    assert res.outcome == rig.Weld.Result.ABORTED and res.reason == 'e-stop in arc_recovery', res.reason
    assert 't' in at and res.restarts == 0
    _check_stop(rig, at['t'], True, n_welds, n_cycles)
    rig.diag.wait(lambda st: st.message == f'last weld aborted: {res.reason}', 'the abort on /diagnostics',
                  rig.graph, since=since)


@pytest.mark.fault_matrix(fault='weld cycle: the weld board goes silent in travel (scripted board state)',
                          checked=f'ABORTED "weld board lost in travel"; {ARC_OFF} after weld_state_timeout_s; '
                          f'{AFTER}')
def test_weld_board_silent_in_travel(rig):
    def reason(res):
        assert res.outcome == rig.Weld.Result.ABORTED and 'weld board lost in travel' in res.reason, res.reason
    _stream_stops_in_travel(rig, 'board', WELD_STATE_TIMEOUT_S, reason)
