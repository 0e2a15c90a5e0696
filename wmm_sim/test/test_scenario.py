"""Scenarios: validation with clear errors, initial conditions (Table 2 / Sec. 5.2 text)."""
import importlib
import math
import sys

if getattr(sys.modules.get('wmm_sim'), '__file__', None) is None:   # see test_seams.py
    sys.modules.pop('wmm_sim', None)
    importlib.import_module('wmm_sim')

import pytest  # noqa: E402

from wmm_control.params import GOOD_POSTURE  # noqa: E402
from wmm_sim.plant import Plant, PlantConfig  # noqa: E402
from wmm_sim.scenario import INITIAL_CONDITIONS, Scenario, initial_state, scenario_from_dict  # noqa: E402
from wmm_sim.seams import SEAMS, make_seam  # noqa: E402
from wmm_sim.sensors import touch_contact  # noqa: E402


def test_defaults():
    sc = Scenario()
    assert (sc.seam, sc.duration_s, sc.profile, sc.ic, sc.control_rate_hz, sc.sensors, sc.disturbance) == \
        ('straight_arc_1m', 60.0, 'production', 'table2', 100.0, 'quantised', 'none')
    assert Scenario(**sc.to_dict()) == sc
    assert scenario_from_dict(sc.to_dict()) == sc
    with pytest.raises(ValueError, match='valid fields: seam, duration_s'):
        scenario_from_dict({'seam': 'arc_0p5m', 'speed': 3})
    with pytest.raises(ValueError, match='mapping'):
        scenario_from_dict(['seam'])
    assert 'straight_arc_1m' in sc.name and 'table2' in sc.name


@pytest.mark.parametrize('ic, r_mm', [('table2', 15.45), ('text', 23.18)])
@pytest.mark.parametrize('seam', sorted(SEAMS))
def test_initial_state_realises_the_ic(seam, ic, r_mm):
    sc = Scenario(seam=seam, ic=ic)
    assert sc.roller_radius * 1e3 == pytest.approx(r_mm, abs=0.005)      # r_r = -e1 / sin e3
    st = initial_state(sc)
    assert st.theta == GOOD_POSTURE and (st.w_rw, st.w_lw) == (0.0, 0.0)
    p = Plant(PlantConfig(), st)
    assert p.platform_error() == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)   # e4 = e5 = e6 = 0
    c = touch_contact(make_seam(seam), p.torch_pose(), sc.roller_radius)
    assert c.in_contact
    assert (c.e1, c.e2, c.e3) == pytest.approx(INITIAL_CONDITIONS[ic], abs=1e-10)
    assert c.s == pytest.approx(make_seam(seam).s_start, abs=1e-9)


@pytest.mark.parametrize('field, value, message', [
    ('seam', 'zigzag', 'valid values: arc_0p5m, long_spline, s_curve, straight_arc_1m'),
    ('profile', 'fast', 'valid values: paper, production'),
    ('ic', 'table3', 'valid values: table2, text'),
    ('sensors', 'perfect', 'valid values: delayed, ideal, quantised'),
    ('disturbance', 'wind', 'valid values: bounded_random, constant, none, sinusoid'),
    ('servo', 'pid', 'valid values: ideal, lag'),
    ('duration_s', 0.0, r'duration_s = 0.0 must be a number in \[0.1, 3600\]'),
    ('duration_s', float('nan'), 'duration_s'),
    ('control_rate_hz', 10.0, r'\[50, 1000\]'),
    ('control_rate_hz', 300.0, 'must be an integer'),
    ('control_rate_hz', '100', 'control_rate_hz'),
    ('seed', -1, 'non-negative integer'),
    ('seed', 1.5, 'non-negative integer'),
    ('physics_rate_hz', 500.0, r'\[1000, 20000\]'),
    ('disturbance_amplitude', (0.1,), 'two finite numbers'),
])
def test_validation_names_the_field_and_the_valid_values(field, value, message):
    with pytest.raises(ValueError, match=message):
        Scenario(**{field: value})


def test_disturbance_spec_is_seeded():
    sc = Scenario(disturbance='bounded_random', seed=7, disturbance_amplitude=(0.001, 0.01))
    d = sc.disturbance_spec()
    assert (d.kind, d.seed, d.amplitude) == ('bounded_random', 7, (0.001, 0.01))
    assert math.isfinite(Scenario(ic='text').roller_radius)
