"""platform_model.py: Eq. 10 closed forms vs the (v, w) Lagrangian model, forward/inverse consistency."""
import math
import random

import pytest

from wmm_control.kinematics import body_velocity, wheel_speeds
from wmm_control.params import Geometry, Inertia
from wmm_control.platform_model import (body_dynamics, computed_torque, coriolis_matrix, mass_matrix,
                                        wheel_accelerations)

G = Geometry()
IN = Inertia()


def test_mass_matrix_table1_values():
    (a, c), (c2, a2) = mass_matrix(G, IN)
    m = 15.0 + 0.4
    I = 15.0 * 0.01 ** 2 + 2 * 0.2 * 0.105 ** 2 + 0.08 + 2 * 4e-5
    k = 0.025 ** 2 / (4 * 0.105 ** 2)
    assert a == a2 and c == c2
    assert a == pytest.approx(k * (m * 0.105 ** 2 + I) + 8e-5)
    assert c == pytest.approx(k * (m * 0.105 ** 2 - I))
    assert a * a - c * c > 0          # positive definite
    q = 0.025 ** 2 / 0.21 * 15 * 0.01 * 0.3
    V = coriolis_matrix(G, IN, 0.3)
    assert V[0] == pytest.approx((0.0, q)) and V[1] == pytest.approx((-q, 0.0))


def test_body_space_equivalent_is_lagrangian():
    """M-bar = N^-T diag(m, I) N^-1 + I_w: in (v, w) space m_eff = m + 2 I_w/r^2, I_eff = I + 2 I_w b^2/r^2,
    and the (v, w) equations m v' - m_c d w^2 = F, I w' + m_c d w v = T hold (with I_w added)."""
    m = IN.m_c + 2 * IN.m_w
    I = IN.m_c * G.d ** 2 + 2 * IN.m_w * G.b ** 2 + IN.I_c + 2 * IN.I_m
    m_eff, I_eff = body_dynamics(G, IN)
    assert m_eff == pytest.approx(m + 2 * IN.I_w / G.r ** 2)
    assert I_eff == pytest.approx(I + 2 * IN.I_w * G.b ** 2 / G.r ** 2)
    rng = random.Random(0)
    for _ in range(100):
        v, w = rng.uniform(-0.2, 0.2), rng.uniform(-1, 1)
        tau = (rng.uniform(-1, 1), rng.uniform(-1, 1))
        er, el = wheel_accelerations(tau, wheel_speeds(v, w, G), G, IN)
        dv, dw = body_velocity(er, el, G)
        F = (tau[0] + tau[1]) / G.r
        T = G.b * (tau[0] - tau[1]) / G.r
        assert m_eff * dv - IN.m_c * G.d * w * w == pytest.approx(F, rel=1e-9, abs=1e-12)
        assert I_eff * dw + IN.m_c * G.d * w * v == pytest.approx(T, rel=1e-9, abs=1e-12)


def test_computed_torque_inverts_forward_dynamics():
    rng = random.Random(1)
    for _ in range(200):
        eta = (rng.uniform(-5, 5), rng.uniform(-5, 5))
        acc = (rng.uniform(-0.5, 0.5), rng.uniform(-2, 2))
        tau = computed_torque(acc, eta, G, IN)
        got = body_velocity(*wheel_accelerations(tau, eta, G, IN), G)
        assert got == pytest.approx(acc, abs=1e-12)
        # a disturbance f in (v', w') space subtracts from the body accelerations (Eq. 11-14)
        f = (rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3))
        got = body_velocity(*wheel_accelerations(tau, eta, G, IN, f), G)
        assert got == pytest.approx((acc[0] - f[0], acc[1] - f[1]), abs=1e-12)


def test_coriolis_does_no_work():
    """eta^T V-bar eta = 0 (skew): the Coriolis term conserves kinetic energy."""
    rng = random.Random(2)
    for _ in range(50):
        eta = (rng.uniform(-5, 5), rng.uniform(-5, 5))
        w = body_velocity(*eta, G)[1]
        V = coriolis_matrix(G, IN, w)
        p = sum(eta[i] * V[i][j] * eta[j] for i in range(2) for j in range(2))
        assert p == pytest.approx(0.0, abs=1e-15)


def test_energy_balance_under_torque():
    """d/dt (eta^T M-bar eta / 2) = tau^T eta along the forward dynamics (RK4 over 1 s)."""
    (a, c), _ = mass_matrix(G, IN)

    def ke(e):
        return 0.5 * (a * e[0] ** 2 + 2 * c * e[0] * e[1] + a * e[1] ** 2)

    tau = (0.05, -0.02)
    eta = (1.0, 2.0)
    dt, work = 1e-3, 0.0
    k0 = ke(eta)
    for _ in range(1000):
        def fdyn(e):
            return wheel_accelerations(tau, e, G, IN)
        k1 = fdyn(eta)
        k2 = fdyn([x + 0.5 * dt * y for x, y in zip(eta, k1)])
        k3 = fdyn([x + 0.5 * dt * y for x, y in zip(eta, k2)])
        k4 = fdyn([x + dt * y for x, y in zip(eta, k3)])
        new = tuple(x + dt / 6 * (p + 2 * q + 2 * r + s) for x, p, q, r, s in zip(eta, k1, k2, k3, k4))
        work += dt * 0.5 * sum(t * (x + y) for t, x, y in zip(tau, eta, new))
        eta = new
    assert ke(eta) - k0 == pytest.approx(work, rel=1e-6)
    assert math.isfinite(ke(eta))
