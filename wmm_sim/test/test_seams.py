"""Seam library: arc-length parameterisation, tangent/curvature consistency, projection."""
import math

import numpy as np
import pytest

from wmm_sim.seams import SEAMS, Seam, make_seam

NAMES = sorted(SEAMS)


@pytest.mark.parametrize('name', NAMES)
def test_parameter_is_arc_length_and_tangent_is_unit(name):
    seam = make_seam(name)
    s = np.linspace(0.0, seam.length, 2001)
    pts = np.array([seam.position(v) for v in s])
    # chord lengths of a fine subdivision sum to the arc length
    chord = np.sum(np.hypot(*np.diff(pts, axis=0).T))
    assert chord == pytest.approx(s[-1] - s[0], rel=1e-6)
    # d(position)/ds is the unit tangent (cos theta, sin theta)
    h = 1e-5
    for v in np.linspace(0.01, seam.length - 0.01, 37):
        (x0, y0), (x1, y1) = seam.position(v - h), seam.position(v + h)
        dx, dy = (x1 - x0) / (2 * h), (y1 - y0) / (2 * h)
        assert math.hypot(dx, dy) == pytest.approx(1.0, abs=1e-6)
        th = seam.tangent_angle(v)
        assert dx == pytest.approx(math.cos(th), abs=1e-6)
        assert dy == pytest.approx(math.sin(th), abs=1e-6)


@pytest.mark.parametrize('name', NAMES)
def test_curvature_matches_finite_differences(name):
    seam = make_seam(name)
    h = 1e-4
    for v in np.linspace(0.02, seam.length - 0.02, 53):
        fd = (seam.tangent_angle(v + h) - seam.tangent_angle(v - h)) / (2 * h)
        assert seam.curvature(v) == pytest.approx(fd, abs=2e-3)
        # and the curvature of the position curve itself: |x' y'' - y' x''|
        p0, p1, p2 = seam.position(v - h), seam.position(v), seam.position(v + h)
        ddx = (p2[0] - 2 * p1[0] + p0[0]) / h ** 2
        ddy = (p2[1] - 2 * p1[1] + p0[1]) / h ** 2
        th = seam.tangent_angle(v)
        k_pos = -math.sin(th) * ddx + math.cos(th) * ddy     # x' y'' - y' x'' with unit speed
        assert k_pos == pytest.approx(seam.curvature(v), abs=5e-3)


def test_known_shapes():
    arc = make_seam('arc_0p5m')
    for v in np.linspace(0.0, arc.length, 17):        # a circle of radius 0.5 about (0, 0.5)
        x, y = arc.position(v)
        assert math.hypot(x, y - 0.5) == pytest.approx(0.5, abs=1e-9)
        assert arc.curvature(v) == pytest.approx(2.0)
        assert arc.tangent_angle(v) == pytest.approx(v / 0.5, abs=1e-9)
    sa = make_seam('straight_arc_1m')
    assert sa.curvature(0.1) == 0.0 and sa.position(0.1) == pytest.approx((0.1, 0.0), abs=1e-12)
    assert sa.curvature(0.5) == pytest.approx(1.0)
    sc = make_seam('s_curve')
    ks = sc.sample(n=4000)[:, 3]
    # sinusoid y = A sin(k x): max curvature A k^2
    assert ks.max() == pytest.approx(0.1 * math.pi ** 2, rel=1e-3)
    assert ks.min() == pytest.approx(-0.1 * math.pi ** 2, rel=1e-3)
    assert make_seam('long_spline').length > 7.5


@pytest.mark.parametrize('name', NAMES)
def test_platform_side_curvature_is_drivable(name):
    """The platform drives ~D = 0.48 m to the right of the seam: the seam's radius on that side
    (kappa < 0) must stay clearly above D."""
    ks = make_seam(name).sample(n=3000)[:, 3]
    assert ks.min() > -1.0 / 0.9


@pytest.mark.parametrize('name', NAMES)
def test_projection_recovers_foot_point_and_signed_distance(name):
    seam = make_seam(name)
    rng = np.random.default_rng(3)
    for v in rng.uniform(0.05, seam.length - 0.05, 25):
        p = seam.point(v)
        d = rng.uniform(-0.05, 0.05)                  # within the radius of curvature
        x, y = p.x - d * math.sin(p.theta), p.y + d * math.cos(p.theta)
        for guess in (None, v + 0.02):
            pr = seam.project(x, y, guess)
            assert pr.s == pytest.approx(v, abs=1e-8)
            assert pr.distance == pytest.approx(d, abs=1e-9)
    # the platform side is negative
    p = seam.point(0.2)
    assert seam.project(p.x + 0.01 * math.sin(p.theta), p.y - 0.01 * math.cos(p.theta)).distance < 0


def test_projection_beyond_the_ends_uses_straight_extensions():
    seam = make_seam('arc_0p5m')
    pr = seam.project(-0.2, 0.01)
    assert pr.s == pytest.approx(-0.2, abs=1e-9) and pr.distance == pytest.approx(0.01, abs=1e-9)


def test_reference_moves_at_v_R():
    seam = make_seam('straight_arc_1m')
    x0, y0, _ = seam.reference_at_time(0.0)
    x1, y1, phi = seam.reference_at_time(10.0)
    assert (x0, y0) == pytest.approx((seam.s_start, 0.0))
    assert x1 - x0 == pytest.approx(0.075, abs=1e-12) and phi == 0.0


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match='valid seams: arc_0p5m'):
        make_seam('spiral')
    seam = make_seam('s_curve')
    with pytest.raises(ValueError, match='finite'):
        seam.point(float('nan'))
    with pytest.raises(ValueError, match='non-finite'):
        seam.project(float('inf'), 0.0)
    with pytest.raises(ValueError, match='uniform'):
        Seam('x', np.array([0.0, 1.0, 3.0]), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
