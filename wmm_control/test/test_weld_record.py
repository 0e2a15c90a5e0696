"""weld_record.py against hand-computed values: the heat input Q = k U I / v, the rows of every
millimetre, the stretches outside a window located to the millimetre, the verdicts, the file, the size
of a 10 m record."""
import json
import math
import random

import pytest

from wmm_control import weld_record as wr
from wmm_control.weld_schedule import SCHEDULES
from wmm_control.weld_record import Procedure, RecordBuilder, StepSample

PROC = Procedure.from_schedule(SCHEDULES['default'])
# the synthetic welds below run at 10 mm/s: windows around that operating point (Q = 0.2816 kJ/mm)
PROC_T = Procedure('t', 'mig_mag', 160.0, 22.0, (('current', 145.0, 175.0), ('voltage', 20.5, 23.5),
                                                  ('travel_speed', 0.008, 0.012), ('heat_input', 0.25, 0.32)))
V = 0.01            # [m/s] 0.1 mm a 10 ms step: 10 steps a millimetre
DT = 0.01


def test_heat_input_by_hand():
    # MIG/MAG k = 0.8: 0.8 * 22 V * 160 A / 0.0075 m/s = 375 466.7 J/m = 0.37547 kJ/mm
    assert wr.heat_input_kj_mm(0.8, 22.0, 160.0, 0.0075) == pytest.approx(0.3754667, rel=1e-6)
    # TIG k = 0.6: 0.6 * 12 V * 100 A / 0.002 m/s = 360 000 J/m = 0.36 kJ/mm
    assert wr.heat_input_kj_mm(0.6, 12.0, 100.0, 0.002) == pytest.approx(0.36, rel=1e-9)
    assert math.isnan(wr.heat_input_kj_mm(0.8, 22.0, 160.0, 0.0))       # standing still: no Q
    assert math.isnan(wr.heat_input_kj_mm(0.8, math.nan, 160.0, 0.0075))
    assert PROC.thermal_efficiency == 0.8


def weld(n_steps, voltage=lambda s: 22.0, current=lambda s: 160.0, ramp_steps=0, phase_end=None,
         arc_from=3, e1=lambda t: 1e-4):
    """Steps of a weld at V: 3 steps arc_start (arc from step ``arc_from``), ``ramp_steps`` of v_r
    ramping, then travel; the read-back as functions of the builder's distance."""
    b = RecordBuilder(PROC_T, travel_speed=V, meta={'name': 't.json', 'cycle_id': 1})
    s = 0.0
    v_prev = 0.0
    for k in range(n_steps):
        t = 100.0 + k * DT
        if k > 0:
            s += v_prev * DT
        if k < 3:
            ph, v_r = 'arc_start', 0.0
        elif k < 3 + ramp_steps:
            ph, v_r = 'travel', V * (k - 2) / (ramp_steps + 1)
        else:
            ph, v_r = 'travel', V
        if phase_end is not None and k >= phase_end:
            ph = 'ramp_down'
        b.add(StepSample(t, ph, v_r, k >= arc_from, current(s), voltage(s), e1(t), -2e-4, 0.01))
        v_prev = v_r
    return b


def test_rows_are_millimetres_with_their_means_and_heat_input():
    b = weld(3 + 200)          # 200 steps of travel = 20 mm (+ the arc_start steps at s = 0)
    b.finish('COMPLETED', 'completed: length 0.02 m reached')
    d = b.to_dict()
    cols = d['columns']
    rows = [dict(zip(cols, r)) for r in d['rows']]
    assert [r['distance_m'] for r in rows[:3]] == [0.0, 0.001, 0.002]
    assert len(rows) == 20          # the travel steps are at 0, 0.1, ... 19.9 mm: mm 0..19
    r = rows[5]
    assert r['current_a'] == 160.0 and r['voltage_v'] == 22.0 and r['travel_speed_mm_s'] == 10.0
    # 0.8 * 22 * 160 / 0.01 = 281 600 J/m
    assert r['heat_input_kj_mm'] == pytest.approx(0.2816, abs=1e-4)
    assert r['e1_mm'] == 0.1 and r['e2_mm'] == -0.2 and r['e3_deg'] == pytest.approx(math.degrees(0.01), abs=1e-3)
    assert r['time_s'] == pytest.approx(0.03 + 5 * 0.1, abs=1e-9)   # the strike at 0.03 s, then 0.1 s a mm
    s = d['summary']
    assert s['welded_mm'] == 20 and s['length_m'] == pytest.approx(0.0199, abs=1e-9)
    assert s['arc_on_s'] == pytest.approx(2.00, abs=1e-9)      # 200 steps of 10 ms with the arc


def test_the_travel_speed_is_the_torchs_from_the_reference_and_e1():
    # e1 (the reference ahead of the torch) grows 1 mm/s: the torch runs at 10 - 1 = 9 mm/s, and the heat
    # input follows: 0.8 * 22 * 160 / 0.009 = 312 889 J/m
    b = weld(3 + 100, e1=lambda t: 1e-4 + 0.001 * max(0.0, t - 100.03))
    b.finish('COMPLETED')
    d = b.to_dict()
    rows = [dict(zip(d['columns'], r)) for r in d['rows']]
    for r in rows[1:]:
        assert r['travel_speed_mm_s'] == pytest.approx(9.0, abs=1e-3)
        assert r['heat_input_kj_mm'] == pytest.approx(0.8 * 22 * 160 / 0.009 * 1e-6, abs=1e-4)
    # the first millimetre starts from the torch standing at the strike (the step before it)
    assert rows[0]['travel_speed_mm_s'] < 9.0


def test_a_stretch_outside_the_voltage_window_is_located_to_the_millimetre():
    # 28 V from 10 mm to 15 mm (window 20.5-23.5 V); also the heat input: 0.8 * 28 * 160 / 0.0075
    drift = lambda s: 28.0 if 0.010 - 1e-9 <= s < 0.015 - 1e-9 else 22.0
    proc = Procedure.from_schedule(SCHEDULES['default'])
    b = RecordBuilder(proc, travel_speed=0.0075)
    s, k = 0.0, 0
    while s < 0.030:
        b.add(StepSample(k * DT, 'travel', 0.0075, True, 160.0, drift(s), 0, 0, 0))
        s += 0.0075 * DT
        k += 1
    b.finish('COMPLETED')
    d = b.to_dict()
    assert d['verdict'] == wr.FLAGGED
    got = {f['quantity']: f for f in d['flagged']}
    assert set(got) == {'voltage', 'heat_input'}
    v = got['voltage']
    # the first and last millimetre of the drift are part-drifted: each row is a mean over its samples
    assert v['start_m'] == pytest.approx(0.010, abs=1e-9) and v['end_m'] == pytest.approx(0.015, abs=1e-9)
    assert v['worst'] == 28.0
    assert got['heat_input']['worst'] == pytest.approx(0.8 * 28 * 160 / 0.0075 * 1e-6, abs=1e-4)
    assert d['summary']['voltage_v']['max'] == 28.0 and d['summary']['voltage_v']['min'] == 22.0


def test_below_a_window_the_worst_is_the_lowest():
    cur = lambda s: 130.0 if 0.004 <= s < 0.006 else (140.0 if 0.006 <= s < 0.008 else 160.0)
    b = weld(3 + 150, current=cur)
    b.finish('COMPLETED')
    f = [x for x in b.stretches() if x['quantity'] == 'current']
    assert len(f) == 1 and f[0]['worst'] == 130.0
    assert f[0]['start_m'] == pytest.approx(0.004, abs=1e-9) and f[0]['end_m'] == pytest.approx(0.008, abs=1e-9)


def test_the_ramp_up_and_the_ramp_down_are_recorded_not_checked():
    # v_r ramps over 40 steps (2 mm): the torch's speed there is below the window; ramp_down at the end
    b = weld(3 + 300, ramp_steps=40, phase_end=250)
    b.finish('COMPLETED')
    d = b.to_dict()
    cols = d['columns']
    rows = [dict(zip(cols, r)) for r in d['rows']]
    assert rows[0]['checked'] == 0 and rows[-1]['checked'] == 0 and rows[-1]['phase'] == 'ramp_down'
    assert any(r['travel_speed_mm_s'] < 8.0 for r in rows if not r['checked'])
    assert d['flagged'] == [] and d['verdict'] == wr.PASS
    assert 0 < d['summary']['checked_mm'] < d['summary']['welded_mm']


def test_the_verdicts():
    ok = weld(3 + 100)
    ok.finish('COMPLETED')
    assert ok.to_dict()['verdict'] == wr.PASS
    # 9 mm of 0.2816 kJ/mm, and the first one at 9 mm/s (the torch stands at the strike for a step: 0.9 mm
    # in 0.1 s from the step before): 0.8 * 22 * 160 / 0.009 = 0.3129 kJ/mm
    assert ok.mean_heat_input == pytest.approx((9 * 0.28160 + 0.31289) / 10, abs=1e-4)
    aborted = weld(3 + 100)
    aborted.finish('ABORTED', 'arc lost in travel at 0.0100 m')
    d = aborted.to_dict()
    assert d['verdict'] == wr.INCOMPLETE and 'arc lost' in d['verdict_reason']
    assert d['summary']['welded_mm'] == 10 and len(d['rows']) == 10    # what was welded stays
    running = weld(3 + 55)
    d = running.to_dict()
    assert d['verdict'] == wr.INCOMPLETE and len(d['rows']) == 6     # the open millimetre too
    never = weld(3 + 100, ramp_steps=200)   # no mm at the goal's speed
    never.finish('COMPLETED')
    assert never.to_dict()['verdict'] == wr.FLAGGED


def test_steps_without_the_arc_or_with_an_invalid_reading_add_no_row():
    b = weld(3 + 30, arc_from=10 ** 6)
    b.finish('CANCELLED', 'cancelled by the operator in travel')
    d = b.to_dict()
    assert d['rows'] == [] and d['verdict'] == wr.INCOMPLETE and d['summary']['heat_input_kj_mm'] is None
    b = weld(3 + 30, voltage=lambda s: math.nan)
    assert b.to_dict()['rows'] == []


def test_the_file_is_json_equal_to_to_dict_and_rewritten_atomically(tmp_path):
    b = weld(3 + 100, voltage=lambda s: 25.0 if s > 0.005 else 22.0)
    f = wr.RecordFile(tmp_path / 'records', wr.record_name('/robot1', __import__('datetime').datetime(
        2026, 12, 25, 1, 2, 3, tzinfo=__import__('datetime').timezone.utc), 7))
    assert f.path.name == 'weld_robot1_20261225-010203_c7.json'
    f.write(b.to_json())
    assert json.loads(f.path.read_text()) == json.loads(json.dumps(b.to_dict()))
    b.finish('COMPLETED')
    f.write(b.to_json())
    d = wr.load(f.path)
    assert d == json.loads(json.dumps(b.to_dict())) and d['verdict'] == wr.FLAGGED
    assert [p.name for p in f.dir.iterdir()] == [f.path.name]      # no temporary file left
    assert wr.record_name('', __import__('datetime').datetime(2026, 1, 1), 1).startswith('weld_wmm_')
    lines = wr.describe(d)
    assert 'FLAGGED' in lines[0] and any('voltage' in ln for ln in lines[2:])


def test_a_10_m_record_costs_under_1_mb(tmp_path):
    """10 m at 7.5 mm/s on 100 Hz steps with read-back noise: the real builder, the real file."""
    rng = random.Random(1)
    b = RecordBuilder(PROC, travel_speed=0.0075)
    k = 0
    s = 0.0
    while s < 10.0:
        b.add(StepSample(1000.0 + k * DT, 'travel', 0.0075, True, 160.0 + rng.gauss(0, 1.5),
                         22.0 + rng.gauss(0, 0.15), rng.gauss(0, 2e-5), rng.gauss(0, 2e-4), rng.gauss(0, 2e-3)))
        s += 0.0075 * DT
        k += 1
    b.finish('COMPLETED')
    f = wr.RecordFile(tmp_path, 'ten_m.json')
    f.write(b.to_json())
    size = f.path.stat().st_size
    print(f'\n10 m weld record: {len(b.rows)} rows, {size} bytes ({size / 1e6:.3f} MB)')
    (tmp_path.parent / 'weld_record_10m_bytes.txt').write_text(f'{size}\n')
    assert len(b.rows) == 10000
    assert size < 1_000_000


def test_an_arc_restart_marks_the_overlap_welded_twice():
    """travel 10 mm, the arc out (arc_recovery: back 4 mm at V with the arc off), struck again, 10 mm on:
    the record names the stretch welded twice, from the cycle's phases alone (a bag rebuilds it)."""
    b = RecordBuilder(PROC_T, travel_speed=V, meta={'name': 't.json', 'cycle_id': 1})
    t, k = 100.0, 0
    plan = ([('travel', V, True)] * 100 + [('arc_recovery', -V, False)] * 40 + [('arc_recovery', 0.0, False)] * 5
            + [('arc_recovery', 0.0, True)] * 2 + [('travel', V, True)] * 100)
    for ph, v_r, arc in plan:
        b.add(StepSample(t + k * DT, ph, v_r, arc, 160.0, 22.0, 1e-4, -2e-4, 0.01))
        k += 1
    b.finish('COMPLETED', 'completed')
    d = b.to_dict()
    assert d['summary']['restarts'] == 1 and len(d['overlaps']) == 1
    o = d['overlaps'][0]
    # the arc was last on at 99 steps of V (9.9 mm) and struck again 40 steps of V behind the 10 mm reached
    assert o['lost_at_m'] == pytest.approx(99 * V * DT, abs=1e-6)
    assert o['restruck_at_m'] == pytest.approx(60 * V * DT, abs=1e-6)
    assert o['overlap_m'] == pytest.approx(39 * V * DT, abs=1e-6)
    assert any("welded twice" in line for line in wr.describe(d))
