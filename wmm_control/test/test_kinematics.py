"""kinematics.py against finite differences and closed forms."""
import math
import random

import pytest

from wmm_control.kinematics import (arm_forward, arm_jacobian, body_velocity, torch_world_pose,
                                    torch_world_velocity, unicycle_rates, wheel_speeds)
from wmm_control.params import GOOD_POSTURE, Geometry

G = Geometry()
G2 = Geometry(L1=0.25, L2=0.18, L3=0.12, b=0.11, r=0.03)


def _rand_theta(rng):
    return tuple(rng.uniform(-math.pi, math.pi) for _ in range(3))


def test_good_posture_forward():
    xE, yE, phi = arm_forward(GOOD_POSTURE, G)
    assert xE == pytest.approx(0.0, abs=1e-15)
    assert yE == pytest.approx(G.D, abs=1e-15)
    assert phi == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize('g', [G, G2])
def test_jacobian_matches_finite_differences(g):
    rng = random.Random(1)
    h = 1e-6
    for _ in range(200):
        th = _rand_theta(rng)
        J = arm_jacobian(th, g)
        for j in range(3):
            tp = list(th); tp[j] += h
            tm = list(th); tm[j] -= h
            fp, fm = arm_forward(tp, g), arm_forward(tm, g)
            for i in range(3):
                assert J[i][j] == pytest.approx((fp[i] - fm[i]) / (2 * h), abs=1e-8)


def test_jacobian_determinant_is_L1_L2_sin_th2():
    rng = random.Random(2)
    for _ in range(50):
        th = _rand_theta(rng)
        J = arm_jacobian(th, G2)
        det = (J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1])
               - J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0])
               + J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]))
        assert det == pytest.approx(G2.L1 * G2.L2 * math.sin(th[1]), abs=1e-12)


@pytest.mark.parametrize('g', [G, G2])
def test_torch_world_velocity_matches_finite_differences(g):
    """Eq. 17 vs d/dt of torch_world_pose along a unicycle platform + moving joints."""
    rng = random.Random(3)
    h = 1e-6
    for _ in range(200):
        pose = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
        v, w = rng.uniform(-0.5, 0.5), rng.uniform(-1, 1)
        th = _rand_theta(rng)
        thd = tuple(rng.uniform(-1, 1) for _ in range(3))

        def at(t):
            # exact platform motion with constant (v, w) (arc), joints linear in t
            phi = pose[2] + w * t
            if abs(w) > 1e-12:
                X = pose[0] + v / w * (math.sin(phi) - math.sin(pose[2]))
                Y = pose[1] - v / w * (math.cos(phi) - math.cos(pose[2]))
            else:
                X = pose[0] + v * t * math.cos(phi)
                Y = pose[1] + v * t * math.sin(phi)
            return torch_world_pose((X, Y, phi), [a + b * t for a, b in zip(th, thd)], g)

        fd = [(p - m) / (2 * h) for p, m in zip(at(h), at(-h))]
        an = torch_world_velocity(pose, v, w, th, thd, g)
        for a, b in zip(an, fd):
            assert a == pytest.approx(b, abs=1e-7)


def test_torch_world_pose_rotation():
    th = GOOD_POSTURE
    X, Y, Phi = torch_world_pose((1.0, 2.0, math.pi / 2), th, G)
    # torch at (0, D) in the platform frame; platform heading +Y: torch D to the left = -X
    assert (X, Y, Phi) == pytest.approx((1.0 - G.D, 2.0, math.pi / 2), abs=1e-12)


def test_unicycle_and_wheels():
    assert unicycle_rates(math.pi / 3, 2.0, 0.5) == pytest.approx((1.0, math.sqrt(3), 0.5))
    rng = random.Random(4)
    for _ in range(50):
        v, w = rng.uniform(-1, 1), rng.uniform(-2, 2)
        wr, wl = wheel_speeds(v, w, G)
        assert wr == pytest.approx((v + G.b * w) / G.r) and wl == pytest.approx((v - G.b * w) / G.r)
        assert body_velocity(wr, wl, G) == pytest.approx((v, w), abs=1e-12)
    # pure rotation: wheels opposite; right wheel forward turns left (w > 0)
    wr, wl = wheel_speeds(0.0, 1.0, G)
    assert wr > 0 > wl and wr == pytest.approx(-wl)
