"""weld_cycle.py: the weld cycle's state machine on scripted runs (plain pytest, no ROS).

Every test drives the cycle with a small scripted world (the platform follows v_R with a lag, the
arc ignites after a delay, E_T converges while enabled, the seam may end) and checks the invariants
after EVERY step (:func:`check_invariants`): no arc with the reference stopped outside arc_start,
crater_fill and arc_recovery's strike, no arc with the reference backing up (v_R < 0 only in
arc_recovery), the arc on and the reference moving forwards during travel, arc => gas and enable,
enable off => v_R = 0, |v_R| ramped within the schedule's acceleration/deceleration and its sign changed
only through 0, phases only forward (but arc_recovery -> travel), done => everything off, the arc only on
an acquired seam and never after an abort.
"""
import dataclasses
import math

import pytest

from wmm_control import weld_cycle as wc
from wmm_control.weld_cycle import (ABORTED, CANCELLED, COMPLETED, PHASES, RECOVERY_STEPS, CycleInputs, GoalError,
                                    WeldCycle, WeldGoal, check_reason, failing_checks, resolve_goal)
from wmm_control.weld_schedule import WeldSchedule

DT = 0.01
SCHED = WeldSchedule()
NO_RESTART = dataclasses.replace(SCHED, max_restarts=0)
V = 0.0075
NORMAL = [p for p in PHASES if p != 'arc_recovery']   # a weld without an arc loss


def healthy(t, **kw):
    base = dict(t=t, sensors_fresh=True, stale='', touch_in_contact=True, touch_in_range=True,
                seam_end_detected=False, e1=0.0, e2=0.0, e3=0.0, arm_in_workspace=True, estop=False,
                controllers_alive=True, silent='', controllers_safe_stop=False, weld_board_ok=True, weld_board='',
                arc_established=False, arc_lost=False, distance=0.0, speed=0.0, cancel_requested=False)
    base.update(kw)
    return CycleInputs(**base)


def check_invariants(cycle, inp, prev, out, dt):
    s, g = cycle.schedule, cycle.goal
    assert out.phase in PHASES
    assert (PHASES.index(out.phase) >= PHASES.index(prev.phase)
            or (prev.phase, out.phase) == ('arc_recovery', 'travel')), f'phase went back {prev.phase} -> {out.phase}'
    if out.arc_on:
        assert out.gas_on and out.enable, out
        assert cycle.acquired, 'arc on a seam that was never acquired'
        assert out.outcome != ABORTED, 'arc on after an abort'
        assert out.phase in ('arc_start', 'travel', 'arc_recovery', 'ramp_down', 'crater_fill'), out
        assert out.v_r >= 0.0, 'arc on with the reference backing up'
        if out.phase == 'arc_recovery':
            assert out.v_r == 0.0 and cycle.recovery_step == 'strike', (out, cycle.recovery_step)
    if out.arc_on and out.v_r == 0.0:
        assert out.phase in ('arc_start', 'crater_fill', 'arc_recovery'), f'arc on with travel stopped in {out.phase}'
    if out.phase == 'travel':
        assert out.arc_on and out.enable and out.v_r > 0.0, f'travel without arc or motion: {out}'
    if out.v_r < 0.0:
        assert out.phase == 'arc_recovery' and not out.arc_on, out
    if not out.enable:
        assert out.v_r == 0.0
    assert -s.restart_backtrack_speed - 1e-15 <= out.v_r <= g.travel_speed + 1e-15
    assert prev.v_r * out.v_r >= 0.0, f'v_R changed sign without a stop: {prev.v_r} -> {out.v_r}'
    assert abs(out.v_r) - abs(prev.v_r) <= s.acceleration * dt + 1e-12, 'v_R step up beyond the acceleration'
    if out.enable and not inp.controllers_safe_stop:
        assert abs(prev.v_r) - abs(out.v_r) <= s.deceleration * dt + 1e-12, 'v_R step down beyond the deceleration'
    if out.done:
        assert not (out.gas_on or out.arc_on or out.enable) and out.outcome is not None
    if out.outcome == ABORTED:
        assert not out.arc_on and not out.enable and out.v_r == 0.0
    if out.gas_on:
        assert out.phase in wc.GAS_PHASES


class World:
    """A scripted plant/weld board/touch sensor the cycle is stepped against."""

    def __init__(self, e2_0=0.002, e3_0=0.02, ignition_s=0.1, seam_length=math.inf, e2_travel=0.0):
        self.t = 0.0
        self.distance = 0.0
        self.speed = 0.0
        self.e2, self.e3 = e2_0, e3_0
        self.ignition_s = ignition_s
        self.fail_ignite = False
        self.arc_dropped = False
        self.stuck_speed = None            # a platform that does not stop
        self.seam_length = seam_length
        self.e2_travel = e2_travel
        self._arc_cmd_since = None
        self.overrides = {}

    def inputs(self, cancel=False):
        end = self.distance >= self.seam_length
        kw = dict(e1=-0.01545 * math.sin(self.e3), e2=self.e2 + (self.e2_travel if self.speed > 0 else 0.0),
                  e3=self.e3, distance=self.distance, speed=self.speed,
                  arc_established=(self._arc_cmd_since is not None and not self.fail_ignite
                                   and not self.arc_dropped and self.t - self._arc_cmd_since >= self.ignition_s - 1e-9),
                  touch_in_contact=not end, touch_in_range=not end, seam_end_detected=end,
                  cancel_requested=cancel)
        kw.update(self.overrides)
        return healthy(self.t, **kw)

    def apply(self, out):
        self.t = round(self.t + DT, 9)
        if out.enable:
            self.speed += (out.v_r - self.speed) * (1.0 - math.exp(-DT / 0.05))
            self.e2 *= math.exp(-DT / 0.3)
            self.e3 *= math.exp(-DT / 0.3)
        else:
            self.speed = 0.0
        if self.stuck_speed is not None:
            self.speed = self.stuck_speed
        self.distance += self.speed * DT
        if out.arc_on:
            if self._arc_cmd_since is None:
                self._arc_cmd_since = self.t
        else:
            self._arc_cmd_since = None


def run(goal=WeldGoal(V, 0.05), sched=SCHED, world=None, when=None, max_t=200.0):
    """Run a cycle to done; ``when(cycle, world, out)`` is called before each step to script events
    (returning True requests a cancel). Returns (cycle, trace of (inputs, output))."""
    world = world or World()
    cycle = WeldCycle(sched, goal)
    prev = cycle.start(world.t)
    assert prev.phase == 'checks'
    trace = []
    while not prev.done:
        assert world.t < max_t, f'the cycle did not end (phase {prev.phase})'
        cancel = bool(when(cycle, world, prev)) if when else False
        inp = world.inputs(cancel)
        out = cycle.step(inp)
        check_invariants(cycle, inp, prev, out, DT)
        trace.append((inp, out))
        world.apply(out)
        prev = out
    return cycle, trace


def phases(trace):
    seen = []
    for _, out in trace:
        if not seen or seen[-1] != out.phase:
            seen.append(out.phase)
    return seen


def on_phase(phase, after_s=0.0, **overrides):
    """Set world overrides once the cycle has been ``after_s`` in ``phase``."""
    state = {}

    def when(cycle, world, out):
        if out.phase == phase and 'since' not in state:
            state['since'] = world.t
        if 'since' in state and world.t - state['since'] >= after_s - 1e-9:
            world.overrides.update(overrides)
            state.setdefault('fault_t', world.t)
        return False
    when.state = state
    return when


def fault_step(trace, t):
    return next(out for inp, out in trace if inp.t >= t)


# --- the full cycle ----------------------------------------------------------------------------------
def test_full_cycle_every_phase_in_order_to_the_length():
    cycle, trace = run(WeldGoal(V, 0.05))
    assert phases(trace) == NORMAL[2:]             # checks passes on the first step
    res = cycle.result()
    assert res.outcome == COMPLETED and 'length 0.05 m reached' in res.reason
    assert res.distance == pytest.approx(0.05, abs=0.002)
    assert res.speed_at_arc_on == pytest.approx(0.0, abs=1e-4)       # struck at rest
    assert res.arc_on_at is not None and res.arc_off_at is not None
    assert res.arc_off_at - res.arc_on_at == pytest.approx(res.distance)
    assert res.e2_rms < SCHED.acquire_tol_e2
    assert res.duration == pytest.approx(trace[-1][0].t)
    # the travel reached the goal's speed and the arc burned only from arc_start to crater_fill
    assert max(out.v_r for _, out in trace) == pytest.approx(V)
    assert {out.phase for _, out in trace if out.arc_on} == {'arc_start', 'travel', 'ramp_down', 'crater_fill'}
    # crater fill lasted the schedule's time with the arc on, post flow the gas
    crater = [inp.t for inp, out in trace if out.phase == 'crater_fill']
    assert crater[-1] - crater[0] >= SCHED.crater_fill_s - 1e-9
    post = [inp.t for inp, out in trace if out.phase == 'post_flow']
    assert post[-1] - post[0] >= SCHED.post_flow_s - 2 * DT


def test_full_cycle_to_the_seam_end():
    cycle, trace = run(WeldGoal(V, 0.0), world=World(seam_length=0.04))
    assert phases(trace) == NORMAL[2:]
    res = cycle.result()
    assert res.outcome == COMPLETED and 'seam end' in res.reason
    assert res.distance == pytest.approx(0.04, abs=0.003)
    assert cycle.seam_end


def test_seam_end_with_the_controllers_holding_still_goes_to_crater_fill():
    """At the seam's end the controllers see the touch sensor out of range and hold still (safe stop):
    expected, not a fault; the travel is stopped, so crater fill follows at once."""
    world = World(seam_length=0.03)

    def when(cycle, w, out):
        if cycle.seam_end:
            w.overrides['controllers_safe_stop'] = True
    cycle, trace = run(WeldGoal(V, 0.0), world=world, when=when)
    assert cycle.result().outcome == COMPLETED
    assert 'crater_fill' in phases(trace)


def test_v_r_ramp_is_bounded_and_has_no_step():
    cycle, trace = run(WeldGoal(0.02, 0.1), sched=dataclasses.replace(SCHED, max_travel_speed=0.02))
    vs = [out.v_r for _, out in trace]
    ups = [b - a for a, b in zip(vs, vs[1:])]
    assert max(ups) <= SCHED.acceleration * DT + 1e-12
    assert -min(ups) <= SCHED.deceleration * DT + 1e-12
    t_first = next(inp.t for inp, out in trace if out.v_r > 0)
    t_full = next(inp.t for inp, out in trace if out.v_r >= 0.02 - 1e-12)
    assert t_full - t_first >= 0.02 / SCHED.acceleration - 2 * DT


def test_the_length_is_reached_with_the_braking_distance():
    """Ramp down starts early by v^2 / 2 deceleration: the reference stops at the goal's length."""
    cycle, trace = run(WeldGoal(V, 0.08))
    assert cycle.s_ref == pytest.approx(0.08, abs=V * DT + 1e-4)


def test_e2_rms_is_over_the_arc_on_travel():
    cycle, _ = run(WeldGoal(V, 0.04), world=World(e2_travel=0.0005))
    assert cycle.result().e2_rms == pytest.approx(0.0005, rel=0.05)


# --- aborts ------------------------------------------------------------------------------------------
ACTIVE = ('checks', 'acquire', 'pre_flow', 'arc_start', 'travel', 'ramp_down', 'crater_fill', 'post_flow')


def _assert_safe_abort(cycle, trace, fault_t, words, gas_was_on):
    res = cycle.result()
    assert res.outcome == ABORTED and words in res.reason, res.reason
    out = fault_step(trace, fault_t)                 # arc off within the step of the fault
    assert not out.arc_on and not out.enable and out.v_r == 0.0
    after = [o for i, o in trace if i.t >= fault_t]
    assert not any(o.arc_on or o.enable for o in after)
    if gas_was_on:
        assert after[0].gas_on and after[0].phase == 'post_flow', after[0]
        post = [i.t for i, o in trace if i.t >= fault_t and o.phase == 'post_flow']
        assert post[-1] - post[0] >= SCHED.post_flow_s - 2 * DT
    else:
        assert after[0].done
    assert trace[-1][1].done


@pytest.mark.parametrize('phase', ACTIVE)
def test_estop_in_every_phase(phase):
    when = on_phase(phase, after_s=0.02 if phase not in ('checks',) else 0.0, estop=True)
    cycle, trace = run(WeldGoal(V, 0.03), when=when)
    ft = when.state['fault_t']
    gas = phase in wc.GAS_PHASES
    if phase == 'post_flow':
        res = cycle.result()
        assert res.outcome == ABORTED and 'e-stop in post_flow' in res.reason
        assert fault_step(trace, ft).gas_on
    else:
        _assert_safe_abort(cycle, trace, ft, 'e-stop', gas)
    assert cycle.result().last_phase == phase


def test_arc_fails_to_ignite():
    world = World()
    world.fail_ignite = True
    cycle, trace = run(world=world)
    res = cycle.result()
    assert res.outcome == ABORTED and 'arc failed to ignite within 1 s' in res.reason
    assert res.distance == 0.0 and res.arc_on_at is None
    t_arc = [i.t for i, o in trace if o.phase == 'arc_start']
    assert t_arc[-1] - t_arc[0] == pytest.approx(SCHED.arc_establish_timeout_s, abs=DT + 1e-9)
    assert phases(trace)[-2:] == ['post_flow', 'done']
    assert not any(o.v_r > 0 for _, o in trace)       # no travel without the arc


def test_arc_drops_mid_travel_without_restarts_aborts():
    """max_restarts 0: an arc lost in travel aborts the weld, as any fault."""
    def when(cycle, w, out):
        if out.phase == 'travel' and w.distance > 0.01:
            w.arc_dropped = True
            when.t = getattr(when, 't', w.t)
    cycle, trace = run(WeldGoal(V, 0.05), sched=NO_RESTART, when=when)
    _assert_safe_abort(cycle, trace, when.t, 'arc lost in travel', True)
    assert cycle.result().distance == pytest.approx(0.01, abs=0.001)
    assert 'arc_recovery' not in phases(trace) and cycle.result().restarts == 0


@pytest.mark.parametrize('phase', ['acquire', 'pre_flow', 'arc_start', 'travel', 'ramp_down', 'crater_fill'])
@pytest.mark.parametrize('fault, words', [
    (dict(weld_board_ok=False, weld_board='state 0.400 s old (timeout 0.3 s)'),
     'weld board lost in'),
    (dict(sensors_fresh=False, stale='touch sensor'), 'sensor stale'),
    (dict(touch_in_contact=False), 'lost contact mid-seam'),
    (dict(touch_in_range=False), 'reading out of range mid-seam'),
    (dict(controllers_safe_stop=True), 'controller in safe stop'),
    (dict(controllers_alive=False, silent='platform motion'), 'controller silent'),
    (dict(arm_in_workspace=False), 'arm left its workspace'),
], ids=['board_lost', 'sensor_stale', 'contact_lost', 'touch_out_of_range', 'safe_stop', 'controller_silent',
        'workspace'])
def test_each_fault_in_each_phase_aborts_safely(phase, fault, words):
    when = on_phase(phase, after_s=0.02, **fault)
    cycle, trace = run(WeldGoal(V, 0.03), when=when)
    _assert_safe_abort(cycle, trace, when.state['fault_t'], words, phase in wc.GAS_PHASES)
    assert phase in cycle.result().reason


def test_a_silent_motion_stream_in_crater_fill_aborts_and_names_it():
    """In crater fill the measured speed says the travel stopped: with the platform's motion silent (its
    last v_P may be 0 while the robot still moves) the cycle aborts instead of counting the fill."""
    when = on_phase('crater_fill', after_s=0.0, controllers_alive=False, silent='platform motion', speed=0.0)
    cycle, trace = run(WeldGoal(V, 0.03), when=when)
    _assert_safe_abort(cycle, trace, when.state['fault_t'], 'controller silent in crater_fill: platform motion',
                       True)
    assert failing_checks(healthy(0.0, controllers_alive=False, silent='platform motion')) == [
        'controllers alive (platform motion silent)']


def test_torch_off_the_seam_during_travel_aborts():
    def when(cycle, w, out):
        if out.phase == 'travel' and w.distance > 0.005:
            w.overrides['e2'] = 0.004
            when.t = getattr(when, 't', w.t)
    cycle, trace = run(WeldGoal(V, 0.05), when=when)
    _assert_safe_abort(cycle, trace, when.t, 'torch off the seam', True)


def test_seam_end_before_the_weld_started_aborts():
    when = on_phase('pre_flow', after_s=0.1, seam_end_detected=True, touch_in_contact=False)
    cycle, trace = run(WeldGoal(V, 0.03), when=when)
    _assert_safe_abort(cycle, trace, when.state['fault_t'], 'seam end reached in pre_flow', True)


def test_acquire_timeout_aborts_without_arc():
    world = World(e2_0=0.002)
    world.overrides['e2'] = 0.002                   # the torch never settles
    cycle, trace = run(world=world)
    res = cycle.result()
    assert res.outcome == ABORTED and 'acquire timed out after 15 s' in res.reason and '2.00 mm' in res.reason
    assert not any(o.gas_on or o.arc_on for _, o in trace)
    assert phases(trace) == ['acquire', 'done']


def test_acquire_needs_the_dwell_inside_the_tolerance():
    """E_T inside the tolerance, then out for a step, then in: the dwell restarts from the last entry."""
    sched = dataclasses.replace(SCHED, acquire_dwell_s=0.3)
    cycle = WeldCycle(sched, WeldGoal(V, 0.03))
    prev = cycle.start(0.0)
    t = 0.0
    script = [0.0] * 20 + [0.001] + [0.0] * 40
    entered = None
    for k, e2 in enumerate(script):
        t = round(t + DT, 9)
        inp = healthy(t, e2=e2)
        out = cycle.step(inp)
        check_invariants(cycle, inp, prev, out, DT)
        prev = out
        if out.phase == 'pre_flow' and entered is None:
            entered = t
    # the out-of-tolerance sample at step 21 (t = 0.21 s) restarts the dwell: pre_flow at 0.22 + 0.3
    assert entered == pytest.approx(0.52, abs=1e-9)


def test_crater_fill_waits_for_the_travel_to_stop():
    def when(cycle, w, out):
        if out.phase == 'crater_fill':
            w.stuck_speed = 0.002
    cycle, trace = run(WeldGoal(V, 0.03), when=when)
    res = cycle.result()
    assert res.outcome == ABORTED and 'travel did not stop within 3 s' in res.reason


def test_travel_timeout():
    sched = dataclasses.replace(SCHED, travel_timeout_s=1.0)
    cycle, trace = run(WeldGoal(V, 0.5), sched=sched)
    res = cycle.result()
    assert res.outcome == ABORTED and 'travel timed out after 1 s' in res.reason


def test_ramp_down_timeout():
    sched = dataclasses.replace(SCHED, ramp_down_timeout_s=0.2, deceleration=0.0001, max_travel_speed=0.01)
    cycle, trace = run(WeldGoal(V, 0.02), sched=sched)
    assert cycle.result().outcome == ABORTED and 'ramp down timed out' in cycle.result().reason


# --- cancel ------------------------------------------------------------------------------------------
@pytest.mark.parametrize('phase', ACTIVE)
def test_cancel_in_every_phase_is_the_controlled_stop(phase):
    state = {}

    def when(cycle, w, out):
        if out.phase == phase and 'since' not in state:
            state['since'] = w.t
        delay = {'checks': 0.0, 'travel': 1.0}.get(phase, 0.02)    # travel: at speed
        if 'since' in state and w.t - state['since'] >= delay - 1e-9:
            state.setdefault('t', w.t)
            return True
        return False
    cycle, trace = run(WeldGoal(V, 0.05), when=when)
    res = cycle.result()
    assert res.outcome == CANCELLED and 'cancelled by the operator' in res.reason, res.reason
    seen_after = phases([(i, o) for i, o in trace if i.t >= state['t']])
    expected = {
        'checks': ['done'], 'acquire': ['done'],
        'pre_flow': ['post_flow', 'done'], 'arc_start': ['post_flow', 'done'],
        'travel': ['ramp_down', 'crater_fill', 'post_flow', 'done'],
        'ramp_down': ['ramp_down', 'crater_fill', 'post_flow', 'done'],
        'crater_fill': ['crater_fill', 'post_flow', 'done'],
        'post_flow': ['post_flow', 'done'],
    }[phase]
    assert seen_after == expected


def test_a_fault_during_the_cancel_stop_overrides_cancelled():
    state = {}

    def when(cycle, w, out):
        if out.phase == 'travel' and w.distance > 0.01:
            state.setdefault('t', w.t)
        if out.phase == 'ramp_down' and 't' in state:
            w.overrides['estop'] = True
        return 't' in state
    cycle, trace = run(WeldGoal(V, 0.05), when=when)
    res = cycle.result()
    assert res.outcome == ABORTED and 'e-stop in ramp_down' in res.reason


# --- checks and goals --------------------------------------------------------------------------------
@pytest.mark.parametrize('kw, name', [
    (dict(estop=True), 'no e-stop'),
    (dict(sensors_fresh=False, stale='joint sensors'), 'sensors fresh (joint sensors stale)'),
    (dict(touch_in_contact=False), 'touch sensor in contact'),
    (dict(touch_in_range=False), 'touch sensor in range'),
    (dict(e2=math.nan), 'touch sensor in range'),
    (dict(arm_in_workspace=False), 'arm in workspace'),
    (dict(controllers_alive=False), 'controllers alive'),
    (dict(controllers_safe_stop=True), 'controllers not in safe stop'),
    (dict(weld_board_ok=False), 'weld board ready'),
    (dict(arc_established=True), 'arc off'),
])
def test_failing_checks_are_named(kw, name):
    inp = healthy(0.0, **kw)
    assert failing_checks(inp) == [name]
    assert check_reason(inp) == f'check failed: {name}'
    assert failing_checks(healthy(0.0)) == [] and check_reason(healthy(0.0)) == ''


def test_checks_that_do_not_pass_abort_after_their_timeout():
    world = World()
    world.overrides['touch_in_contact'] = False
    cycle, trace = run(world=world)
    res = cycle.result()
    assert res.outcome == ABORTED and 'check failed: touch sensor in contact' in res.reason
    assert 'checks timed out after 1 s' in res.reason
    assert phases(trace) == ['checks', 'done']


def test_checks_that_pass_within_the_timeout_continue():
    def when(cycle, w, out):
        w.overrides = {'touch_in_contact': False} if w.t < 0.3 else {}
    cycle, trace = run(WeldGoal(V, 0.02), when=when)
    assert cycle.result().outcome == COMPLETED


def test_resolve_goal():
    assert resolve_goal(0.0, 0.0, SCHED, 0.0075) == WeldGoal(0.0075, 0.0)
    assert resolve_goal(0.0, 0.4, dataclasses.replace(SCHED, travel_speed=0.005), 0.0075) == WeldGoal(0.005, 0.4)
    assert resolve_goal(0.01, 0.4, SCHED, 0.0075) == WeldGoal(0.01, 0.4)
    with pytest.raises(GoalError, match='above the schedule'):
        resolve_goal(0.05, 0.4, SCHED, 0.0075)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(GoalError, match='length'):
            resolve_goal(0.0, bad, SCHED, 0.0075)
        with pytest.raises(GoalError, match='travel_speed'):
            resolve_goal(bad, 0.0, SCHED, 0.0075)
    with pytest.raises(GoalError, match='no travel speed'):
        resolve_goal(0.0, 0.0, SCHED, 0.0)


def test_a_goal_longer_than_the_schedule_allows_is_rejected():
    s = dataclasses.replace(SCHED, max_length=2.0)
    assert resolve_goal(0.0, 2.0, s, 0.0075).length == 2.0
    assert resolve_goal(0.0, 0.0, s, 0.0075).length == 0.0          # 0: to the seam's end, never too long
    for too_long in (2.0001, 1e9):
        with pytest.raises(GoalError, match="above the schedule 'default'.s max_length 2 m"):
            resolve_goal(0.0, too_long, s, 0.0075)


def test_cycle_refuses_a_bad_goal_and_bad_time():
    with pytest.raises(GoalError):
        WeldCycle(SCHED, WeldGoal(0.0, 0.1))
    with pytest.raises(GoalError):
        WeldCycle(SCHED, WeldGoal(V, -0.1))
    c = WeldCycle(SCHED, WeldGoal(V, 0.1))
    out = c.step(healthy(0.0))
    assert out.phase == 'idle' and not (out.enable or out.gas_on or out.arc_on)
    with pytest.raises(ValueError, match='finite'):
        c.start(math.nan)
    c.start(0.0)
    with pytest.raises(RuntimeError):
        c.start(0.1)
    with pytest.raises(ValueError, match='finite'):
        c.step(healthy(math.inf))


def test_done_is_final():
    cycle, trace = run(WeldGoal(V, 0.02))
    last = cycle.output
    assert cycle.step(healthy(trace[-1][0].t + 1.0, estop=True, cancel_requested=True)) == last


def test_feedback_fields():
    cycle, trace = run(WeldGoal(V, 0.02))
    fb = wc.feedback_fields(cycle, trace[-1][0])
    assert set(fb) == {'phase', 'distance', 'travel_speed', 'e1', 'e2', 'e3', 'arc_on'}
    assert fb['phase'] == 'done' and fb['distance'] == pytest.approx(cycle.result().distance)


@pytest.mark.parametrize('bad', [
    dict(phase='pre_flow', arc_on=True, gas_on=True, enable=True),            # arc on, travel stopped
    dict(phase='travel', arc_on=False, gas_on=True, enable=True, v_r=0.001),  # motion with the arc off
    dict(phase='travel', arc_on=True, gas_on=False, enable=True, v_r=0.001),  # arc without gas
    dict(phase='acquire', enable=False, v_r=0.001),                           # motion while disabled
    dict(phase='travel', arc_on=True, gas_on=True, enable=True, v_r=0.005),   # a step in v_R
    dict(phase='checks'),                                                     # a phase backwards
    dict(phase='acquire', enable=True, v_r=-0.00001),                         # backing up outside arc_recovery
])
def test_the_invariant_helper_catches_violations(bad):
    """The helper every test runs must be able to fail (a test that cannot fail is a defect)."""
    cycle = WeldCycle(SCHED, WeldGoal(V, 0.1))
    cycle._acquired = True
    prev = wc.CycleOutput('acquire', True, 0.0, False, False, '', False, None)
    base = dict(phase='acquire', enable=True, v_r=0.0, gas_on=False, arc_on=False, reason='', done=False,
                outcome=None)
    base.update(bad)
    with pytest.raises(AssertionError):
        check_invariants(cycle, healthy(0.01), prev, wc.CycleOutput(**base), DT)


@pytest.mark.parametrize('prev_v, bad', [
    (-0.0001, dict(arc_on=True, gas_on=True, v_r=-0.0001)),                  # the arc on while backing up
    (0.0001, dict(v_r=-0.00001)),                                             # v_R through 0 in one step
    (-0.001, dict(v_r=-0.001 - 0.0001)),                                      # |v_R| up beyond the acceleration
    (-0.001, dict(v_r=-0.001 + 0.0003)),                                      # |v_R| down beyond the deceleration
    (0.0, dict(arc_on=True, gas_on=True, v_r=0.0)),                           # the arc on in a step but strike
])
def test_the_invariant_helper_catches_recovery_violations(prev_v, bad):
    cycle = WeldCycle(SCHED, WeldGoal(V, 0.1))
    cycle._acquired = True
    cycle.recovery_step = 'back'
    prev = wc.CycleOutput('arc_recovery', True, prev_v, True, False, '', False, None)
    base = dict(phase='arc_recovery', enable=True, v_r=prev_v, gas_on=True, arc_on=False, reason='', done=False,
                outcome=None)
    base.update(bad)
    with pytest.raises(AssertionError):
        check_invariants(cycle, healthy(0.01), prev, wc.CycleOutput(**base), DT)
    check_invariants(cycle, healthy(0.01), prev, prev, DT)            # and the unchanged step passes
    cycle.recovery_step = 'strike'                                     # arc_recovery -> travel is allowed
    check_invariants(cycle, healthy(0.01), wc.CycleOutput('arc_recovery', True, 0.0, True, True, '', False, None),
                     wc.CycleOutput('travel', True, SCHED.acceleration * DT, True, True, '', False, None), DT)


def test_an_older_sample_changes_nothing():
    cycle = WeldCycle(SCHED, WeldGoal(V, 0.1))
    cycle.start(1.0)
    out = cycle.step(healthy(1.01))
    assert out.phase == 'acquire'
    assert cycle.step(healthy(0.5, estop=True)) == out        # reordered: ignored
    assert cycle.step(healthy(1.02, estop=True)).outcome == ABORTED


# --- arc restart (arc_recovery) ------------------------------------------------------------------------
def arc_loss_at(distance, restrikes=True):
    """The arc goes out once the world has travelled ``distance``; it strikes again once the contactor
    opened (``restrikes``) or never again."""
    state = {}

    def when(cycle, w, out):
        if 'lost' not in state and out.phase == 'travel' and w.distance >= distance:
            w.arc_dropped = True
            state['lost'] = w.t
        if 'lost' in state and not out.arc_on:
            w.arc_dropped = False        # the contactor opened: the power source may strike again
            w.fail_ignite = not restrikes
        return False
    when.state = state
    return when


def recovery_steps(trace, cycle_steps):
    seen = []
    for step in cycle_steps:
        if step and (not seen or seen[-1] != step):
            seen.append(step)
    return seen


def run_recording_steps(goal, sched=SCHED, world=None, when=None):
    """run() that also records the cycle's recovery_step after every step."""
    steps = []

    def wrapped(cycle, w, out):
        steps.append(cycle.recovery_step)
        return when(cycle, w, out) if when else False
    cycle, trace = run(goal, sched=sched, world=world, when=wrapped)
    steps = steps[1:] + [cycle.recovery_step]      # the step after each output
    return cycle, trace, steps


def test_one_arc_loss_restarts_behind_it_by_the_overlap_and_completes():
    when = arc_loss_at(0.02)
    cycle, trace, steps = run_recording_steps(WeldGoal(V, 0.05), when=when)
    res = cycle.result()
    assert res.outcome == COMPLETED and 'length 0.05 m reached' in res.reason, res.reason
    assert phases(trace) == ['acquire', 'pre_flow', 'arc_start', 'travel', 'arc_recovery', 'travel', 'ramp_down',
                             'crater_fill', 'post_flow', 'done']
    assert recovery_steps(trace, steps) == ['stop', 'back', 'still', 'pre_flow', 'strike']
    assert res.restarts == 1 and res.restart_strikes == 1 and len(res.restart_zones) == 1
    lost_at, restruck_at = res.restart_zones[0]
    assert lost_at == pytest.approx(0.02, abs=V * DT + 1e-9)
    assert lost_at - restruck_at == pytest.approx(SCHED.restart_overlap, abs=0.001)
    # the arc off in the step that saw the loss, the reference backing up with the arc off
    out = fault_step(trace, when.state['lost'])
    assert out.phase == 'arc_recovery' and not out.arc_on and out.gas_on and out.enable
    back = [o.v_r for _, o in trace if o.phase == 'arc_recovery' and o.v_r < 0]
    assert back and min(back) == pytest.approx(-SCHED.restart_backtrack_speed)
    # the weld still ends at the goal's length, the span welded from the start counted once
    assert cycle.s_ref == pytest.approx(0.05, abs=V * DT + 1e-4)
    assert res.distance == pytest.approx(0.05, abs=0.002)
    # arc-on time: the recovery's arc-out time is not counted
    out_s = sum(DT for _, o in trace if o.phase == 'arc_recovery' and not o.arc_on)
    on_steps = sum(DT for i, o in trace if o.phase in ('travel', 'ramp_down', 'crater_fill'))
    assert res.arc_on_s == pytest.approx(on_steps, abs=0.3)
    assert res.arc_on_s < res.duration - out_s


def test_the_reference_stops_on_the_backtrack_target_braked_by_its_deceleration():
    """The reference (s_ref = sum v_R dt) stops restart_overlap behind where it was at the loss within
    one step of the backtrack speed: the braking distance v^2 / 2 deceleration is planned ahead."""
    loss = arc_loss_at(0.02)
    seen = {}

    def when(cycle, w, out):
        loss(cycle, w, out)
        if cycle.recovery_step:
            seen.setdefault(cycle.recovery_step, cycle.s_ref)
        return False
    sched = dataclasses.replace(SCHED, restart_backtrack_speed=0.01, deceleration=0.005)
    cycle, trace = run(WeldGoal(V, 0.05), sched=sched, when=when)
    assert cycle.result().outcome == COMPLETED
    at_loss = seen['stop']                          # s_ref of the step that saw the loss
    assert seen['strike'] == pytest.approx(at_loss - sched.restart_overlap, abs=sched.restart_backtrack_speed * DT)
    assert seen['back'] > at_loss                   # it first braked forwards (v^2 / 2 deceleration)


def test_a_loss_just_after_the_strike_backs_up_no_further_than_the_weld_start():
    cycle, trace = run(WeldGoal(V, 0.03), when=arc_loss_at(0.003))
    res = cycle.result()
    assert res.outcome == COMPLETED and res.restarts == 1
    lost_at, restruck_at = res.restart_zones[0]
    assert restruck_at == pytest.approx(res.arc_on_at, abs=0.001) and lost_at > restruck_at
    assert min(cycle_s for cycle_s in [res.restart_zones[0][1]]) >= -0.001


def test_an_arc_that_never_restrikes_aborts_after_max_restarts_with_the_reason():
    when = arc_loss_at(0.02, restrikes=False)
    cycle, trace, steps = run_recording_steps(WeldGoal(V, 0.05), when=when)
    res = cycle.result()
    assert res.outcome == ABORTED, res.reason
    assert f'arc lost in travel at ' in res.reason and 'not re-struck in arc_recovery after 2 strikes' in res.reason
    assert f'max_restarts {SCHED.max_restarts}' in res.reason and res.last_phase == 'arc_recovery'
    assert res.restarts == 0 and res.restart_strikes == SCHED.max_restarts == 2
    # each strike waited the schedule's arc_establish_timeout_s with the arc on and the reference still
    strikes = [[i.t for (i, o), st in zip(trace, steps) if o.arc_on and o.phase == 'arc_recovery']]
    on = [o.arc_on for _, o in trace if o.phase == 'arc_recovery']
    rises = sum(1 for a, b in zip(on, on[1:]) if b and not a) + (1 if on and on[0] else 0)
    assert rises == 2
    assert len(strikes[0]) * DT == pytest.approx(2 * SCHED.arc_establish_timeout_s, abs=3 * DT)
    # then as any abort: arc off, gas post flow, done; the arc went off where it was lost
    assert phases(trace)[-2:] == ['post_flow', 'done']
    assert res.arc_off_at == pytest.approx(res.restart_zones[0][0] if res.restart_zones else 0.02, abs=V * DT + 1e-9)
    assert res.distance == pytest.approx(0.02, abs=0.001)


def test_max_restarts_bounds_the_restarts_of_the_whole_weld():
    """A second loss after one restart, with max_restarts 1: no re-strike left, ABORTED naming it."""
    state = {'n': 0}

    def when(cycle, w, out):
        if out.phase == 'travel' and not w.arc_dropped and w.distance >= 0.015 * (state['n'] + 1) \
                and cycle.restarts == state['n']:
            w.arc_dropped = True
            state['n'] += 1
        if not out.arc_on:
            w.arc_dropped = False
        return False
    cycle, trace = run(WeldGoal(V, 0.06), sched=dataclasses.replace(SCHED, max_restarts=1), when=when)
    res = cycle.result()
    assert res.outcome == ABORTED and 'no re-strike left (1 of max_restarts 1 used)' in res.reason, res.reason
    assert res.restarts == 1 and state['n'] == 2 and res.last_phase == 'travel'


def test_the_boards_arc_fault_starts_the_recovery_too():
    """WeldState.board_fault (arc_lost) with arc established still reported: the arc is out."""
    state = {}

    def when(cycle, w, out):
        if 'done' not in state and out.phase == 'travel' and w.distance >= 0.01:
            w.overrides['arc_lost'] = True
            state['done'] = True
        if out.phase == 'arc_recovery':
            w.overrides.pop('arc_lost', None)
        return False
    cycle, trace = run(WeldGoal(V, 0.03), when=when)
    assert cycle.result().outcome == COMPLETED and cycle.result().restarts == 1


@pytest.mark.parametrize('step', RECOVERY_STEPS)
def test_estop_in_every_step_of_the_recovery_aborts_arc_and_motion_off(step):
    state = {}
    loss = arc_loss_at(0.015)

    def when(cycle, w, out):
        loss(cycle, w, out)
        if 'fault_t' not in state and cycle.recovery_step == step:
            w.overrides['estop'] = True
            state['fault_t'] = w.t
        return False
    cycle, trace = run(WeldGoal(V, 0.04), when=when)
    assert 'fault_t' in state, f'the recovery never reached {step}'
    _assert_safe_abort(cycle, trace, state['fault_t'], 'e-stop in arc_recovery', True)
    assert cycle.result().last_phase == 'arc_recovery' and cycle.result().restarts == 0


@pytest.mark.parametrize('step', RECOVERY_STEPS)
def test_cancel_in_every_step_of_the_recovery_stops_without_a_restrike(step):
    state = {}
    loss = arc_loss_at(0.015)

    def when(cycle, w, out):
        loss(cycle, w, out)
        if cycle.recovery_step == step:
            state.setdefault('t', w.t)
        return 't' in state
    cycle, trace = run(WeldGoal(V, 0.04), when=when)
    res = cycle.result()
    assert res.outcome == CANCELLED and 'cancelled by the operator in arc_recovery' in res.reason, res.reason
    after = [o for i, o in trace if i.t >= state['t']]
    assert not any(o.arc_on for o in after), 'struck again after the cancel'
    assert 'travel' not in [o.phase for o in after] and phases(trace)[-2:] == ['post_flow', 'done']
    assert res.restarts == 0
    # the arc went off where it was lost (not where the cancel found the torch)
    lost_step = next(i for i, o in trace if o.phase == 'arc_recovery')
    assert res.arc_off_at == pytest.approx(lost_step.distance, abs=V * DT + 1e-9)
    t_struck = next(i.t for i, o in trace if o.phase == 'travel')     # established: travel starts
    assert res.arc_on_s == pytest.approx(lost_step.t - t_struck, abs=DT + 1e-9)   # burned until the loss


def test_a_fault_in_the_recovery_aborts_safely():
    when = arc_loss_at(0.015)
    state = {}

    def w2(cycle, w, out):
        when(cycle, w, out)
        if cycle.recovery_step == 'back' and 't' not in state:
            w.overrides.update(touch_in_contact=False)
            state['t'] = w.t
        return False
    cycle, trace = run(WeldGoal(V, 0.04), when=w2)
    _assert_safe_abort(cycle, trace, state['t'], 'lost contact mid-seam in arc_recovery', True)


def test_the_recovery_waits_for_the_travel_to_stop():
    when = arc_loss_at(0.015)

    def w2(cycle, w, out):
        when(cycle, w, out)
        if cycle.recovery_step == 'still':
            w.stuck_speed = -0.002
        return False
    cycle, trace = run(WeldGoal(V, 0.04), when=w2)
    res = cycle.result()
    assert res.outcome == ABORTED and 'travel did not stop within 3 s in arc_recovery' in res.reason, res.reason


def test_max_restarts_zero_schedule_keeps_the_abort_for_every_arc_fault():
    cycle, trace = run(WeldGoal(V, 0.04), sched=NO_RESTART, when=arc_loss_at(0.01))
    assert cycle.result().outcome == ABORTED and cycle.result().reason.startswith('arc lost in travel at 0.01')


def test_the_torch_off_the_seam_while_backing_up_aborts():
    loss = arc_loss_at(0.015)
    state = {}

    def when(cycle, w, out):
        loss(cycle, w, out)
        if cycle.recovery_step == 'back' and 't' not in state:
            w.overrides['e2'] = 0.004
            state['t'] = w.t
        return False
    cycle, trace = run(WeldGoal(V, 0.04), when=when)
    _assert_safe_abort(cycle, trace, state['t'], 'torch off the seam in arc_recovery: |e2| = 4.00 mm > 3 mm', True)
