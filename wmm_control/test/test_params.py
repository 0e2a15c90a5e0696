"""params.py: profiles validate, bad values are refused with a message naming them, config YAMLs are
the generated ones, flat names round-trip."""
import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from wmm_control import params
from wmm_control.params import (GOOD_POSTURE, PARAMETER_SPECS, PROFILES, Geometry, load_profile,
                                profile_from_parameters, profile_to_parameters, validate_profile)

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_good_posture_D():
    assert GOOD_POSTURE == (math.pi / 4, math.pi / 2, -math.pi / 4)
    assert Geometry().D == pytest.approx(0.2 * (1 + math.sqrt(2)), abs=1e-15)
    assert Geometry().D == pytest.approx(0.48284, abs=1e-5)
    assert Geometry(L1=0.3, L2=0.2, L3=0.1).D == pytest.approx(0.3 * 0.5 ** 0.5 + 0.2 * 0.5 ** 0.5 + 0.1)


@pytest.mark.parametrize('name', sorted(PROFILES))
def test_profiles_validate_and_roundtrip(name):
    p = load_profile(name)
    assert p.name == name
    validate_profile(p)
    flat = profile_to_parameters(p)
    assert set(flat) == set(PARAMETER_SPECS)
    assert all(isinstance(v, float) for v in flat.values())
    assert profile_from_parameters(flat, p) == p
    # a full flat set applied on the other profile gives this one back (except the name)
    other = PROFILES[next(n for n in PROFILES if n != name)]
    assert profile_to_parameters(profile_from_parameters(flat, other)) == flat


def test_paper_profile_is_table1_in_mm_deg_reading():
    p = load_profile('paper')
    deg, mm = math.pi / 180, 1e-3
    assert (p.manipulator.k1, p.manipulator.k2, p.manipulator.k3) == (0.5, 0.7, 0.5)
    assert (p.platform.k4, p.platform.k6) == (2.0, 150.0)
    assert p.platform.k5 == pytest.approx(3 * deg / mm)
    assert p.platform.gamma1 == pytest.approx(30 * mm) and p.platform.gamma2 == pytest.approx(35 * deg)
    assert p.platform.Q1 == pytest.approx(5 * mm) and p.platform.Q2 == pytest.approx(8 * deg)
    assert p.platform.epsilon == pytest.approx(3 * deg)
    assert p.platform.delta1 == pytest.approx(0.1 * mm) and p.platform.delta2 == pytest.approx(0.1 * deg)
    g, i = p.geometry, p.inertia
    assert (g.L1, g.L2, g.L3, g.b, g.r, g.d) == (0.2, 0.2, 0.2, 0.105, 0.025, 0.01)
    assert (i.m_c, i.m_w, i.I_c, i.I_w, i.I_m) == (15.0, 0.2, 0.08, 8e-5, 4e-5)
    assert p.v_R == 0.0075


def test_unknown_profile_lists_valid_names():
    with pytest.raises(ValueError, match='paper.*production'):
        load_profile('fast')


@pytest.mark.parametrize('flat', ['manipulator.k1', 'platform.k6', 'limits.max_wheel_torque',
                                  'geometry.L1', 'v_R'])
def test_negative_value_refused_naming_it(flat):
    base = load_profile('production')
    with pytest.raises(ValueError) as ei:
        profile_from_parameters({flat: -1.0}, base)
    msg = str(ei.value)
    assert flat in msg and '-1.0' in msg and 'range' in msg


def test_validate_profile_names_bad_field():
    bad = dataclasses.replace(PROFILES['paper'],
                              platform=dataclasses.replace(PROFILES['paper'].platform, k4=-2.0))
    with pytest.raises(ValueError, match=r'platform\.k4 = -2\.0'):
        validate_profile(bad)
    nan = dataclasses.replace(PROFILES['paper'],
                              manipulator=dataclasses.replace(PROFILES['paper'].manipulator, k2=math.nan))
    with pytest.raises(ValueError, match=r'manipulator\.k2'):
        validate_profile(nan)


def test_unknown_and_non_numeric_refused():
    base = load_profile('paper')
    with pytest.raises(ValueError, match='unknown parameter'):
        profile_from_parameters({'manipulator.k9': 1.0}, base)
    with pytest.raises(ValueError, match='must be a number'):
        profile_from_parameters({'manipulator.k1': 'fast'}, base)
    with pytest.raises(ValueError, match='must be a number'):
        profile_from_parameters({'manipulator.k1': True}, base)
    assert profile_from_parameters({'manipulator.k1': 2}, base).manipulator.k1 == 2.0


def test_specs_have_metadata_and_defaults_in_range():
    for name, s in PARAMETER_SPECS.items():
        assert s.name == name and s.description and s.unit
        assert s.min < s.max
        assert s.min <= s.default_paper <= s.max and s.min <= s.default_production <= s.max
    for required in ('geometry.L1', 'manipulator.k1', 'platform.k6', 'limits.max_wheel_torque', 'v_R'):
        assert required in PARAMETER_SPECS


@pytest.mark.parametrize('name', sorted(PROFILES))
def test_config_yaml_equals_generated(name):
    committed = (CONFIG / f'{name}.yaml').read_text()
    assert committed == params.config_yaml(PROFILES[name]), \
        'regenerate: python -m wmm_control.params --write-config wmm_control/config'
    data = yaml.safe_load(committed)
    ros = data['/**']['ros__parameters']
    assert ros['profile'] == name
    flat = {'v_R': ros['v_R']}
    for group, fields in ros.items():
        if isinstance(fields, dict):
            flat.update({f'{group}.{k}': v for k, v in fields.items()})
    assert flat == profile_to_parameters(PROFILES[name])


def test_write_config_cli(tmp_path):
    assert params.main(['--write-config', str(tmp_path)]) == 0
    for name in PROFILES:
        assert (tmp_path / f'{name}.yaml').read_text() == params.config_yaml(PROFILES[name])
