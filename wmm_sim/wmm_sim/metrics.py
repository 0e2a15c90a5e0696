"""Metrics of a simulation run (metrics.json) and the paper-claim / production-target table.

``compute_metrics(series, scenario)`` returns exactly these keys (None where undefined, e.g. the
post-convergence figures of a run that never converged):

- converge_time_s: first time T after which |e1| <= 0.5 mm, |e2| <= 0.5 mm and |e3| <= 1 deg hold at
  every sample to the end (true E_T w.r.t. the seam, and the roller in contact; with the weld cycle: to
  the end of travel); None if never;
- ee_speed_mm_s {mean, p5, p95}: torch speed along the seam v_E averaged over consecutive 0.2 s
  windows after T; statistics over the window means;
- e1_rms_mm, e2_rms_mm, e3_rms_deg: RMS of the true E_T after T;
- e4_final_mm, e5_final_mm, e6_final_deg: E_mb at the last sample (signed, from the true joint angles;
  with the weld cycle: the last sample of travel);
- posture_error_max_deg: max over the run and the joints of |th_i - good posture_i|;
- min_abs_sin_theta2: min |sin th2| over the run (singularity margin, det J = L1 L2 sin th2);
- max_wheel_torque_nm: max |tau| commanded; sim_time_s; profile; scenario (its fields); control_rate_hz;
- at_speed_s: how long the speed windows cover (travel at the goal's speed with the weld cycle, the run
  after T without it; None if neither).
The caller adds wall_time_s / real_time_factor, and ``goal`` (:func:`goal_of`): what the rows measure.

The results table (:func:`paper_claims`, :func:`weld_rows`) measures the goal that was asked for: the
speed rows against the goal's speed (the paper's +-1 mm/s, the schedule's ``travel_speed_tolerance``).
Each row has a ``key``; :data:`APPLICABILITY` rules mark rows that cannot mean anything for this run
``n/a`` with the reason (``result`` 'n/a', ``pass`` None, ``why``), never FAIL. A rule is one
(keys, function(metrics) -> reason or '') pair: add one there for a new row that needs it.

A run with the weld cycle (the series has ``wmm_sim.series.CYCLE_SIGNALS``) measures the speed over
``travel`` at the goal's speed only (acquire, the ramp, crater fill and post flow stand still or
accelerate by design), and :func:`weld_metrics` gives the ``weld`` object of metrics.json.
"""
from __future__ import annotations

import math
from typing import Dict, List, Mapping, Optional

import numpy as np

from wmm_control.errors import platform_error
from wmm_control.params import GOOD_POSTURE

CONVERGED_E12_M = 0.5e-3
CONVERGED_E3_RAD = math.radians(1.0)
SPEED_WINDOW_S = 0.2

METRIC_KEYS = ('converge_time_s', 'ee_speed_mm_s', 'e1_rms_mm', 'e2_rms_mm', 'e3_rms_deg',
               'e4_final_mm', 'e5_final_mm', 'e6_final_deg', 'posture_error_max_deg',
               'min_abs_sin_theta2', 'max_wheel_torque_nm', 'sim_time_s', 'profile', 'scenario',
               'control_rate_hz', 'at_speed_s')


def _f(x) -> float:
    return float(x)


def convergence_index(series: Mapping[str, np.ndarray]) -> Optional[int]:
    """Index of the first sample from which the E_T tolerances hold to the end; None if never."""
    e1 = np.asarray(series['e1_true'])
    e2 = np.asarray(series['e2_true'])
    e3 = np.asarray(series['e3_true'])
    ok = (np.abs(e1) <= CONVERGED_E12_M) & (np.abs(e2) <= CONVERGED_E12_M) & (np.abs(e3) <= CONVERGED_E3_RAD)
    if 'in_contact' in series:
        ok &= np.asarray(series['in_contact'], bool)
    ok &= np.isfinite(e1) & np.isfinite(e2) & np.isfinite(e3)
    if len(ok) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return 0 if len(bad) == 0 else int(bad[-1]) + 1


def window_means(t: np.ndarray, x: np.ndarray, window_s: float = SPEED_WINDOW_S) -> np.ndarray:
    """Means of x over consecutive, non-overlapping windows of ``window_s`` starting at t[0]
    (an incomplete last window is dropped)."""
    if len(t) < 2:
        return np.array([])
    dt = float(np.median(np.diff(t)))
    n = int(round(window_s / dt)) if dt > 0 else 0
    if n < 1 or len(x) < n:
        return np.array([])
    m = len(x) // n
    return np.asarray(x[:m * n], float).reshape(m, n).mean(axis=1)


def compute_metrics(series: Mapping[str, np.ndarray], scenario) -> Dict[str, object]:
    """The metrics of one run (see the module docstring); ``scenario`` is a :class:`Scenario`."""
    t = np.asarray(series['t'], float)
    if len(t) == 0:
        raise ValueError('empty series')
    if 'phase_index' in series and _phase_rows(series, 'travel').any():
        # the weld cycle: E_T converges in acquire and holds over travel; after it the torch stops on
        # purpose and, at the seam's end, the roller leaves the seam
        end = int(np.flatnonzero(_phase_rows(series, 'travel'))[-1]) + 1
        k = convergence_index({key: np.asarray(series[key])[:end] for key in
                               ('e1_true', 'e2_true', 'e3_true', 'in_contact') if key in series})
    else:
        k = convergence_index(series)
    out: Dict[str, object] = {key: None for key in METRIC_KEYS}
    out['ee_speed_mm_s'] = {'mean': None, 'p5': None, 'p95': None}
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    if 'phase_index' in series:
        out['at_speed_s'] = _f(np.count_nonzero(_at_travel_speed(series)) * dt)
    elif k is not None:
        out['at_speed_s'] = _f(t[-1] - t[k])
    if k is not None:
        out['converge_time_s'] = _f(t[k] - t[0])
        v_e = np.asarray(series['v_E'], float)
        if 'phase_index' in series:
            at_speed = _at_travel_speed(series)
            w = window_means(t[at_speed], v_e[at_speed]) * 1e3
        else:
            w = window_means(t[k:], v_e[k:]) * 1e3
        if len(w):
            out['ee_speed_mm_s'] = {'mean': _f(np.mean(w)), 'p5': _f(np.percentile(w, 5)),
                                    'p95': _f(np.percentile(w, 95))}
        rms_end = end if 'phase_index' in series and _phase_rows(series, 'travel').any() else len(t)
        for key, name, scale in (('e1_rms_mm', 'e1_true', 1e3), ('e2_rms_mm', 'e2_true', 1e3),
                                 ('e3_rms_deg', 'e3_true', 180.0 / math.pi)):
            x = np.asarray(series[name], float)[k:rms_end]
            out[key] = _f(np.sqrt(np.mean(x * x)) * scale)
    th = np.stack([np.asarray(series[f'th{i}'], float) for i in (1, 2, 3)])
    # final E_mb from the TRUE joint angles (the series' e4..e6 are what the controller measured); with
    # the weld cycle at the end of travel (the ramp down and crater fill stop the platform by design)
    last = -1
    if 'phase_index' in series and _phase_rows(series, 'travel').any():
        last = int(np.flatnonzero(_phase_rows(series, 'travel'))[-1])
    e4, e5, e6 = platform_error(tuple(float(v) for v in th[:, last]), scenario.control_profile.geometry)
    out['e4_final_mm'] = _f(e4 * 1e3)
    out['e5_final_mm'] = _f(e5 * 1e3)
    out['e6_final_deg'] = _f(math.degrees(e6))
    good = np.asarray(GOOD_POSTURE, float)[:, None]
    out['posture_error_max_deg'] = _f(np.degrees(np.max(np.abs(th - good))))
    out['min_abs_sin_theta2'] = _f(np.min(np.abs(np.sin(th[1]))))
    tau = np.concatenate([np.abs(np.asarray(series['tau_rw'], float)),
                          np.abs(np.asarray(series['tau_lw'], float))])
    out['max_wheel_torque_nm'] = _f(np.max(tau))
    out['sim_time_s'] = _f(t[-1] - t[0])
    out['profile'] = scenario.profile
    out['scenario'] = scenario.to_dict()
    out['control_rate_hz'] = _f(scenario.control_rate_hz)
    return out


def _phase_rows(series: Mapping[str, np.ndarray], phase: str) -> np.ndarray:
    from wmm_control.weld_cycle import PHASES
    return np.asarray(series['phase_index'], float) == PHASES.index(phase)


def _at_travel_speed(series: Mapping[str, np.ndarray]) -> np.ndarray:
    """Rows of ``travel`` once v_R(t) has ramped up to the goal's speed (99 %)."""
    travel = _phase_rows(series, 'travel')
    v_r = np.asarray(series['v_r'], float)
    if not travel.any():
        return travel
    return travel & (v_r >= 0.99 * float(np.max(v_r[travel])))


def weld_metrics(series: Mapping[str, np.ndarray], result: Optional[Mapping[str, object]] = None
                 ) -> Dict[str, object]:
    """The ``weld`` object of metrics.json from a weld-cycle series (and the action's result, if any):
    outcome, reason, distance_m, duration_s, e2_rms_mm (the result's); arc_on_s (time with the arc
    established); speed_at_arc_on_mm_s (torch speed v_E when the arc was established: a strike at
    standstill is ~0); arc_on_at_m / arc_off_at_m (s_R where the arc was established / went out);
    ramp (time from 0 to the goal's speed, the largest dv_R/dt up and down); phases (first time of each);
    restarts and restart_zones (:func:`restart_zones`; restarts: the result's count when it has one)."""
    from wmm_control.weld_cycle import PHASES
    t = np.asarray(series['t'], float)
    res = dict(result or {})
    out: Dict[str, object] = {'outcome': res.get('outcome'), 'reason': res.get('reason'),
                              'distance_m': res.get('distance'), 'duration_s': res.get('duration'),
                              'e2_rms_mm': (float(res['e2_rms']) * 1e3) if res.get('e2_rms') is not None else None}
    arc = np.asarray(series['arc_established'], bool)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out['arc_on_s'] = _f(arc.sum() * dt)
    on = np.flatnonzero(arc)
    s_r = np.asarray(series['s_R'], float)
    out['speed_at_arc_on_mm_s'] = _f(series['v_E'][on[0]] * 1e3) if len(on) else None
    out['arc_on_at_m'] = _f(s_r[on[0]]) if len(on) else None
    out['arc_off_at_m'] = _f(s_r[on[-1]]) if len(on) else None
    v_r = np.asarray(series['v_r'], float)
    ramp: Dict[str, object] = {'goal_speed_mm_s': None, 'time_to_speed_s': None, 'max_accel_mm_s2': None,
                               'max_decel_mm_s2': None}
    if len(v_r) > 1 and np.max(v_r) > 0 and dt > 0:
        top = float(np.max(v_r))
        start = int(np.flatnonzero(v_r > 0)[0])
        reach = int(np.flatnonzero(v_r >= 0.99 * top)[0])
        dv = np.diff(v_r) / dt * 1e3
        # the decel of a seam end or an abort is a step on purpose (the roller is off the seam)
        ramp = {'goal_speed_mm_s': top * 1e3, 'time_to_speed_s': _f(t[reach] - t[start]),
                'max_accel_mm_s2': _f(max(float(np.max(dv)), 0.0)), 'max_decel_mm_s2': _f(max(float(-np.min(dv)), 0.0))}
    out['ramp'] = ramp
    idx = np.asarray(series['phase_index'], float)
    out['phases'] = {name: _f(t[np.flatnonzero(idx == i)[0]]) for i, name in enumerate(PHASES)
                     if (idx == i).any()}
    zones = restart_zones(series)
    out['restarts'] = int(res['restarts']) if res.get('restarts') is not None else len(zones)
    out['restart_zones'] = zones
    if res.get('restart_lost_at') is not None:     # the cycle's own (its distance from the arc's start)
        out['restart_zones_cycle'] = [{'lost_at_m': _f(a), 'restruck_at_m': _f(b)} for a, b in
                                      zip(res['restart_lost_at'], res.get('restart_restruck_at') or ())]
    return out


def restart_zones(series: Mapping[str, np.ndarray]) -> List[Dict[str, object]]:
    """Where the arc went out in the weld and burned again (the weld cycle's arc_recovery), from the
    series: every rising edge of ``arc_established`` after the first is a re-strike, the falling edge
    before it the loss. lost_at_m / restruck_at_m: s_R of those rows (the frame of arc_on_at_m);
    overlap_m = lost_at_m - restruck_at_m, the length welded twice; t_lost_s / t_restruck_s: their times."""
    arc = np.asarray(series['arc_established'], bool)
    if len(arc) < 2:
        return []
    t = np.asarray(series['t'], float)
    s_r = np.asarray(series['s_R'], float)
    rises = np.flatnonzero(arc[1:] & ~arc[:-1]) + 1
    falls = np.flatnonzero(~arc[1:] & arc[:-1]) + 1
    if arc[0]:
        rises = np.concatenate([[0], rises])
    out = []
    for r in rises[1:]:
        f = int(falls[falls < r][-1])
        out.append({'lost_at_m': _f(s_r[f]), 'restruck_at_m': _f(s_r[r]), 'overlap_m': _f(s_r[f] - s_r[r]),
                    't_lost_s': _f(t[f]), 't_restruck_s': _f(t[r])})
    return out


def weld_rows(weld: Mapping[str, object]) -> List[Dict[str, object]]:
    """The cycle's rows for the results table (same columns as :func:`paper_claims`)."""
    ramp = weld.get('ramp') or {}
    phases = weld.get('phases') or {}
    order_ok = list(phases.values()) == sorted(phases.values())
    def row(claim, target, measured, ok):
        key = 'cycle_' + ''.join(c if c.isalnum() else '_' for c in claim.split(' (')[0]).strip('_')
        return _row(key, claim, 'cycle', target, measured, ok)
    return [
        row('weld outcome', 'COMPLETED', f'{weld.get("outcome")}: {weld.get("reason")}',
            weld.get('outcome') == 'COMPLETED'),
        row('distance welded', '> 0', _fmt(weld.get('distance_m'), ' m', 4), (weld.get('distance_m') or 0) > 0),
        row('arc-on time', '> 0', _fmt(weld.get('arc_on_s'), ' s'), (weld.get('arc_on_s') or 0) > 0),
        row('torch speed at arc strike', 'travel not started (< 1 mm/s)',
            _fmt(weld.get('speed_at_arc_on_mm_s'), ' mm/s'),
            weld.get('speed_at_arc_on_mm_s') is not None and abs(weld['speed_at_arc_on_mm_s']) < 1.0),
        row('arc on / off along the seam', 'on, then off further on',
            f'{_fmt(weld.get("arc_on_at_m"), " m", 4)} / {_fmt(weld.get("arc_off_at_m"), " m", 4)}',
            weld.get('arc_on_at_m') is not None and weld['arc_off_at_m'] > weld['arc_on_at_m']),
        row('travel-speed ramp (no step in v_R)', 'ramped', f'{_fmt(ramp.get("time_to_speed_s"), " s")} to '
            f'{_fmt(ramp.get("goal_speed_mm_s"), " mm/s")}, max {_fmt(ramp.get("max_accel_mm_s2"), " mm/s^2")}',
            (ramp.get('time_to_speed_s') or 0) > 0),
        row('phases in order', ' -> '.join(['acquire', 'arc_start', 'travel', 'crater_fill', 'done']),
            ' -> '.join(phases), order_ok and all(p in phases for p in ('acquire', 'arc_start', 'travel',
                                                                        'crater_fill', 'done'))),
    ] + [
        row(f'arc restart {n + 1} (arc_recovery)', 're-struck behind the loss',
            f'lost at {_fmt(z.get("lost_at_m"), " m", 4)}, re-struck at {_fmt(z.get("restruck_at_m"), " m", 4)} '
            f'(overlap {_fmt((z.get("overlap_m") or 0.0) * 1e3, " mm")})',
            z.get('overlap_m') is not None and z['overlap_m'] >= 0.0)
        for n, z in enumerate(weld.get('restart_zones') or ())
    ]


def quality_rows(quality: Mapping[str, object]) -> List[Dict[str, object]]:
    """The weld record's row for the results table: its verdict against the schedule's windows."""
    q = quality.get('heat_input_kj_mm') or {}
    flagged = quality.get('flagged') or []
    where = '; '.join(f'{f["quantity"]} {f["start_m"]:.4f}-{f["end_m"]:.4f} m' for f in flagged[:3])
    measured = (f'{quality.get("verdict")}: Q {_fmt(q.get("min"), "", 3)}/{_fmt(q.get("mean"), "", 3)}/'
                f'{_fmt(q.get("max"), " kJ/mm", 3)} (min/mean/max)' + (f', flagged {where}' if where else ''))
    return [{'claim': 'weld record (procedure windows)', 'key': 'weld_record', 'kind': 'cycle', 'paper': 'PASS',
             'measured': measured, 'pass': quality.get('verdict') == 'PASS'}]


def _fmt(x, unit='', digits=2) -> str:
    return 'n/a' if x is None else f'{x:.{digits}f}{unit}'


PAPER_SPEED_TOLERANCE_MM_S = 1.0   # Fig. 16 / Sec. 5.2: 7.5 +- 1 mm/s
MIN_SPEED_WINDOWS = 5              # p5..p95 of fewer 0.2 s windows mean nothing (1 s at speed)
E_MB_SETTLING_TAUS = 3.0           # E_mb can have converged after 3 time constants of its slow root


def goal_of(profile: str, speed_m_s: float = 0.0, schedule: str = '', length_m: float = 0.0) -> Dict[str, object]:
    """What a run's rows measure: the goal's speed (0: the schedule's, then the profile's v_R, as the
    weld supervisor resolves it), the schedule's speed tolerance, its length. ``goal`` of metrics.json."""
    from wmm_control.params import load_profile
    from wmm_control.weld_schedule import DEFAULT_NAME, SCHEDULES, load_schedules, default_path
    name = schedule or DEFAULT_NAME
    try:
        sch = load_schedules(str(default_path()))[name]
    except (ValueError, OSError, KeyError):     # an unreadable file: the built-in schedule of that name
        sch = SCHEDULES.get(name, SCHEDULES[DEFAULT_NAME])
    v = float(speed_m_s) or sch.travel_speed or load_profile(profile).v_R
    return {'speed_mm_s': v * 1e3, 'speed_tolerance_mm_s': sch.travel_speed_tolerance * 1e3,
            'paper_speed_tolerance_mm_s': PAPER_SPEED_TOLERANCE_MM_S, 'schedule': name,
            'length_m': float(length_m), 'profile': profile}


def _goal(metrics: Mapping[str, object]) -> Mapping[str, object]:
    return metrics.get('goal') or goal_of(str(metrics.get('profile') or 'production'))


def e5_time_constant_s(profile: str, speed_mm_s: float) -> float:
    """[s] the slow root of e5'' + k6 e5' + v k5 e5 = 0 (doc/derivation.md 6.4) with the profile's gains
    at the goal's speed: how fast E_mb can converge at all."""
    from wmm_control.params import load_profile
    p = load_profile(profile).platform
    v = speed_mm_s * 1e-3
    disc = p.k6 * p.k6 - 4.0 * v * p.k5
    slow = (-p.k6 + math.sqrt(disc)) / 2.0 if disc >= 0 else -p.k6 / 2.0
    return math.inf if slow >= 0 else -1.0 / slow


def _speed_applies(metrics: Mapping[str, object]) -> str:
    at = metrics.get('at_speed_s')
    if metrics.get('converge_time_s') is None or at is None:
        return ''                      # never converged: the rows fail on their missing figures
    if at < MIN_SPEED_WINDOWS * SPEED_WINDOW_S:
        return (f'the torch was at the goal\'s speed for {at:.2f} s, fewer than {MIN_SPEED_WINDOWS} '
                f'{SPEED_WINDOW_S:g} s windows')
    return ''


def _e_mb_applies(metrics: Mapping[str, object]) -> str:
    at = metrics.get('at_speed_s')
    if at is None:
        return ''
    goal = _goal(metrics)
    tau = e5_time_constant_s(str(metrics.get('profile') or goal['profile']), float(goal['speed_mm_s']))
    if at < E_MB_SETTLING_TAUS * tau:
        return (f'{at:.1f} s at speed, under {E_MB_SETTLING_TAUS:g} time constants of the e5 loop '
                f'({tau:.1f} s with these gains at {float(goal["speed_mm_s"]):g} mm/s; doc/derivation.md 6.4)')
    return ''


#: (row keys, rule): the rule's reason ('' = the rows apply) marks those rows n/a
APPLICABILITY = (
    (('speed_paper', 'speed_production'), _speed_applies),
    (('e_mb_paper', 'e5_production'), _e_mb_applies),
)


def apply_applicability(rows: List[Dict[str, object]], metrics: Mapping[str, object]) -> List[Dict[str, object]]:
    """Rows whose key a rule of :data:`APPLICABILITY` rules out: result 'n/a', pass None, why."""
    for keys, rule in APPLICABILITY:
        why = rule(metrics)
        if why:
            for r in rows:
                if r.get('key') in keys:
                    r.update(result='n/a', why=why)
                    r['pass'] = None
    return rows


def _row(key, claim, kind, target, measured, passed, label: str = '', label_target: str = '') -> Dict[str, object]:
    """A row; ``label`` / ``label_target``: the claim and target without this run's goal in them (a
    sweep's summary, whose cases have different goals)."""
    ok = bool(passed)
    r = {'key': key, 'claim': claim, 'kind': kind, 'paper': target, 'measured': measured, 'pass': ok,
         'result': 'PASS' if ok else 'FAIL'}
    if label:
        r.update(label=label, label_target=label_target or target)
    return r


def paper_claims(metrics: Mapping[str, object]) -> List[Dict[str, object]]:
    """Rows {key, claim, kind ('paper'|'production'), paper (the target), measured, pass, result} comparing
    a run with the paper's claims (Sec. 5.2) and the production targets, for the run's goal (metrics'
    ``goal``, else the profile's v_R). A missing figure fails its row; a row that cannot apply is n/a."""
    ct = metrics.get('converge_time_s')
    sp = metrics.get('ee_speed_mm_s') or {}
    p5, p95, mean = sp.get('p5'), sp.get('p95'), sp.get('mean')
    e4, e5, e6 = metrics.get('e4_final_mm'), metrics.get('e5_final_mm'), metrics.get('e6_final_deg')
    post = metrics.get('posture_error_max_deg')
    speed_txt = 'n/a' if p5 is None else f'mean {mean:.2f}, p5..p95 {p5:.2f}..{p95:.2f} mm/s'
    e_mb_txt = f'e4 {_fmt(e4, " mm")}, e5 {_fmt(e5, " mm")}, e6 {_fmt(e6, " deg")}'
    goal = _goal(metrics)
    v, tol, ptol = (float(goal['speed_mm_s']), float(goal['speed_tolerance_mm_s']),
                    float(goal['paper_speed_tolerance_mm_s']))

    def within(x, lo, hi):
        return x is not None and lo <= x <= hi

    rows = [
        _row('converge_paper', 'E_T converges (|e1|,|e2| <= 0.5 mm, |e3| <= 1 deg) in about 3 s', 'paper',
             '~3 s (Fig. 11)', _fmt(ct, ' s'), ct is not None and ct <= 4.0),
        _row('speed_paper', f'torch speed along the seam {v:g} +- {ptol:g} mm/s', 'paper',
             f'{v:g} +- {ptol:g} mm/s (Fig. 16)', speed_txt,
             within(p5, v - ptol, v + ptol) and within(p95, v - ptol, v + ptol),
             f'torch speed along the seam: the goal\'s +- {ptol:g} mm/s', f'goal +- {ptol:g} mm/s (Fig. 16)'),
        _row('e_mb_paper', 'E_mb = [e4, e5, e6] converges', 'paper', '-> 0 (Fig. 12, 18)', e_mb_txt,
             e4 is not None and abs(e4) <= 1.0 and e5 is not None and abs(e5) <= 1.0
             and e6 is not None and abs(e6) <= 1.0),
        _row('posture_paper', 'arm stays near the good posture (pi/4, pi/2, -pi/4)', 'paper', 'kept (Fig. 13)',
             _fmt(post, ' deg max'), post is not None and post <= 15.0),
        _row('converge_production', 'converged within 3 s', 'production', '<= 3 s', _fmt(ct, ' s'),
             ct is not None and ct <= 3.0),
        _row('speed_production', f'torch speed p5..p95 within {v:g} +- {tol:g} mm/s', 'production',
             f'{v - tol:.1f}..{v + tol:.1f} mm/s', speed_txt,
             within(p5, v - tol, v + tol) and within(p95, v - tol, v + tol),
             'torch speed p5..p95 within the goal\'s +- the schedule\'s tolerance', 'goal +- travel_speed_tolerance'),
        _row('e5_production', '|e5| < 0.5 mm at the end', 'production', '< 0.5 mm', _fmt(e5, ' mm'),
             e5 is not None and abs(e5) < 0.5),
        _row('posture_production', 'no joint more than 10 deg from the good posture', 'production', '<= 10 deg',
             _fmt(post, ' deg max'), post is not None and post <= 10.0),
    ]
    return apply_applicability(rows, metrics)


def failed_rows(rows: List[Mapping[str, object]]) -> List[Mapping[str, object]]:
    """The rows that FAIL (n/a rows never do)."""
    return [r for r in rows if r.get('result', 'PASS' if r.get('pass') else 'FAIL') == 'FAIL']


def claims_table(rows: List[Mapping[str, object]]) -> str:
    """Plain-text table of :func:`paper_claims` rows (for the CLI)."""
    head = ('claim', 'kind', 'target', 'measured', 'result')
    body = [(str(r['claim']), str(r['kind']), str(r['paper']), str(r['measured']),
             r.get('result') or ('PASS' if r['pass'] else 'FAIL')) for r in rows]
    widths = [max(len(x[i]) for x in [head] + body) for i in range(5)]
    line = '  '.join('{:<%d}' % w for w in widths)
    notes = [f'n/a: {r["claim"]}: {r["why"]}' for r in rows if r.get('result') == 'n/a']
    return '\n'.join([line.format(*head), line.format(*('-' * w for w in widths))]
                     + [line.format(*b) for b in body] + notes)
