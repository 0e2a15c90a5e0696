"""Joint soft limits (wmm_control.joint_limits, issue 14 finding 9): the controllers knew none (only
|th| <= 2 pi), so a limit was met only after the driver had stopped publishing past it. Toward a limit
the rate is cut so the held command cannot cross lim - margin within one period; away is always free."""
import math

import pytest

from wmm_control import params
from wmm_control.joint_limits import limit_rates, soft_limits


LO, HI = (-1.0, 0.0, -2.0), (1.0, 2.0, 0.5)


def test_free_inside_the_limits():
    rates, blocked = limit_rates((0.0, 1.0, -0.5), (0.5, -0.5, 0.2), LO, HI, 0.01)
    assert rates == (0.5, -0.5, 0.2) and blocked == ()


def test_toward_a_limit_is_cut_so_one_period_cannot_cross_it():
    dt = 0.01
    th = (0.999, 1.0, -0.5)                   # joint 1 1 mrad below its upper soft limit
    rates, blocked = limit_rates(th, (1.0, 0.0, 0.0), LO, HI, dt)
    assert blocked == (0,)
    assert th[0] + rates[0] * dt <= HI[0] + 1e-12
    assert rates[0] == pytest.approx(0.1)


def test_at_or_past_a_limit_toward_is_zero_and_away_is_allowed():
    for th1 in (1.0, 1.05):
        rates, blocked = limit_rates((th1, 1.0, -0.5), (0.3, 0.1, 0.1), LO, HI, 0.01)
        assert rates[0] == 0.0 and blocked == (0,) and rates[1:] == (0.1, 0.1)
        rates, blocked = limit_rates((th1, 1.0, -0.5), (-0.3, 0.1, 0.1), LO, HI, 0.01)
        assert rates == (-0.3, 0.1, 0.1) and blocked == ()
    rates, blocked = limit_rates((0.0, -0.01, -0.5), (0.0, -0.2, 0.0), LO, HI, 0.01)
    assert rates[1] == 0.0 and blocked == (1,)


def test_soft_limits_come_from_the_profile_with_the_margin():
    p = params.load_profile('production')
    lo, hi = soft_limits(p)
    s = p.safety
    assert lo == (s.joint_1_min + s.joint_limit_margin, s.joint_2_min + s.joint_limit_margin,
                  s.joint_3_min + s.joint_limit_margin)
    assert hi[1] == s.joint_2_max - s.joint_limit_margin
    g = params.GOOD_POSTURE
    assert all(a < x < b for a, x, b in zip(lo, g, hi))        # the good posture is well inside


def test_limits_crossed_or_margin_too_wide_are_refused():
    base = params.load_profile('production')
    with pytest.raises(ValueError, match='joint_1'):
        params.profile_from_parameters({'safety.joint_1_min': 1.0, 'safety.joint_1_max': 0.5}, base)
    with pytest.raises(ValueError, match='margin'):
        params.profile_from_parameters({'safety.joint_limit_margin': 3.0}, base)


def test_non_finite_rates_pass_through_for_the_callers_check():
    rates, _ = limit_rates((0.0, 1.0, 0.0), (math.nan, 0.0, 0.0), LO, HI, 0.01)
    assert math.isnan(rates[0])
