"""Kinematics of the WMM (paper Eq. 2-7, 15-17), plain floats for the per-step paths.

Frames (doc/ARCHITECTURE.md): world X-Y; platform frame x along the heading Phi_P, y to the left,
origin at the axle centre P (the arm base). Joint angles th1..th3 are relative; the forward kinematics
uses their cumulative sums. All angles in rad, lengths in m.
"""
from __future__ import annotations

from math import cos, pi, sin

from .params import Geometry

HALF_PI = 0.5 * pi


def arm_forward(theta, g: Geometry):
    """Torch tip E in the platform frame (Eq. 15 integrated / Eq. 17's 1P_E).

    xE = L1 c1 + L2 c12 + L3 c123, yE = L1 s1 + L2 s12 + L3 s123,
    phi = th1 + th2 + th3 - pi/2 (torch heading relative to the platform heading).
    """
    t1, t2, t3 = theta
    a1 = t1
    a12 = t1 + t2
    a123 = a12 + t3
    xE = g.L1 * cos(a1) + g.L2 * cos(a12) + g.L3 * cos(a123)
    yE = g.L1 * sin(a1) + g.L2 * sin(a12) + g.L3 * sin(a123)
    return (xE, yE, a123 - HALF_PI)


def arm_jacobian(theta, g: Geometry):
    """Eq. 16 (with the erratum S123 = sin(th1+th2+th3)): d(xE, yE, phi)/d(th1, th2, th3).

    det J = L1 L2 sin th2: singular at th2 = 0 or pi.
    """
    t1, t2, t3 = theta
    a12 = t1 + t2
    a123 = a12 + t3
    s3 = g.L3 * sin(a123)
    c3 = g.L3 * cos(a123)
    s2 = g.L2 * sin(a12) + s3
    c2 = g.L2 * cos(a12) + c3
    s1 = g.L1 * sin(t1) + s2
    c1 = g.L1 * cos(t1) + c2
    return ((-s1, -s2, -s3), (c1, c2, c3), (1.0, 1.0, 1.0))


def torch_world_pose(platform_pose, theta, g: Geometry):
    """(XE, YE, PhiE) from the platform pose (XP, YP, PhiP) and the joint angles.

    PhiE = PhiP + th1 + th2 + th3 - pi/2 (Sec. 2.2); not wrapped (continuous in time).
    """
    XP, YP, PhiP = platform_pose
    xE, yE, phi = arm_forward(theta, g)
    c = cos(PhiP)
    s = sin(PhiP)
    return (XP + c * xE - s * yE, YP + s * xE + c * yE, PhiP + phi)


def torch_world_velocity(platform_pose, v, w, theta, theta_dot, g: Geometry):
    """Eq. 17 (erratum: L1 C12 -> L2 C12; kinematics): V_E = V_P + W_P x Rot pE + Rot J th'.

    Returns (XE', YE', PhiE') with PhiE' = w + th1' + th2' + th3'.
    """
    PhiP = platform_pose[2]
    xE, yE, _ = arm_forward(theta, g)
    J = arm_jacobian(theta, g)
    td1, td2, td3 = theta_dot
    # platform-frame velocity of E: own platform translation + rotation about P + arm motion
    vx = v - w * yE + J[0][0] * td1 + J[0][1] * td2 + J[0][2] * td3
    vy = w * xE + J[1][0] * td1 + J[1][1] * td2 + J[1][2] * td3
    c = cos(PhiP)
    s = sin(PhiP)
    return (c * vx - s * vy, s * vx + c * vy, w + td1 + td2 + td3)


def unicycle_rates(phi, v, w):
    """Eq. 2/6: (X', Y', Phi') = (v cos Phi, v sin Phi, w)."""
    return (v * cos(phi), v * sin(phi), w)


def wheel_speeds(v, w, g: Geometry):
    """Eq. 7: (w_rw, w_lw) = ((v + b w)/r, (v - b w)/r)."""
    return ((v + g.b * w) / g.r, (v - g.b * w) / g.r)


def body_velocity(w_rw, w_lw, g: Geometry):
    """Inverse of Eq. 7: v = r (w_rw + w_lw)/2, w = r (w_rw - w_lw)/(2 b)."""
    return (0.5 * g.r * (w_rw + w_lw), 0.5 * g.r * (w_rw - w_lw) / g.b)
