"""A whole weld cycle in the sim graph through the Weld action (issue 13): ``make sim --cycle weld``.

The weld supervisor runs in the lockstep graph as a participant (trigger synced): the sim holds at
t_1 until the goal executes, waits each step for the supervisor's WeldCommand and CycleCommand, and
ends when the cycle is done. Checked on the recorded series (one row per lockstep step):
every phase in order, the controllers idle before the goal, the arc established only on the acquired
seam and only in the arc phases, v_R ramped (no step), the stop with crater fill, result COMPLETED
with the distance; and the same run composed and in processes is the same sample for sample.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from wmm_control.weld_cycle import ARC_PHASES, PHASES
from wmm_sim.sim_core import load_series

pytestmark = pytest.mark.graph

LENGTH = 0.03      # [m]: 4 s of travel at 7.5 mm/s, after about 5 s of acquire and flows


def _run(tmp_path, *extra):
    env = dict(os.environ, WMM_SIM_STARTUP_TIMEOUT_S='60')
    proc = subprocess.run([sys.executable, '-m', 'wmm_sim.run_sim', '--cycle', 'weld', '--length', str(LENGTH),
                           '--duration', '40', '--out', str(tmp_path), *extra],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    run = (tmp_path / 'latest').resolve()
    return proc, json.loads((run / 'metrics.json').read_text()), load_series(run / 'series.npz')


def _phase(series, name):
    return np.asarray(series['phase_index']) == PHASES.index(name)


def test_a_lockstep_weld_cycle_through_the_action(tmp_path):
    proc, metrics, s = _run(tmp_path / 'composed')
    weld = metrics['weld']
    assert weld['outcome'] == 'COMPLETED', weld
    assert weld['distance_m'] == pytest.approx(LENGTH, abs=1e-3)
    # every phase, in order, each once ('checks' runs in the goal callback: a failing check rejects the
    # goal, so it never is a step of its own)
    idx = np.asarray(s['phase_index'])
    seen = [PHASES[int(i)] for k, i in enumerate(idx) if i >= 0 and (k == 0 or i != idx[k - 1])]
    stepped = [p for p in PHASES if p != 'checks']
    assert seen == stepped, seen
    assert list(weld['phases']) == stepped
    # before the goal (idle, checks) the controllers hold everything still
    before = _phase(s, 'idle') | _phase(s, 'checks')
    assert before.any() and not np.asarray(s['cycle_enable'])[before].any()
    assert np.all(np.asarray(s['th1_dot'])[before] == 0) and np.all(np.asarray(s['tau_rw'])[before] == 0)
    # the arc: established only in the arc phases, struck on the acquired seam, never moving with it off
    arc = np.asarray(s['arc_established'], bool)
    in_arc_phase = np.isin(idx, [PHASES.index(p) for p in ARC_PHASES])
    assert arc.any() and not (arc & ~in_arc_phase).any()
    first = int(np.flatnonzero(arc)[0])
    assert abs(s['e2_true'][first]) <= 0.5e-3 and abs(s['e1_true'][first]) <= 0.5e-3
    travel = _phase(s, 'travel')
    assert arc[travel].all(), 'the motors moved with the arc off during travel'
    # v_R: ramped from 0 (bounded steps), 0 outside travel/ramp_down, 0 in crater fill
    v_r = np.asarray(s['v_r'])
    assert v_r.max() == pytest.approx(0.0075, rel=1e-6)
    dt = float(np.median(np.diff(s['t'])))
    assert np.max(np.abs(np.diff(v_r))) / dt <= 0.02 + 1e-9       # the schedules' accelerations
    assert np.all(v_r[_phase(s, 'crater_fill')] == 0) and np.all(v_r[~(travel | _phase(s, 'ramp_down'))] == 0)
    assert weld['arc_on_s'] > 0 and weld['arc_off_at_m'] > weld['arc_on_at_m']
    rows = {r['claim']: r for r in metrics['claims'] if r['kind'] == 'cycle'}
    assert rows['weld outcome']['pass'] and rows['phases in order']['pass']
    assert 'weld COMPLETED' in proc.stdout

    # the same run, one process per node: the same series, sample for sample
    _, metrics2, s2 = _run(tmp_path / 'processes', '--processes')
    assert metrics2['weld']['outcome'] == 'COMPLETED'
    for k in ('t', 'e1_true', 'e2_true', 'th1_dot', 'tau_rw', 'v_r', 'phase_index', 'arc_established'):
        assert np.array_equal(np.asarray(s[k]), np.asarray(s2[k])), k
