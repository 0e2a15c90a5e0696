"""Kinematic controller of the 3-link arm (paper Eq. 20-26, solved exactly as in the ERRATA).

Exact error kinematics of the torch (holonomic arm, so the torch may slide sideways; Eq. 21 is the
unicycle special case), with (u1, u2) the torch velocity in the torch frame and w_E its angular rate:

    e1' =  w_E e2 + v_R cos e3 - u1
    e2' = -w_E e1 + v_R sin e3 - u2
    e3' =  w_R - w_E

Eq. 24 (E_T' = -K E_T) holds exactly for

    w_Ed = w_R + k3 e3,  u1 = v_R cos e3 + k1 e1 + w_Ed e2,  u2 = v_R sin e3 + k2 e2 - w_Ed e1.

Rotated into the platform frame (torch heading phi = th1 + th2 + th3 - pi/2 there) and minus the
platform's own motion at E (Eq. 17: v_P along x plus w_P x p_E), this is J(theta) theta' =
(vx - v_P + w_P yE, vy - w_P xE, w_Ed - w_P) (Eq. 26). The third row is solved exactly (the welding
angle has priority); the remaining 2x2 wrist-position system has det = L1 L2 sin th2 and is solved by
damped least squares when |sin th2| < singular_sin_theta2 (Nakamura-Hanafusa ramp, continuous at the
threshold). Rates above max_joint_rate scale the whole vector uniformly (the direction is kept).

w_R (the seam's angular rate) is not measured: Phi_R = Phi_E + e3, and Phi_E - Phi_E(0) is the
integral of w_E = w_P + th1' + th2' + th3' (the commands applied over the previous period), so
y = e3 + int w_E dt equals Phi_R up to a constant. A critically damped second-order tracker
(bandwidth 1/w_R_tau) differentiates y: zero lag for a constant-curvature seam, and ADC quantisation
of e3 is smoothed instead of being differenced per step. w_R_tau = 0 uses w_R_feedforward instead.
``step(..., w_R=...)`` overrides the estimate (tests inject the true value).
"""
from __future__ import annotations

from dataclasses import dataclass
from math import cos, isfinite, sin

from .params import PARAMETER_SPECS, ControlProfile, validate_profile

_V_R_RANGE = (PARAMETER_SPECS['v_R'].min, PARAMETER_SPECS['v_R'].max)


@dataclass(slots=True)
class ManipulatorCommand:
    """Output of one controller step (u_mp of Eq. 26)."""

    theta_dot: tuple          # (th1', th2', th3') [rad/s], after limits
    saturated: bool           # a rate exceeded max_joint_rate: uniformly scaled by `scale`
    near_singular: bool       # |sin th2| < singular_sin_theta2: damped least squares used
    w_R_hat: float            # seam angular rate used [rad/s] (estimate, feed-forward or injected)
    w_Ed: float               # desired torch angular rate w_R + k3 e3 [rad/s]
    v_torch: tuple            # desired torch velocity (u1, u2) in the torch frame [m/s]
    scale: float              # uniform scaling applied (1.0: none)
    sin_theta2: float


class ManipulatorController:
    """Stateful (w_R estimator only) kinematic controller. ``step`` costs a few microseconds."""

    def __init__(self, profile: ControlProfile):
        validate_profile(profile)
        self.profile = profile
        g = profile.geometry
        m = profile.manipulator
        lim = profile.limits
        self._L = (g.L1, g.L2, g.L3)
        self._k = (m.k1, m.k2, m.k3)
        self._v_R = profile.v_R
        self._tau = m.w_R_tau
        self._w_ff = m.w_R_feedforward
        self._max_rate = lim.max_joint_rate
        self._thr = lim.singular_sin_theta2
        self._lam2 = lim.dls_damping ** 2
        self._w_max = lim.max_seam_rate
        self.reset()

    @property
    def v_R(self) -> float:
        """The reference speed along the seam used by :meth:`step` [m/s]."""
        return self._v_R

    def set_reference_speed(self, v_R: float) -> None:
        """Use ``v_R`` [m/s] from now on (the weld cycle's ramped CycleCommand.v_r); v_R < 0: the
        reference backs up along the seam (arc_recovery; Eq. 21-26 hold for either sign). ValueError if
        it is not finite or |v_R| is above the v_R parameter's range."""
        hi = _V_R_RANGE[1]
        if not (isinstance(v_R, (int, float)) and isfinite(v_R) and -hi <= v_R <= hi):
            raise ValueError(f'reference speed v_R = {v_R!r} outside [{-hi:g}, {hi:g}] m/s')
        self._v_R = float(v_R)

    def reset(self) -> None:
        """Forget the seam-rate estimate and the last command (e.g. after a safe stop)."""
        self._y_hat = 0.0          # tracker state: Phi_R (relative)
        self._w_hat = self._w_ff   # tracker state: w_R
        self._heading = 0.0        # int w_E dt since reset
        self._last_sum = 0.0       # th1' + th2' + th3' of the last command
        self._started = False

    def set_applied(self, theta_dot) -> None:
        """The joint rates really applied over the coming period when they differ from the last
        command (e.g. zeros during a safe stop): keeps the w_R estimate's heading integral right."""
        self._last_sum = float(theta_dot[0] + theta_dot[1] + theta_dot[2])

    @property
    def w_R_hat(self) -> float:
        return self._w_hat

    def _estimate_w_R(self, e3: float, w_P: float, dt: float) -> float:
        if self._tau <= 0.0:
            return self._w_ff
        if not self._started or dt > 1.0:
            # (re)start: the reference heading is known now, its rate only after some samples
            self._heading = 0.0
            self._y_hat = e3
            self._w_hat = self._w_ff
            self._started = True
            return self._w_hat
        self._heading += (w_P + self._last_sum) * dt
        y = e3 + self._heading
        wn = 1.0 / self._tau
        if wn * dt > 0.5:              # keep the explicit discretisation well inside its stability
            wn = 0.5 / dt
        err = y - self._y_hat
        self._y_hat += (self._w_hat + 2.0 * wn * err) * dt
        w = self._w_hat + wn * wn * err * dt
        lim = self._w_max
        self._w_hat = lim if w > lim else (-lim if w < -lim else w)
        return self._w_hat

    def step(self, e, theta, v_P: float, w_P: float, dt: float, w_R: float | None = None
             ) -> ManipulatorCommand:
        """One control step: E_T = e = (e1, e2, e3), joint angles theta, platform motion (v_P, w_P)."""
        try:
            e1, e2, e3 = e
            t1, t2, t3 = theta
            ok = isfinite(e1 + e2 + e3 + t1 + t2 + t3 + v_P + w_P + dt) and dt > 0.0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f'non-finite or invalid input (want e, theta: 3 finite numbers each; '
                             f'finite v_P, w_P; dt > 0): e={e!r}, theta={theta!r}, v_P={v_P!r}, '
                             f'w_P={w_P!r}, dt={dt!r}')
        if w_R is None:
            w_R = self._estimate_w_R(e3, w_P, dt)
        elif not isfinite(w_R):
            raise ValueError(f'non-finite w_R={w_R}')
        k1, k2, k3 = self._k
        L1, L2, L3 = self._L
        v_R = self._v_R

        # desired torch motion in the torch frame (Eq. 24 solved exactly)
        w_Ed = w_R + k3 * e3
        c3 = cos(e3)
        s3 = sin(e3)
        u1 = v_R * c3 + k1 * e1 + w_Ed * e2
        u2 = v_R * s3 + k2 * e2 - w_Ed * e1

        # arm geometry
        a12 = t1 + t2
        a123 = a12 + t3
        c1 = L1 * cos(t1)
        s1 = L1 * sin(t1)
        c12 = L2 * cos(a12)
        s12 = L2 * sin(a12)
        ch = cos(a123)
        sh = sin(a123)                     # phi = a123 - pi/2: cos phi = sh, sin phi = -ch
        c123 = L3 * ch
        s123 = L3 * sh
        xE = c1 + c12 + c123
        yE = s1 + s12 + s123

        # platform-frame torch velocity minus the platform's own motion at E (Eq. 17, 26)
        bx = sh * u1 + ch * u2 - v_P + w_P * yE
        by = -ch * u1 + sh * u2 - w_P * xE
        om = w_Ed - w_P

        # wrist-point system: th3' = om - th1' - th2'
        px = bx + s123 * om
        py = by - c123 * om
        a11 = -(s1 + s12)
        a12_ = -s12
        a21 = c1 + c12
        a22 = c12
        sin2 = sin(t2)
        near = abs(sin2) < self._thr
        if not near:
            det = L1 * L2 * sin2            # = a11 a22 - a12 a21
            d1 = (a22 * px - a12_ * py) / det
            d2 = (a11 * py - a21 * px) / det
        else:
            q = sin2 / self._thr
            lam2 = self._lam2 * (1.0 - q * q)
            m11 = a11 * a11 + a12_ * a12_ + lam2
            m12 = a11 * a21 + a12_ * a22
            m22 = a21 * a21 + a22 * a22 + lam2
            mdet = m11 * m22 - m12 * m12    # >= lam2 (lam2 + |A|^2) > 0 except exactly at the threshold
            if mdet <= 1e-300:
                d1 = d2 = 0.0
            else:
                y1 = (m22 * px - m12 * py) / mdet
                y2 = (m11 * py - m12 * px) / mdet
                d1 = a11 * y1 + a21 * y2
                d2 = a12_ * y1 + a22 * y2
        d3 = om - d1 - d2

        # uniform scaling to the joint-rate limit
        m = max(abs(d1), abs(d2), abs(d3))
        scale = 1.0
        sat = m > self._max_rate
        if sat:
            scale = self._max_rate / m
            d1 *= scale
            d2 *= scale
            d3 *= scale
        self._last_sum = d1 + d2 + d3
        return ManipulatorCommand((d1, d2, d3), sat, near, w_R, w_Ed, (u1, u2), scale, sin2)
