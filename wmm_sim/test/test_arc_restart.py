"""An arc lost mid-seam is struck again behind the loss (the weld cycle's arc_recovery), ROS-free.

The real :class:`~wmm_control.weld_cycle.WeldCycle` drives the in-process closed loop (plant, sensors,
both controllers: :mod:`wmm_sim.closed_loop`) and the sim's weld board (:class:`wmm_sim.sim_core.WeldIO`
around the power-source model) as the supervisor and the lockstep graph do: each step the cycle reads
the controllers' measurements and the board's state, and its v_R goes to the manipulator controller
(CycleCommand.v_r), its gas/arc to the board. The arc drop is armed at a distance along the weld
(:class:`~wmm_sim.power_source.DistanceTrigger`, the sim's ``weld_inject: 'arc_drop@M'``).

Measured here: both controllers track the reference point while it backs up along the seam (v_R < 0):
the TRUE E_T (from the poses, Eq. 18) stays within the schedule's acquire tolerances all through the
backtrack, the arm near its good posture (E_mb); the arc burns again restart_overlap behind the point of
the loss within +-1 mm, on the seam's truth (s_R), and the weld completes at its length.
"""
import dataclasses
import importlib
import math
import sys

if getattr(sys.modules.get('wmm_sim'), '__file__', None) is None:   # see test_seams.py
    sys.modules.pop('wmm_sim', None)
    importlib.import_module('wmm_sim')

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from wmm_control.weld_cycle import ABORTED, COMPLETED, CycleInputs, WeldCycle, WeldGoal  # noqa: E402
from wmm_control.weld_schedule import SCHEDULES  # noqa: E402
from wmm_sim.closed_loop import ClosedLoop  # noqa: E402
from wmm_sim.metrics import restart_zones  # noqa: E402
from wmm_sim.power_source import DistanceTrigger, parse_fault_at  # noqa: E402
from wmm_sim.scenario import Scenario  # noqa: E402
from wmm_sim.sim_core import WeldIO  # noqa: E402

SCHED = SCHEDULES['default']
V = 0.0075


def weld(length, fault=None, no_ignition=0, sched=SCHED, seam='straight_arc_1m', max_t=120.0, rate=100.0):
    """One weld goal through the closed loop; returns (cycle, rows: one dict per step)."""
    loop = ClosedLoop(Scenario(seam=seam, sensors='quantised', duration_s=max_t, control_rate_hz=rate))
    io = WeldIO()
    if fault is not None:
        io.inject_at(*fault)
    cycle = WeldCycle(sched, WeldGoal(V, length))
    cycle.start(0.0)
    rows = []
    out = cycle.output
    while not out.done:
        assert loop.t < max_t, f'the weld did not end (phase {out.phase}, {cycle.recovery_step})'
        loop.manipulator.set_reference_speed(out.v_r)      # CycleCommand.v_r of t_{k-1}
        row = loop.step()
        t = row['t']
        io.seam_position(row['s_R'], t)
        r = io.sample(t, t)
        if no_ignition and io.power.arc_drops and r.board_fault:
            io.inject('no_ignition', t, count=no_ignition)   # the arc never burns again
            no_ignition = 0
        ok = bool(row['e_valid'])
        inp = CycleInputs(
            t=t, sensors_fresh=True, stale='', touch_in_contact=ok, touch_in_range=ok, seam_end_detected=False,
            e1=row['e1'], e2=row['e2'], e3=row['e3'], arm_in_workspace=abs(math.sin(row['th2'])) > 0.2,
            estop=False, controllers_alive=True, silent='', controllers_safe_stop=bool(row['safe_stop']),
            weld_board_ok=bool(r.valid), weld_board='', arc_established=bool(r.arc_established),
            arc_lost=bool(r.board_fault), distance=cycle.s_ref, speed=row['v_P_est'], cancel_requested=False)
        out = cycle.step(inp)
        # the arc interlock's inputs of t_k, as the graph's topics bring them before the command of t_k
        io.step_inputs(t, out.phase, out.enable, v=row['v_P_est'])
        io.command(out.gas_on, out.arc_on, t, t)
        row.update(phase=out.phase, step=cycle.recovery_step, v_r=out.v_r, arc_on=out.arc_on,
                   arc_established=bool(r.arc_established))
        rows.append(row)
    return cycle, rows


def series(rows, *keys):
    return {k: np.asarray([r[k] for r in rows]) for k in keys}


def test_distance_trigger_fires_once_at_the_distance_from_the_first_arc():
    trig = DistanceTrigger('arc_drop', 0.15)
    assert not trig.update(0.10, False)            # no arc yet: nothing counts
    assert not trig.update(0.20, True) and trig.s_arc == 0.20
    assert not trig.update(0.3499, True)
    assert trig.update(0.35, True) and trig.fired_at == 0.35
    assert not trig.update(0.40, True)             # once
    assert parse_fault_at('arc_drop@0.15') == ('arc_drop', 0.15)
    for bad in ('arc_drop', 'arc_drop@', 'arc_drop@x', 'arc_drop@-1', 'meteor@1', 'arc_drop@nan'):
        with pytest.raises(ValueError):
            parse_fault_at(bad)
    with pytest.raises(ValueError):
        DistanceTrigger('arc_drop', -0.1)


# backing up at the default max_travel_speed: 60 mm, long enough to reach it (40 mm at 5 mm/s^2)
FAST_BACK = dataclasses.replace(SCHED, restart_backtrack_speed=0.02, restart_overlap=0.06)


@pytest.mark.parametrize('seam, sched, loss', [('straight_arc_1m', SCHED, 0.06), ('arc_0p5m', SCHED, 0.06),
                                               ('arc_0p5m', FAST_BACK, 0.08)],
                         ids=['straight', 'arc_R0.5m', 'arc_R0.5m_20mm_s'])   # straight at the loss / R = 0.5 m
def test_one_arc_loss_backs_up_tracked_and_restrikes_the_overlap_behind_it(seam, sched, loss):
    cycle, rows = weld(0.12, fault=('arc_drop', loss), seam=seam, sched=sched)
    res = cycle.result()
    assert res.outcome == COMPLETED, res.reason
    assert res.restarts == 1 and res.restart_strikes == 1
    s = series(rows, 't', 'arc_established', 's_R', 'e1_true', 'e2_true', 'e3_true', 'e4', 'e5', 'e6', 'v_r',
               'v_P', 'th1', 'th2', 'th3')
    # the truth: where the arc went out and burned again along the seam
    zones = restart_zones(s)
    assert len(zones) == 1
    z = zones[0]
    arc_on_at = s['s_R'][np.flatnonzero(s['arc_established'])[0]]
    assert z['lost_at_m'] - arc_on_at == pytest.approx(loss, abs=0.001)
    assert z['overlap_m'] == pytest.approx(sched.restart_overlap, abs=0.001)
    lost, restruck = res.restart_zones[0]            # the cycle's own, from the arc's start
    assert lost - restruck == pytest.approx(sched.restart_overlap, abs=0.001)
    # the backtrack: v_R < 0 down to the schedule's speed, the platform backing up too
    back = np.asarray([r['step'] == 'back' for r in rows])
    assert back.any() and s['v_r'][back].min() == pytest.approx(-sched.restart_backtrack_speed)
    assert s['v_P'][back].min() < -0.5 * sched.restart_backtrack_speed
    # E_T (true, Eq. 18) within the acquire tolerances all through the recovery's motion
    rec = np.asarray([r['phase'] == 'arc_recovery' for r in rows])
    e1, e2, e3 = (np.abs(s[k][rec]) for k in ('e1_true', 'e2_true', 'e3_true'))
    print(f'\n{seam}: backing up at {sched.restart_backtrack_speed * 1e3:g} mm/s: max |e1| {e1.max() * 1e3:.3f} mm, '
          f'|e2| {e2.max() * 1e3:.3f} mm, |e3| {math.degrees(e3.max()):.3f} deg; E_mb max |e4| '
          f'{np.abs(s["e4"][rec]).max() * 1e3:.2f} mm, |e5| {np.abs(s["e5"][rec]).max() * 1e3:.2f} mm, |e6| '
          f'{math.degrees(np.abs(s["e6"][rec]).max()):.2f} deg; overlap {z["overlap_m"] * 1e3:.3f} mm '
          f'(schedule {sched.restart_overlap * 1e3:g} mm)')
    assert e2.max() <= sched.acquire_tol_e2 and e3.max() <= sched.acquire_tol_e3
    # the arm stays near its good posture while the platform backs up (E_mb, the sliding mode)
    good = np.array([math.pi / 4, math.pi / 2, -math.pi / 4])[:, None]
    th = np.stack([s['th1'], s['th2'], s['th3']])
    assert np.degrees(np.abs(th[:, rec] - good)).max() <= 10.0
    # and the weld goes on to its length: the arc on again, travelling forwards
    after = [r for r in rows if r['t'] > z['t_restruck_s']]
    assert any(r['phase'] == 'travel' and r['v_r'] == pytest.approx(V) for r in after)
    assert cycle.s_ref == pytest.approx(0.12, abs=0.001)


def test_an_arc_that_never_restrikes_aborts_after_max_restarts():
    cycle, rows = weld(0.12, fault=('arc_drop', 0.04), no_ignition=10)
    res = cycle.result()
    assert res.outcome == ABORTED and 'not re-struck in arc_recovery after 2 strikes' in res.reason, res.reason
    assert res.restarts == 0 and res.restart_strikes == SCHED.max_restarts
    assert not rows[-1]['arc_on'] and rows[-1]['phase'] == 'done'
