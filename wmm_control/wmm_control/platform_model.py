"""Platform dynamics in wheel space (paper Eq. 10-13 with the ERRATA): one model for control and sim.

State eta = (w_rw, w_lw) (wheel speeds). Eq. 10's closed forms are the wheel-space matrices:

    M-bar eta' + V-bar(w_P) eta + F_d = tau,        F_d = M-bar N^-1 f        (Eq. 10-12)

with N^-1 = [[1/r, b/r], [1/r, -b/r]] the Eq. 7 map (v, w) -> (w_rw, w_lw) (named N^-1 as in the
ERRATA) and f a disturbance in (v', w') acceleration space: the body accelerations are reduced by f.
Computed torque (Eq. 13): tau = M-bar N^-1 acc + V-bar eta gives (v', w') = acc - f.

Derivation (doc/derivation.md): with M_z = diag(m, I), the (v, w) dynamics m v' - m_c d w^2 = F,
I w' + m_c d w v = T map to wheel space by M-bar = N^-T M_z N^-1 + I_w 1, V-bar = N^-T V_z N^-1,
which reproduces the printed closed forms.
"""
from __future__ import annotations

from .params import Geometry, Inertia


def _m_I(g: Geometry, inertia: Inertia):
    m = inertia.m_c + 2.0 * inertia.m_w
    I = inertia.m_c * g.d ** 2 + 2.0 * inertia.m_w * g.b ** 2 + inertia.I_c + 2.0 * inertia.I_m
    return m, I


def mass_matrix(g: Geometry, inertia: Inertia):
    """M-bar of Eq. 10 (wheel space): [[a, c], [c, a]], a = r^2/(4b^2)(m b^2 + I) + I_w,
    c = r^2/(4b^2)(m b^2 - I), m = m_c + 2 m_w, I = m_c d^2 + 2 m_w b^2 + I_c + 2 I_m."""
    m, I = _m_I(g, inertia)
    k = g.r ** 2 / (4.0 * g.b ** 2)
    a = k * (m * g.b ** 2 + I) + inertia.I_w
    c = k * (m * g.b ** 2 - I)
    return ((a, c), (c, a))


def coriolis_matrix(g: Geometry, inertia: Inertia, w_P: float):
    """V-bar of Eq. 10: [[0, q], [-q, 0]], q = r^2/(2b) m_c d Phi', Phi' = w_P."""
    q = g.r ** 2 / (2.0 * g.b) * inertia.m_c * g.d * w_P
    return ((0.0, q), (-q, 0.0))


def _w_of_eta(eta, g: Geometry):
    return 0.5 * g.r * (eta[0] - eta[1]) / g.b


def wheel_accelerations(tau, eta, g: Geometry, inertia: Inertia, f=(0.0, 0.0)):
    """Forward dynamics: eta' = M-bar^-1 (tau - V-bar eta) - N^-1 f (Eq. 11-12)."""
    (a, c), _ = mass_matrix(g, inertia)
    q = g.r ** 2 / (2.0 * g.b) * inertia.m_c * g.d * _w_of_eta(eta, g)
    r0 = tau[0] - q * eta[1]
    r1 = tau[1] + q * eta[0]
    det = a * a - c * c
    acc_r = (a * r0 - c * r1) / det
    acc_l = (a * r1 - c * r0) / det
    fv, fw = f
    return (acc_r - (fv + g.b * fw) / g.r, acc_l - (fv - g.b * fw) / g.r)


def computed_torque(acc_vw, eta, g: Geometry, inertia: Inertia):
    """Eq. 13 via N^-1: tau = M-bar N^-1 acc + V-bar eta, acc = (v', w') wanted."""
    (a, c), _ = mass_matrix(g, inertia)
    dv, dw = acc_vw
    er = (dv + g.b * dw) / g.r
    el = (dv - g.b * dw) / g.r
    q = g.r ** 2 / (2.0 * g.b) * inertia.m_c * g.d * _w_of_eta(eta, g)
    return (a * er + c * el + q * eta[1], c * er + a * el - q * eta[0])


def body_dynamics(g: Geometry, inertia: Inertia):
    """(v, w)-space equivalents: (M_z_eff, coupling) for documentation/tests: N^T M-bar N."""
    (a, c), _ = mass_matrix(g, inertia)
    # N^-1 columns: d eta / d v = (1/r, 1/r), d eta / d w = (b/r, -b/r)
    m_eff = (a + c) * 2.0 / g.r ** 2
    I_eff = (a - c) * 2.0 * g.b ** 2 / g.r ** 2
    return m_eff, I_eff
