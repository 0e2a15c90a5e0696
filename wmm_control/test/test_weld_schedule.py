"""weld_schedule.py: every value ranged and described, the shipped YAML is the generated one, a bad
file or value is one line naming the file, schedule and key, and the CLI exits non-zero on it."""
import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from wmm_control import weld_schedule as ws
from wmm_control.weld_schedule import SCHEDULE_SPECS, SCHEDULES, ScheduleError, WeldSchedule

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'weld_schedules.yaml'


def test_every_value_has_unit_description_and_a_range_holding_the_defaults():
    assert len(SCHEDULE_SPECS) >= 15
    for key, spec in SCHEDULE_SPECS.items():
        assert spec.unit and spec.description, key
        for s in SCHEDULES.values():
            if spec.choices:
                assert getattr(s, key) in spec.choices, (s.name, key)
                continue
            assert spec.min < spec.max, key
            assert spec.min <= getattr(s, key) <= spec.max, (s.name, key)


def test_the_issue_values_are_there():
    for key in ('pre_flow_s', 'arc_establish_timeout_s', 'acceleration', 'deceleration', 'crater_fill_s',
                'post_flow_s', 'acquire_tol_e2', 'acquire_tol_e3', 'acquire_dwell_s', 'checks_timeout_s',
                'acquire_timeout_s', 'ramp_down_timeout_s', 'travel_speed', 'max_travel_speed'):
        assert key in SCHEDULE_SPECS


def test_committed_yaml_equals_generated_and_loads_back():
    assert CONFIG.read_text() == ws.config_yaml(), \
        'regenerate: python -m wmm_control.weld_schedule --write-config wmm_control/config/weld_schedules.yaml'
    loaded = ws.load_schedules(CONFIG)
    assert loaded == SCHEDULES
    assert 'default' in loaded


def test_a_schedule_lists_only_what_it_changes_from_default(tmp_path):
    f = tmp_path / 's.yaml'
    f.write_text('schedules:\n  default:\n    pre_flow_s: 0.7\n  fast:\n    acceleration: 0.01\n')
    got = ws.load_schedules(f)
    assert got['default'].pre_flow_s == 0.7
    assert got['fast'].pre_flow_s == 0.7            # inherited from the file's default
    assert got['fast'].acceleration == 0.01
    assert got['fast'].name == 'fast'
    assert got['default'].acceleration == WeldSchedule().acceleration


def test_a_file_without_default_gets_the_built_in_one(tmp_path):
    f = tmp_path / 's.yaml'
    f.write_text('schedules:\n  other:\n    crater_fill_s: 1.0\n')
    got = ws.load_schedules(f)
    assert got['default'] == SCHEDULES['default']
    assert got['other'].crater_fill_s == 1.0


BAD = [
    ('schedules:\n  default:\n    pre_flow_s: 99\n', 'default', 'pre_flow_s', 'out of range'),
    ('schedules:\n  default:\n    pre_flow_s: .nan\n', 'default', 'pre_flow_s', 'out of range'),
    ('schedules:\n  default:\n    pre_flow_s: -1\n', 'default', 'pre_flow_s', 'out of range'),
    ('schedules:\n  default:\n    pre_flow_s: abc\n', 'default', 'pre_flow_s', 'must be a number'),
    ('schedules:\n  default:\n    pre_flow_s: true\n', 'default', 'pre_flow_s', 'must be a number'),
    ('schedules:\n  x:\n    pre_flw_s: 1\n', 'x', 'pre_flw_s', 'unknown key'),
    ('schedules:\n  x:\n    travel_speed: 0.05\n', 'x', 'travel_speed', 'max_travel_speed'),
    ('schedules:\n  x:\n    deceleration: 0.0001\n', 'x', 'ramp_down_timeout_s', 'ramp down'),
    ('schedules:\n  x:\n    acquire_dwell_s: 5\n    acquire_timeout_s: 4\n', 'x', 'acquire_timeout_s',
     'dwell'),
    ('schedules:\n  x: 3\n', 'x', '', 'mapping'),
    ('schedules: {}\n', '', '', 'non-empty'),
    ('other: 1\n', '', '', 'top-level key'),
    ('schedules:\n  x: [1\n', '', '', 'not valid YAML'),
    ('', '', '', 'top-level key'),
]


@pytest.mark.parametrize('text,schedule,key,words', BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_file_is_one_line_naming_file_schedule_and_key(tmp_path, text, schedule, key, words):
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    with pytest.raises(ScheduleError) as exc:
        ws.load_schedules(f)
    msg = str(exc.value)
    assert '\n' not in msg
    assert str(f) in msg and words in msg
    if schedule:
        assert f"schedule '{schedule}'" in msg
    if key:
        assert key in msg and exc.value.key == key


def test_missing_file_is_a_schedule_error(tmp_path):
    with pytest.raises(ScheduleError, match='cannot read'):
        ws.load_schedules(tmp_path / 'nope.yaml')


def test_cli_validates(tmp_path, capsys):
    assert ws.main([str(CONFIG)]) == 0
    assert 'valid' in capsys.readouterr().out
    bad = tmp_path / 'bad.yaml'
    bad.write_text('schedules:\n  default:\n    post_flow_s: 1000\n')
    assert ws.main([str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'post_flow_s' in err and str(bad) in err
    assert ws.main([]) == 2


def test_cli_write_config(tmp_path):
    out = tmp_path / 'w.yaml'
    assert ws.main(['--write-config', str(out)]) == 0
    assert out.read_text() == ws.config_yaml()


def test_select_default_and_unknown():
    assert ws.select(SCHEDULES, '') is SCHEDULES['default']
    assert ws.select(SCHEDULES, None) is SCHEDULES['default']
    assert ws.select(SCHEDULES, 'thin_sheet').name == 'thin_sheet'
    with pytest.raises(ScheduleError, match="unknown weld schedule 'nope'.*default"):
        ws.select(SCHEDULES, 'nope')


def test_validate_schedule_refuses_a_replaced_bad_value():
    bad = dataclasses.replace(WeldSchedule(), post_flow_s=math.inf)
    with pytest.raises(ScheduleError, match='post_flow_s'):
        ws.validate_schedule(bad)


def test_yaml_values_are_floats_for_every_key():
    data = yaml.safe_load(CONFIG.read_text())
    for name, values in data['schedules'].items():
        assert set(values) == set(SCHEDULE_SPECS), name
        for key, v in values.items():     # a count is a YAML int, a choice a str, every other value a float
            want = str if key in ws.CHOICE_FIELDS else int if SCHEDULE_SPECS[key].integer else float
            assert isinstance(v, want), (name, key, v)
            assert not isinstance(v, bool), (name, key)


def test_the_restart_values_are_validated_and_zero_restarts_is_allowed(tmp_path):
    for key in ('max_restarts', 'restart_overlap', 'restart_backtrack_speed'):
        assert key in SCHEDULE_SPECS
    assert SCHEDULE_SPECS['max_restarts'].integer and not SCHEDULE_SPECS['restart_overlap'].integer
    f = tmp_path / 's.yaml'
    f.write_text('schedules:\n  none:\n    max_restarts: 0\n  three:\n    max_restarts: 3.0\n')
    got = ws.load_schedules(f)
    assert got['none'].max_restarts == 0 and got['three'].max_restarts == 3
    assert type(got['three'].max_restarts) is int
    for text, key, words in (
            ('max_restarts: 1.5', 'max_restarts', 'whole number'),
            ('max_restarts: -1', 'max_restarts', 'out of range'),
            ('max_restarts: true', 'max_restarts', 'must be a number'),
            ('restart_overlap: -0.001', 'restart_overlap', 'out of range'),
            ('restart_overlap: .nan', 'restart_overlap', 'out of range'),
            ('restart_backtrack_speed: 0.0', 'restart_backtrack_speed', 'out of range'),
            ('restart_backtrack_speed: 0.05', 'restart_backtrack_speed', 'above max_travel_speed')):
        f.write_text(f'schedules:\n  s:\n    {text}\n')
        with pytest.raises(ScheduleError, match=words) as exc:
            ws.load_schedules(f)
        assert f"schedule 's'" in str(exc.value) and key in str(exc.value), str(exc.value)


def test_python_dash_m_exit_codes(tmp_path):
    import subprocess
    import sys
    ok = subprocess.run([sys.executable, '-m', 'wmm_control.weld_schedule', str(CONFIG)],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    bad = tmp_path / 'bad.yaml'
    bad.write_text('schedules:\n  default:\n    crater_fill_s: -2\n')
    r = subprocess.run([sys.executable, '-m', 'wmm_control.weld_schedule', str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert r.stderr.strip().count('\n') == 0 and 'crater_fill_s' in r.stderr and "schedule 'default'" in r.stderr


def test_the_procedure_process_efficiency_setpoints_and_windows():
    s = SCHEDULES['default']
    assert {'mig_mag': 0.8, 'tig': 0.6, 'saw': 1.0} == ws.THERMAL_EFFICIENCY    # EN 1011-1
    assert s.process == 'mig_mag' and s.thermal_efficiency == 0.8
    for q in ('current', 'voltage', 'travel_speed', 'heat_input'):
        lo, hi = s.window(q)
        assert lo < hi, q
    assert s.window('current')[0] <= s.current_setpoint <= s.window('current')[1]
    # the default operating point lies inside its heat-input window: 0.8 * 22 V * 160 A / 7.5 mm/s
    q = 0.8 * 22.0 * 160.0 / 0.0075 * 1e-6
    assert s.heat_input_min < q < s.heat_input_max


@pytest.mark.parametrize('text, key, words', [
    ('process: mag', 'process', 'not one of mig_mag, tig, saw'),
    ('process: 0.8', 'process', 'not one of'),
    ('voltage_min: 24.0', 'voltage_min', 'not below voltage_max'),
    ('current_setpoint: 200.0', 'current_setpoint', 'outside its window [145, 175] A'),
    ('heat_input_max: 0.1', 'heat_input_min', 'not below heat_input_max'),
])
def test_a_bad_procedure_is_one_line_naming_the_key(tmp_path, text, key, words):
    f = tmp_path / 's.yaml'
    f.write_text(f'schedules:\n  p:\n    {text}\n')
    with pytest.raises(ScheduleError) as e:
        ws.load_schedules(f)
    msg = str(e.value)
    assert "schedule 'p'" in msg and key in msg and words in msg and '\n' not in msg


def test_a_tig_schedule_loads_with_its_efficiency(tmp_path):
    f = tmp_path / 's.yaml'
    f.write_text('schedules:\n  root_pass:\n    process: tig\n    current_setpoint: 150.0\n')
    got = ws.load_schedules(f)['root_pass']
    assert got.process == 'tig' and got.thermal_efficiency == 0.6 and got.current_setpoint == 150.0
