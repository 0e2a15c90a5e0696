"""The weld record of a simulated weld (make sim --cycle weld) with the weld board's faults placed along
the seam: a 20 mm voltage drift is FLAGGED where it was, an arc lost mid-seam leaves an INCOMPLETE
record of what was welded; and the bag rebuilds each record to the same (weld_report)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph


def _run(tmp_path, *extra, length):
    env = dict(os.environ, WMM_SIM_STARTUP_TIMEOUT_S='60')
    proc = subprocess.run([sys.executable, '-m', 'wmm_sim.run_sim', '--cycle', 'weld', '--length', str(length),
                           '--duration', '120', '--out', str(tmp_path), *extra],
                          capture_output=True, text=True, timeout=400, env=env)
    run = (tmp_path / 'latest').resolve()
    assert (run / 'metrics.json').is_file(), proc.stdout[-4000:] + proc.stderr[-4000:]
    return proc, run, json.loads((run / 'metrics.json').read_text())


def _same_from_the_bag(run, tmp_path):
    rep = subprocess.run([sys.executable, '-m', 'wmm_sim.weld_report', str(run / 'bag'), '--out', str(tmp_path / 'r'),
                          '--compare', str(run / 'weld_record_1.json')], capture_output=True, text=True, timeout=120)
    assert rep.returncode == 0 and 'equal' in rep.stdout, rep.stdout + rep.stderr


def test_a_20_mm_voltage_drift_at_0_10_m_is_flagged_where_it_was(tmp_path):
    proc, run, metrics = _run(tmp_path, '--board-fault', 'voltage_drift@0.10:0.02', length=0.2)
    weld = metrics['weld']
    assert weld['outcome'] == 'COMPLETED', weld
    q = weld['quality']
    assert q['verdict'] == 'FLAGGED', q
    volt = [f for f in q['flagged'] if f['quantity'] == 'voltage']
    assert len(volt) == 1, q['flagged']
    assert volt[0]['start_m'] == pytest.approx(0.10, abs=0.002) and volt[0]['end_m'] == pytest.approx(0.12, abs=0.002)
    assert volt[0]['worst'] == pytest.approx(28.0, abs=0.5)                 # 22 V + the 6 V drift
    # nothing else is outside its window but the heat input the drift raised (0.8 * 28 * 160 / 7.5 mm/s)
    assert {f['quantity'] for f in q['flagged']} <= {'voltage', 'heat_input'}
    for f in q['flagged']:
        assert 0.098 <= f['start_m'] and f['end_m'] <= 0.122, f
    rows = {r['claim']: r for r in metrics['claims']}
    assert not rows['weld record (procedure windows)']['pass']
    assert 'FLAGGED' in proc.stdout and 'voltage' in proc.stdout
    _same_from_the_bag(run, tmp_path)


def test_an_arc_lost_mid_seam_is_restarted_and_the_record_marks_the_overlap(tmp_path):
    """The arc lost 0.05 m along the weld: the cycle backs up and strikes again (arc_recovery); the record
    names the stretch welded twice, restart_overlap long, just behind the loss, and a bag rebuilds it
    equal. (A weld that does not complete leaves an INCOMPLETE record: the supervisor's record test.)"""
    from wmm_control.weld_schedule import SCHEDULES
    proc, run, metrics = _run(tmp_path, '--board-fault', 'arc_loss@0.05', '--no-plots', length=0.15)
    weld = metrics['weld']
    assert weld['outcome'] == 'COMPLETED' and weld['restarts'] == 1, weld
    record = json.loads((run / 'weld_record_1.json').read_text())
    assert record['summary']['restarts'] == 1 and len(record['overlaps']) == 1, record['overlaps']
    o = record['overlaps'][0]
    arc_on = record['rows'][0][0]
    assert o['lost_at_m'] - arc_on == pytest.approx(0.05, abs=0.002), (o, arc_on)
    assert o['overlap_m'] == pytest.approx(SCHEDULES['default'].restart_overlap, abs=0.001), o
    _same_from_the_bag(run, tmp_path)
