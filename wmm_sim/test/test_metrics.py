"""Metrics on synthetic series with known answers, and the paper-claim rows."""
import importlib
import math
import sys

if getattr(sys.modules.get('wmm_sim'), '__file__', None) is None:   # see test_seams.py
    sys.modules.pop('wmm_sim', None)
    importlib.import_module('wmm_sim')

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from wmm_control.params import GOOD_POSTURE  # noqa: E402
from wmm_sim.metrics import METRIC_KEYS, claims_table, compute_metrics, paper_claims, window_means  # noqa: E402
from wmm_sim.scenario import Scenario  # noqa: E402
from wmm_sim.series import BOOL_SIGNALS, SIGNALS, validate_series  # noqa: E402

RATE = 100.0
SC = Scenario(duration_s=10.0, control_rate_hz=RATE)


def synthetic(n=1001):
    t = np.arange(n) / RATE
    s = {k: (np.zeros(n, bool) if k in BOOL_SIGNALS else np.zeros(n)) for k in SIGNALS}
    s['t'] = t
    s['in_contact'][:] = True
    # E_T: large until 2.5 s, then small; a single excursion of e2 at 4.0 s -> converged from 4.01 s
    s['e1_true'][:] = np.where(t < 2.5, 0.004, 0.0003)
    s['e2_true'][:] = np.where(t < 2.5, 0.006, -0.0004)
    s['e3_true'][:] = np.where(t < 2.5, -0.26, math.radians(0.5))
    s['e2_true'][400] = 0.0006
    # torch speed: window means 7.3, 7.4, 7.5, 7.6, 7.7 mm/s repeating (from the convergence time on)
    k0 = 401
    for i in range((n - k0) // 20):
        s['v_E'][k0 + 20 * i:k0 + 20 * (i + 1)] = (7.3 + 0.1 * (i % 5)) * 1e-3
    s['v_E'][:k0] = 0.02                    # ignored: before convergence
    for j in range(3):
        s[f'th{j + 1}'][:] = GOOD_POSTURE[j]
    s['th1'][100] = GOOD_POSTURE[0] + math.radians(5.0)
    s['th2'][200] = GOOD_POSTURE[1] - 0.3      # |sin th2| = cos 0.3
    s['th3'][-1] = GOOD_POSTURE[2] + math.radians(0.2)
    s['tau_rw'][50] = -0.7
    s['tau_lw'][60] = 0.4
    return s


def test_known_answers():
    s = synthetic()
    assert validate_series(s) == 1001
    m = compute_metrics(s, SC)
    assert set(m) == set(METRIC_KEYS)
    assert m['converge_time_s'] == pytest.approx(4.01)
    w = [7.3, 7.4, 7.5, 7.6, 7.7] * 6        # (1001 - 401) // 20 = 30 windows
    assert m['ee_speed_mm_s']['mean'] == pytest.approx(7.5)
    assert m['ee_speed_mm_s']['p5'] == pytest.approx(np.percentile(w, 5))
    assert m['ee_speed_mm_s']['p95'] == pytest.approx(np.percentile(w, 95))
    assert m['ee_speed_mm_s']['p5'] == pytest.approx(7.3) and m['ee_speed_mm_s']['p95'] == pytest.approx(7.7)
    assert m['e1_rms_mm'] == pytest.approx(0.3)
    assert m['e2_rms_mm'] == pytest.approx(0.4)
    assert m['e3_rms_deg'] == pytest.approx(0.5)
    # final E_mb from the true joint angles: only th3 is off by 0.2 deg -> e6 = 0.2 deg, and the tip
    # moves on a circle of radius L3 about the wrist (th1 + th2 + th3 = pi/2 + 0.2 deg)
    L3 = SC.control_profile.geometry.L3
    d = math.radians(0.2)
    assert m['e6_final_deg'] == pytest.approx(0.2)
    assert m['e4_final_mm'] == pytest.approx(L3 * (math.cos(math.pi / 2 + d)) * 1e3)
    assert m['e5_final_mm'] == pytest.approx(L3 * (math.sin(math.pi / 2 + d) - 1.0) * 1e3)
    assert m['posture_error_max_deg'] == pytest.approx(math.degrees(0.3))
    assert m['min_abs_sin_theta2'] == pytest.approx(math.cos(0.3))
    assert m['max_wheel_torque_nm'] == pytest.approx(0.7)
    assert m['sim_time_s'] == pytest.approx(10.0)
    assert m['profile'] == 'production' and m['control_rate_hz'] == 100.0
    assert m['scenario']['seam'] == SC.seam


def test_never_converged_and_lost_contact():
    s = synthetic()
    s['e3_true'][-1] = math.radians(2.0)      # violated at the very end
    m = compute_metrics(s, SC)
    assert m['converge_time_s'] is None
    assert m['ee_speed_mm_s'] == {'mean': None, 'p5': None, 'p95': None}
    assert m['e1_rms_mm'] is None
    s = synthetic()
    s['in_contact'][700] = False              # no contact counts as not converged
    assert compute_metrics(s, SC)['converge_time_s'] == pytest.approx(7.01)
    s = synthetic()
    s['e1_true'][:] = 0.0
    s['e2_true'][:] = 0.0
    s['e3_true'][:] = 0.0
    assert compute_metrics(s, SC)['converge_time_s'] == 0.0


def test_window_means_drop_the_incomplete_window():
    t = np.arange(50) / 100.0
    x = np.arange(50, dtype=float)
    np.testing.assert_allclose(window_means(t, x), [9.5, 29.5])
    assert len(window_means(t[:5], x[:5])) == 0


def test_paper_claims_rows():
    m = compute_metrics(synthetic(), SC)
    rows = paper_claims(m)
    assert {r['kind'] for r in rows} == {'paper', 'production'}
    by = {r['claim']: r for r in rows}
    assert not by['converged within 3 s']['pass']                 # 4.01 s
    assert by['E_T converges (|e1|,|e2| <= 0.5 mm, |e3| <= 1 deg) in about 3 s']['pass'] is False
    assert by['torch speed along the seam 7.5 +- 1 mm/s']['pass']
    assert by['torch speed p5..p95 within 7.5 +- 0.5 mm/s']['pass']
    # 6 s after convergence: under 3 time constants of the production e5 loop (6.1 s): E_mb rows n/a
    assert m['at_speed_s'] == pytest.approx(m['sim_time_s'] - 4.01)
    for claim in ('|e5| < 0.5 mm at the end', 'E_mb = [e4, e5, e6] converges'):
        assert by[claim]['result'] == 'n/a' and by[claim]['pass'] is None and 'e5 loop' in by[claim]['why']
    long = {r['claim']: r for r in paper_claims(dict(m, at_speed_s=60.0))}
    assert long['|e5| < 0.5 mm at the end']['pass'] and long['|e5| < 0.5 mm at the end']['result'] == 'PASS'
    assert not by['no joint more than 10 deg from the good posture']['pass']   # 17.2 deg
    m2 = dict(m, converge_time_s=2.9)
    assert all(r['pass'] for r in paper_claims(m2) if r['key'].startswith('converge'))
    m3 = dict(m, ee_speed_mm_s={'mean': 7.5, 'p5': 6.8, 'p95': 8.2})
    by3 = {r['claim']: r['pass'] for r in paper_claims(m3)}
    assert by3['torch speed along the seam 7.5 +- 1 mm/s'] and not by3['torch speed p5..p95 within 7.5 +- 0.5 mm/s']
    # a run without figures fails its rows instead of crashing
    empty = {k: None for k in METRIC_KEYS}
    assert not any(r['pass'] for r in paper_claims(empty))
    text = claims_table(rows)
    assert 'PASS' in text and 'FAIL' in text and 'n/a' in text
    na = [r for r in rows if r['result'] == 'n/a']
    assert len(text.splitlines()) == len(rows) + 2 + len(na)       # a line per n/a row gives its reason
    assert all(f'n/a: {r["claim"]}: {r["why"]}' in text for r in na)


def test_bad_series_is_refused():
    s = synthetic()
    del s['v_E']
    with pytest.raises(ValueError, match='v_E'):
        validate_series(s)
    s = synthetic()
    s['e1'] = s['e1'][:-1]
    with pytest.raises(ValueError, match='e1'):
        validate_series(s)
    with pytest.raises(ValueError, match='empty'):
        compute_metrics({k: np.array([]) for k in SIGNALS}, SC)


def _cycle_series():
    """A weld cycle: acquire to 3 s (E_T converging, standing), arc at 3.5 s, travel 4..8 s (v_R ramped
    to 7.5 mm/s at 5 mm/s^2), crater fill 8..9 s, then the roller leaves the seam (its end)."""
    from wmm_control.weld_cycle import PHASES
    s = synthetic()
    t = s['t']
    s['phase_index'] = np.select([t < 0.5, t < 3.0, t < 3.5, t < 4.0, t < 8.0, t < 9.0],
                                 [PHASES.index(p) for p in ('idle', 'acquire', 'pre_flow', 'arc_start',
                                                            'travel', 'crater_fill')],
                                 PHASES.index('done')).astype(float)
    travel = (t >= 4.0) & (t < 8.0)
    s['v_r'] = np.where(travel, np.minimum(0.005 * (t - 4.0), 0.0075), 0.0)
    s['arc_established'] = (t >= 3.5) & (t < 9.0)
    s['v_E'] = np.where(travel, s['v_r'], 0.0)
    s['s_R'] = 0.1 + np.cumsum(s['v_E']) / RATE
    s['in_contact'][t >= 9.5] = False                 # past the seam's end
    s['e2_true'][t >= 9.5] = 0.01
    return s


def test_a_weld_cycle_converges_in_acquire_and_its_speed_is_over_travel_at_speed():
    s = _cycle_series()
    m = compute_metrics(s, SC)
    assert m['converge_time_s'] == pytest.approx(4.01)       # held to the end of travel, not to the seam end
    sp = m['ee_speed_mm_s']
    assert sp['p5'] == pytest.approx(7.5, abs=0.01) and sp['p95'] == pytest.approx(7.5)   # the ramp is left out


def test_weld_metrics_and_rows():
    from wmm_sim.metrics import weld_metrics, weld_rows
    s = _cycle_series()
    w = weld_metrics(s, {'outcome': 'COMPLETED', 'reason': 'completed: seam end', 'distance': 0.026,
                         'duration': 8.5, 'e2_rms': 0.0002})
    assert w['outcome'] == 'COMPLETED' and w['e2_rms_mm'] == pytest.approx(0.2)
    assert w['arc_on_s'] == pytest.approx(5.5, abs=0.011)
    assert w['speed_at_arc_on_mm_s'] == 0.0 and w['arc_on_at_m'] == pytest.approx(0.1)
    assert w['arc_off_at_m'] > w['arc_on_at_m']
    assert w['ramp']['goal_speed_mm_s'] == pytest.approx(7.5)
    assert w['ramp']['time_to_speed_s'] == pytest.approx(1.49, abs=0.011)
    assert w['ramp']['max_accel_mm_s2'] == pytest.approx(5.0, rel=0.01)
    assert list(w['phases']) == ['idle', 'acquire', 'pre_flow', 'arc_start', 'travel', 'crater_fill', 'done']
    rows = weld_rows(w)
    assert all(r['pass'] for r in rows), [r for r in rows if not r['pass']]
    failed = weld_rows(dict(w, outcome='ABORTED', phases={'idle': 0.0, 'acquire': 0.5}))
    assert [r['claim'] for r in failed if not r['pass']] == ['weld outcome', 'phases in order']
    assert w['restarts'] == 0 and w['restart_zones'] == []
    assert not any(r['claim'].startswith('arc restart') for r in rows)


def test_restart_zones_locate_the_arc_lost_and_struck_again():
    """An arc out from 5.0 s (s_R 0.1 + ...) to 6.5 s, the reference backing up meanwhile: one zone,
    lost at the falling edge's s_R, re-struck at the next rising edge's; weld.restarts and its row."""
    from wmm_sim.metrics import restart_zones, weld_metrics, weld_rows
    s = _cycle_series()
    t = s['t']
    s['arc_established'] = ((t >= 3.5) & (t < 5.0)) | ((t >= 6.5) & (t < 9.0))
    s_r = s['s_R'].copy()
    k5, k65 = int(np.flatnonzero(t >= 5.0)[0]), int(np.flatnonzero(t >= 6.5)[0])
    back = (t >= 5.0) & (t < 6.5)                      # 4 mm back, then on from there
    s_r[back] = s['s_R'][k5] - 0.004 * (t[back] - 5.0) / 1.5
    s_r[t >= 6.5] = s['s_R'][t >= 6.5] - (s['s_R'][k65] - s['s_R'][k5]) - 0.004
    s['s_R'] = s_r
    zones = restart_zones(s)
    assert len(zones) == 1
    k_lost, k_struck = int(np.flatnonzero(t >= 5.0)[0]), int(np.flatnonzero(t >= 6.5)[0])
    assert zones[0]['lost_at_m'] == pytest.approx(s['s_R'][k_lost])
    assert zones[0]['restruck_at_m'] == pytest.approx(s['s_R'][k_struck])
    assert zones[0]['overlap_m'] == pytest.approx(0.004)
    assert zones[0]['t_lost_s'] == pytest.approx(5.0) and zones[0]['t_restruck_s'] == pytest.approx(6.5)
    w = weld_metrics(s, {'outcome': 'COMPLETED', 'reason': 'completed', 'restarts': 1,
                         'restart_lost_at': [0.02], 'restart_restruck_at': [0.01]})
    assert w['restarts'] == 1 and w['restart_zones'] == zones
    assert w['restart_zones_cycle'] == [{'lost_at_m': 0.02, 'restruck_at_m': 0.01}]
    row = next(r for r in weld_rows(w) if r['claim'] == 'arc restart 1 (arc_recovery)')
    assert row['pass'] and 'overlap' in row['measured']
    assert restart_zones({'t': t[:1], 'arc_established': np.array([True]), 's_R': t[:1]}) == []


def test_the_speed_rows_measure_the_goal_asked():
    """A 10 mm/s goal: the paper's row is 10 +- 1 mm/s, the production row 10 +- the schedule's
    travel_speed_tolerance; a run at 7.5 mm/s then misses both; under five 0.2 s windows at speed the
    rows are n/a, never FAIL."""
    from wmm_control.weld_schedule import SCHEDULES
    from wmm_sim.metrics import goal_of
    m = compute_metrics(synthetic(), SC)
    goal = goal_of('production', 0.010)
    assert goal['speed_tolerance_mm_s'] == pytest.approx(SCHEDULES['default'].travel_speed_tolerance * 1e3)
    at_10 = dict(m, goal=goal, ee_speed_mm_s={'mean': 10.0, 'p5': 9.7, 'p95': 10.3})
    by = {r['key']: r for r in paper_claims(at_10)}
    assert by['speed_paper']['claim'] == 'torch speed along the seam 10 +- 1 mm/s' and by['speed_paper']['pass']
    assert by['speed_production']['paper'] == '9.5..10.5 mm/s' and by['speed_production']['pass']
    by = {r['key']: r for r in paper_claims(dict(at_10, ee_speed_mm_s={'mean': 7.5, 'p5': 7.4, 'p95': 7.6}))}
    assert by['speed_paper']['result'] == by['speed_production']['result'] == 'FAIL'
    short = {r['key']: r for r in paper_claims(dict(at_10, at_speed_s=0.6))}
    for key in ('speed_paper', 'speed_production'):
        assert short[key]['result'] == 'n/a' and 'fewer than 5' in short[key]['why']
