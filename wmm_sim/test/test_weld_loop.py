"""wmm_sim.weld_loop: one weld cycle in-process (the closed loop, the supervisor's monitor and cycle, the
power source), as make sim --sweep runs its cases."""
import numpy as np
import pytest

from wmm_control.weld_cycle import ARC_PHASES, PHASES
from wmm_sim.scenario import Scenario
from wmm_sim.weld_loop import WeldLoop, run_weld


def _phase(s, name):
    return np.asarray(s['phase_index']) == PHASES.index(name)


def test_a_weld_runs_every_phase_in_order_and_ends_with_the_cycle():
    sc = Scenario(duration_s=40.0)
    s, result, cut = run_weld(sc, length=0.03)
    assert not cut and result['outcome'] == 'COMPLETED' and result['distance'] == pytest.approx(0.03, abs=1e-3)
    idx = np.asarray(s['phase_index'])
    seen = [PHASES[int(i)] for k, i in enumerate(idx) if k == 0 or i != idx[k - 1]]
    # the checks pass at the goal's first step (as in the graph, where they run in the goal callback)
    assert seen == ['acquire', 'pre_flow', 'arc_start', 'travel', 'ramp_down', 'crater_fill', 'post_flow', 'done']
    assert s['t'][-1] < 20.0                      # ended with the cycle, not at the duration
    # nothing moves before the cycle enables it; the arc burns only in the arc phases, struck at rest
    before = ~np.asarray(s['cycle_enable'], bool)[:np.argmax(s['cycle_enable'])]
    assert before.all() and np.all(np.asarray(s['tau_rw'])[:len(before) + 1] == 0)
    arc = np.asarray(s['arc_established'], bool)
    assert arc.any() and not (arc & ~np.isin(idx, [PHASES.index(p) for p in ARC_PHASES])).any()
    assert np.all(np.asarray(s['v_r'])[_phase(s, 'crater_fill')] == 0)
    assert np.asarray(s['v_r']).max() == pytest.approx(0.0075)


def test_a_weld_cut_by_its_duration_has_no_result():
    w = WeldLoop(Scenario(duration_s=5.0), length=0.35)
    s = w.run()
    assert w.cut and w.result() is None and len(s['t']) == 500
    assert PHASES[int(s['phase_index'][-1])] in ('acquire', 'pre_flow', 'arc_start', 'travel')


def test_the_paper_profile_completes_its_weld_at_100hz():
    """Table 1's gains at make sim's 100 Hz: the travel stops at the end of the weld and the crater is
    filled (with the old sampled law the platform's limit cycle aborted it: 'travel did not stop')."""
    s, result, cut = run_weld(Scenario(profile='paper', duration_s=60.0), length=0.05)
    assert not cut and result['outcome'] == 'COMPLETED', result
    assert _phase(s, 'crater_fill').any() and _phase(s, 'post_flow').any()
