"""errors.py: Eq. 18 geometry, Eq. 48 round trips, Eq. 32 zero at the good posture, rates = J th'."""
import math
import random

import pytest

from wmm_control.errors import (platform_error, platform_error_rates, sensor_from_tracking_error,
                                tracking_error, tracking_error_from_sensor, wrap_angle)
from wmm_control.kinematics import arm_forward
from wmm_control.params import GOOD_POSTURE, Geometry

G = Geometry()


def test_wrap_angle_interval():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-7.0) == pytest.approx(-7.0 + 2 * math.pi)
    rng = random.Random(0)
    for _ in range(1000):
        a = rng.uniform(-50, 50)
        w = wrap_angle(a)
        assert -math.pi < w <= math.pi
        assert math.remainder(a - w, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_tracking_error_in_torch_frame():
    # torch at origin heading +Y; reference 1 m ahead (+Y) and 0.5 m to the left (-X), angle +0.1
    e = tracking_error((-0.5, 1.0, math.pi / 2 + 0.1), (0.0, 0.0, math.pi / 2))
    assert e == pytest.approx((1.0, 0.5, 0.1), abs=1e-12)
    # e3 wrapped across +-pi
    e = tracking_error((0, 0, math.pi - 0.1), (0, 0, -math.pi + 0.1))
    assert e[2] == pytest.approx(-0.2)


def test_tracking_error_is_invariant_to_world_motion():
    rng = random.Random(1)
    for _ in range(100):
        R = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        E = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        a, tx, ty = rng.uniform(-3, 3), rng.uniform(-1, 1), rng.uniform(-1, 1)

        def move(p):
            c, s = math.cos(a), math.sin(a)
            return (c * p[0] - s * p[1] + tx, s * p[0] + c * p[1] + ty, p[2] + a)

        assert tracking_error(move(R), move(E)) == pytest.approx(tracking_error(R, E), abs=1e-12)


def test_eq48_roundtrip_and_geometry():
    rng = random.Random(2)
    for _ in range(500):
        rr = rng.uniform(0.005, 0.03)
        e3 = rng.uniform(-1.2, 1.2)
        e2 = rng.uniform(-0.02, 0.04)
        ang, disp = sensor_from_tracking_error(e2, e3, rr)
        e1b, e2b, e3b = tracking_error_from_sensor(ang, disp, rr)
        assert e3b == pytest.approx(e3, abs=1e-14)
        assert e2b == pytest.approx(e2, abs=1e-14)
        assert e1b == pytest.approx(-rr * math.sin(e3), abs=1e-15)
        # and the other way round
        assert sensor_from_tracking_error(e2b, e3b, rr) == pytest.approx((ang, disp), abs=1e-14)
        # geometry: R is the foot of the perpendicular from O3 = E + d_e y_torch onto the seam line
        # through R with direction e3 (torch frame): |R - O3| = r_r and (R - O3) is normal to it
        dx, dy = e1b - 0.0, e2b - disp
        assert math.hypot(dx, dy) == pytest.approx(rr)
        assert dx * math.cos(e3) + dy * math.sin(e3) == pytest.approx(0.0, abs=1e-15)


def test_table2_initial_condition_fixes_roller_radius():
    e1, e3 = 0.004, math.radians(-15)
    rr = -e1 / math.sin(e3)
    assert rr == pytest.approx(0.01545, abs=1e-5)
    ang, disp = sensor_from_tracking_error(0.006, e3, rr)
    assert tracking_error_from_sensor(ang, disp, rr) == pytest.approx((0.004, 0.006, e3), abs=1e-12)


def test_platform_error_zero_at_good_posture():
    e = platform_error(GOOD_POSTURE, G)
    assert e == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)
    assert all(abs(x) < 1e-15 for x in e)
    g = Geometry(L1=0.3, L2=0.25, L3=0.1)
    assert all(abs(x) < 1e-15 for x in platform_error(GOOD_POSTURE, g))


def test_platform_error_matches_eq32_world_form():
    """Eq. 32: rotate (P_E - P_M) into the platform frame, M = (XP - D sinPhi, YP + D cosPhi, PhiP)."""
    from wmm_control.kinematics import torch_world_pose
    rng = random.Random(3)
    for _ in range(100):
        P = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        th = tuple(x + rng.uniform(-0.3, 0.3) for x in GOOD_POSTURE)
        XE, YE, PhiE = torch_world_pose(P, th, G)
        XM, YM = P[0] - G.D * math.sin(P[2]), P[1] + G.D * math.cos(P[2])
        c, s = math.cos(P[2]), math.sin(P[2])
        e4 = c * (XE - XM) + s * (YE - YM)
        e5 = -s * (XE - XM) + c * (YE - YM)
        e6 = PhiE - P[2]
        assert platform_error(th, G) == pytest.approx((e4, e5, e6), abs=1e-12)


def test_platform_error_rates_finite_differences():
    rng = random.Random(4)
    h = 1e-6
    for _ in range(100):
        th = tuple(rng.uniform(-3, 3) for _ in range(3))
        thd = tuple(rng.uniform(-1, 1) for _ in range(3))
        p = platform_error([a + h * b for a, b in zip(th, thd)], G)
        m = platform_error([a - h * b for a, b in zip(th, thd)], G)
        fd = [(x - y) / (2 * h) for x, y in zip(p, m)]
        assert platform_error_rates(th, thd, G) == pytest.approx(fd, abs=1e-8)
    assert arm_forward(GOOD_POSTURE, G)[1] == pytest.approx(G.D)
