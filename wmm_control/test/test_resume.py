"""ResumeRamp (wmm_control.resume): a resume after a stop starts at rest, with bounded rate,
acceleration and jerk, and reaches the control law's command after ramp_s; no ramp at a run's start."""
import math

import pytest

from wmm_control.resume import MAX_D2S, MAX_D3S, MAX_DS, ResumeRamp, ramp_bounds, smootherstep


def test_smootherstep_shape_and_derivative_maxima():
    assert smootherstep(0.0) == 0.0 and smootherstep(1.0) == 1.0 and smootherstep(0.5) == pytest.approx(0.5)
    assert smootherstep(-1.0) == 0.0 and smootherstep(2.0) == 1.0
    h = 1e-4
    xs = [i / 2000 for i in range(1, 2000)]
    d1 = max((smootherstep(x + h) - smootherstep(x - h)) / (2 * h) for x in xs)
    d2 = max(abs(smootherstep(x + h) - 2 * smootherstep(x) + smootherstep(x - h)) / h ** 2 for x in xs)
    assert d1 == pytest.approx(MAX_DS, rel=1e-3) and d2 == pytest.approx(MAX_D2S, rel=1e-2)
    assert MAX_D3S == 60.0


def test_no_ramp_before_the_first_stop():
    r = ResumeRamp(0.5)
    assert not r.active and r.apply((0.7, -0.2), 0.01) == (0.7, -0.2)


def test_resume_starts_at_rest_and_reaches_the_command_after_ramp_s():
    dt, T = 0.01, 0.5
    r = ResumeRamp(T)
    r.stop()
    out = [r.apply((0.71, -0.3, 0.1), dt) for _ in range(80)]
    assert out[0] == (0.0, 0.0, 0.0)                    # no step on resume: the first command is rest
    k_full = next(i for i, u in enumerate(out) if u == (0.71, -0.3, 0.1))
    assert k_full == round(T / dt) and not r.active
    # the direction of the vector is kept (a saturated vector stays inside its limits)
    for u in out[1:k_full]:
        assert u[1] / u[0] == pytest.approx(-0.3 / 0.71)


def test_issue14_kick_is_bounded_rate_acceleration_and_jerk():
    """The e2 = 5 cm case: the law asks 0.71 rad/s at once; the ramp gives at most the bound per step."""
    dt, T, U = 0.01, 0.5, 0.71
    r = ResumeRamp(T)
    r.stop()
    u = [r.apply((U,), dt)[0] for _ in range(70)]
    rate_bound, acc_bound = ramp_bounds(T, U)
    d1 = [(b - a) / dt for a, b in zip(u, u[1:])]
    d2 = [(b - a) / dt for a, b in zip(d1, d1[1:])]
    d3 = [(b - a) / dt for a, b in zip(d2, d2[1:])]
    assert max(abs(x) for x in d1) <= rate_bound * (1 + 1e-9)
    assert max(abs(x) for x in d2) <= acc_bound * 1.01
    assert max(abs(x) for x in d3) <= MAX_D3S * U / T ** 3 * 1.01
    assert max(abs(b - a) for a, b in zip(u, u[1:])) < 0.05 * U   # far from a 0 -> 0.71 step


def test_a_stop_during_the_ramp_starts_it_again_from_rest():
    r = ResumeRamp(0.2)
    r.stop()
    for _ in range(5):
        r.scale(0.01)
    r.stop()
    assert r.scale(0.01) == 0.0


def test_reset_cancels_the_ramp_and_bad_time_is_refused():
    r = ResumeRamp(0.2)
    r.stop()
    r.reset()
    assert r.scale(0.01) == 1.0
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError):
            ResumeRamp(bad)
