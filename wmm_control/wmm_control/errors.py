"""Tracking errors of the torch (E_T, Eq. 18/48) and of the platform (E_mb, Eq. 32 corrected)."""
from __future__ import annotations

import math
from math import cos, pi, sin

from .kinematics import HALF_PI, arm_forward, arm_jacobian
from .params import Geometry

TWO_PI = 2.0 * pi


def wrap_angle(a: float) -> float:
    """a wrapped to (-pi, pi]."""
    w = math.remainder(a, TWO_PI)      # in [-pi, pi]
    return pi if w == -pi else w


def tracking_error(ref_pose, torch_pose):
    """Eq. 18: E_T = A(Phi_E) (P_R - P_E), torch frame (x along the torch heading, y to its left).

    e1 = cos(PhiE) dX + sin(PhiE) dY, e2 = -sin(PhiE) dX + cos(PhiE) dY, e3 = PhiR - PhiE in (-pi, pi].
    """
    XR, YR, PhiR = ref_pose
    XE, YE, PhiE = torch_pose
    dx = XR - XE
    dy = YR - YE
    c = cos(PhiE)
    s = sin(PhiE)
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(PhiR - PhiE))


def tracking_error_from_sensor(angle_rotary_1, displacement, roller_radius):
    """Eq. 48: e3 = angle(O1E, O1O3) - pi/2, e1 = -r_r sin e3, e2 = d_e + r_r cos e3.

    The roller centre O3 sits at E + d_e y_torch; the reference point R is its contact with the seam
    wall, the foot of the perpendicular from O3: R - E = (-r_r sin e3, d_e + r_r cos e3).
    """
    e3 = wrap_angle(angle_rotary_1 - HALF_PI)
    return (-roller_radius * sin(e3), displacement + roller_radius * cos(e3), e3)


def sensor_from_tracking_error(e2, e3, roller_radius):
    """Inverse of Eq. 48: (angle_rotary_1, displacement) = (e3 + pi/2, e2 - r_r cos e3).

    e1 is not an input: the sensor geometry implies e1 = -r_r sin e3.
    """
    return (e3 + HALF_PI, e2 - roller_radius * cos(e3))


def platform_error(theta, g: Geometry):
    """Eq. 32 with the ERRATA: E_mb = (xE, yE - D, th1 + th2 + th3 - pi/2), platform frame.

    Eq. 32 rotates (P_E - P_M) into the platform frame, and M = P + (0, D) there, so E_mb is the torch
    pose in the platform frame minus the good-posture pose (0, D, 0): zero exactly at GOOD_POSTURE.
    (For unequal links M is the good-posture tip (x_M, D): e4 = xE - x_M; x_M = 0 for L1 = L2.)
    """
    xE, yE, phi = arm_forward(theta, g)
    return (xE - g.x_M, yE - g.D, phi)


def platform_error_rates(theta, theta_dot, g: Geometry):
    """(e4', e5', e6') = J(theta) theta' (Eq. 15; replaces the unicycle-torch Eq. 33)."""
    J = arm_jacobian(theta, g)
    a, b, c = theta_dot
    return (J[0][0] * a + J[0][1] * b + J[0][2] * c,
            J[1][0] * a + J[1][1] * b + J[1][2] * c,
            a + b + c)


__all__ = ['wrap_angle', 'tracking_error', 'tracking_error_from_sensor', 'sensor_from_tracking_error',
           'platform_error', 'platform_error_rates']
