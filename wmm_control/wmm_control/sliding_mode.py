"""Sliding-mode controller of the platform (paper Eq. 34-47 with the ERRATA) + computed torque (Eq. 13).

Platform-frame torch position p = (e4 + x_M, e5 + D), torch velocity in platform axes
(v_Ex, v_Ey) (the world velocity of E resolved in the platform frame), platform (v, w):

    e4' = w (e5 + D) + v_Ex - v,    e5' = -w (e4 + x_M) + v_Ey,    e6' = w_E - w   (= J theta')

(Eq. 33 corrected; e6' = w_R - e3' - w). Differentiating, with the torch velocity turning with the
torch (d/dt V_E = w_E x V_E, i.e. constant torch speed; the rest is the bounded disturbance):

    e4'' = (e5 + D) w' - v' + w e5' - e6' v_Ey,      e6'' = alpha_E - w'

(Eq. 40's row 1, with v_Ey = v_E sin e6). So the surfaces of Eq. 34 obey s' = G + B_s (v', w') with

    G  = [w e5' - e6' v_Ey + k4 e4',  alpha_E + k6 e6' + k5 psi e5'],   B_s = [[-1, D + e5], [0, -1]].

The corrected Eq. 39 inverts B_s (ERRATA): acc = B_s^-1 (-G - (Q + gamma) sat(s / delta)), with the
boundary layer of Eq. 46-47, and Eq. 13 turns acc into wheel torques through the wheel-space model.
The plant then gives s' = -(Q + gamma) sat(s/delta) - B_s f: robust to disturbances f (in (v', w'))
with |(B_s f)_i| <= gamma_i, i.e. |f_w| <= gamma2 and |f_v - (D + e5) f_w| <= gamma1.

E_mb' comes from the arm's joint-rate feedback (Fig. 8), which compensates the platform motion the
arm was last sent: with ``arm_feedback_lag`` = n, the motion (v, w) of n steps back. E_mb' = J th' is
the torch's velocity minus the platform's own motion at the torch, so the platform puts its current
motion in place of that old one (doc/derivation.md 6.5):

    e4' += (w - w_n)(e5 + D) - (v - v_n),   e5' += -(w - w_n)(e4 + x_M),   e6' += -(w - w_n)

Without it the law's k6 e6' ~ -k6 w_{k-n} is a velocity feedback n periods late; with the paper's
k6 = 150 at 100 Hz (k6 T = 1.5) that loop is unstable: a limit cycle of the platform at +-150 mm/s,
bounded only by the torque limit, that the arm hides from the torch until the travel has to stop.
The boundary layer is widened to what the sampling period can resolve (:func:`sampled_layer`).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from math import cos, isfinite, sin

from .kinematics import HALF_PI
from .params import ControlProfile, validate_profile
from .platform_model import mass_matrix


class Psi:
    """Eq. 35 bounding function with hysteresis: 0 -> 1 when |e6| <= eps, 1 -> 0 when |e6| >= 2 eps,
    unchanged for eps < |e6| < 2 eps. Starts at 0 (the paper: inactive until |e6| <= eps)."""

    __slots__ = ('epsilon', 'value', '_initial')

    def __init__(self, epsilon: float, initial: float = 0.0):
        if not (epsilon > 0.0 and isfinite(epsilon)):
            raise ValueError(f'epsilon must be > 0, got {epsilon!r}')
        if initial not in (0.0, 1.0):
            raise ValueError(f'psi initial value must be 0 or 1, got {initial!r}')
        self.epsilon = float(epsilon)
        self._initial = float(initial)
        self.value = float(initial)

    def update(self, e6: float) -> float:
        a = abs(e6)
        if a <= self.epsilon:
            self.value = 1.0
        elif a >= 2.0 * self.epsilon:
            self.value = 0.0
        return self.value

    __call__ = update

    def reset(self) -> None:
        self.value = self._initial


def sat(x: float, delta: float) -> float:
    """Eq. 47 corrected: sat(x / delta) = x / delta if |x| <= delta, else sgn(x)."""
    if x > delta:
        return 1.0
    if x < -delta:
        return -1.0
    return x / delta


def sampled_layer(delta: float, K: float, k: float, T: float) -> float:
    """The boundary layer a law sampled every T can resolve: max(delta, 2 K T / (2 - k T)).

    Inside the layer the channel's platform rate x (w for s2 through e6' = -w, v for s1 through e4')
    obeys x_{k+1} = (1 - (k + K / delta) T) x_k: stable only for (k + K / delta) T < 2. The paper's
    delta (0.1 mm/s, 0.1 deg/s) with Q + gamma gives K T / delta = 3.5 and 4.3 at 100 Hz: a period-2
    oscillation of the platform. The widened layer spends half of the margin 2 - k T left by the
    surface gain k (k4, k6); for k T >= 2 no layer helps (the law itself is unstable at that period)
    and delta is kept. At 1 kHz the paper's layer is wider than this bound and is used as it is."""
    kT = k * T
    if kT >= 2.0:
        return delta
    return max(delta, 2.0 * K * T / (2.0 - kT))


def surfaces(e4, e5, e6, e4_dot, e6_dot, psi, k4, k5, k6):
    """Eq. 34: s1 = e4' + k4 e4, s2 = e6' + k6 e6 + k5 psi(e6) e5."""
    return (e4_dot + k4 * e4, e6_dot + k6 * e6 + k5 * psi * e5)


@dataclass(slots=True)
class PlatformCommand:
    """Output of one platform-controller step."""

    tau_rw: float
    tau_lw: float
    e4: float
    e5: float
    e6: float
    e4_dot: float
    e5_dot: float
    e6_dot: float
    s1: float
    s2: float
    psi: float
    saturated: bool           # a wheel torque exceeded max_wheel_torque: both scaled by `scale`
    acc_cmd: tuple            # (v', w') commanded before the torque limit [m/s^2, rad/s^2]
    scale: float


class PlatformController:
    """Sliding-mode platform controller (Eq. 34, 39 corrected, 46) with computed torque (Eq. 13)."""

    def __init__(self, profile: ControlProfile):
        validate_profile(profile)
        self.profile = profile
        p = profile.platform
        self._g = profile.geometry
        self._inertia = profile.inertia
        self._D = self._g.D
        self._xM = self._g.x_M
        self._k = (p.k4, p.k5, p.k6)
        self._K = (p.Q1 + p.gamma1, p.Q2 + p.gamma2)
        self._delta = (p.delta1, p.delta2)
        self._tau_max = profile.limits.max_wheel_torque
        g = self._g
        self._L = (g.L1, g.L2, g.L3)
        self._b, self._r = g.b, g.r
        (self._Ma, self._Mc), _ = mass_matrix(g, self._inertia)
        self._qk = g.r ** 2 / (2.0 * g.b) * self._inertia.m_c * g.d     # V-bar = qk w_P [[0,1],[-1,0]]
        self.psi = Psi(p.epsilon)
        self._lag = int(p.arm_feedback_lag)
        self._motion = deque(maxlen=self._lag + 1)   # (v_P, w_P) of the last lag + 1 steps

    def reset(self) -> None:
        self.psi.reset()
        self._motion.clear()

    def step(self, theta, theta_dot, v_P: float, w_P: float, dt: float, alpha_E: float = 0.0
             ) -> PlatformCommand:
        """theta: joint angles; theta_dot: the arm's commanded joint rates (Fig. 8 feedback);
        (v_P, w_P): platform motion estimate; alpha_E: torch angular acceleration feed-forward."""
        try:
            t1, t2, t3 = theta
            d1, d2, d3 = theta_dot
            ok = isfinite(t1 + t2 + t3 + d1 + d2 + d3 + v_P + w_P + dt + alpha_E) and dt > 0.0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f'non-finite or invalid input (want theta, theta_dot: 3 finite numbers '
                             f'each; finite v_P, w_P, alpha_E; dt > 0): theta={theta!r}, '
                             f'theta_dot={theta_dot!r}, v_P={v_P!r}, w_P={w_P!r}, dt={dt!r}')
        # E_mb and its rate J th' (Eq. 32, 15), trigonometry once
        L1, L2, L3 = self._L
        a12 = t1 + t2
        a123 = a12 + t3
        c1, s1 = L1 * cos(t1), L1 * sin(t1)
        c12, s12 = L2 * cos(a12), L2 * sin(a12)
        c123, s123 = L3 * cos(a123), L3 * sin(a123)
        e4 = c1 + c12 + c123 - self._xM
        e5 = s1 + s12 + s123 - self._D
        e6 = a123 - HALF_PI
        e4d = -(s1 + s12 + s123) * d1 - (s12 + s123) * d2 - s123 * d3
        e5d = (c1 + c12 + c123) * d1 + (c12 + c123) * d2 + c123 * d3
        e6d = d1 + d2 + d3
        if self._lag:
            hist = self._motion
            hist.append((v_P, w_P))
            v_n, w_n = hist[0]          # the motion the arm compensated (the oldest held at start)
            dw_P = w_P - w_n
            e4d += dw_P * (e5 + self._D) - (v_P - v_n)
            e5d -= dw_P * (e4 + self._xM)
            e6d -= dw_P
        k4, k5, k6 = self._k
        psi = self.psi.update(e6)
        s1 = e4d + k4 * e4
        s2 = e6d + k6 * e6 + k5 * psi * e5
        py = e5 + self._D
        v_Ey = e5d + w_P * (e4 + self._xM)
        G1 = w_P * e5d - e6d * v_Ey + k4 * e4d
        G2 = alpha_E + k6 * e6d + k5 * psi * e5d
        K1, K2 = self._K
        r1 = -G1 - K1 * sat(s1, sampled_layer(self._delta[0], K1, k4, dt))
        r2 = -G2 - K2 * sat(s2, sampled_layer(self._delta[1], K2, k6, dt))
        # acc = B_s^-1 r, B_s = [[-1, D + e5], [0, -1]]
        dw = -r2
        dv = py * dw - r1
        # computed torque (Eq. 13): tau = M-bar N^-1 acc + V-bar eta, eta from (v_P, w_P) by Eq. 7
        b, r = self._b, self._r
        er = (dv + b * dw) / r
        el = (dv - b * dw) / r
        q = self._qk * w_P
        tr = self._Ma * er + self._Mc * el + q * (v_P - b * w_P) / r
        tl = self._Mc * er + self._Ma * el - q * (v_P + b * w_P) / r
        m = max(abs(tr), abs(tl))
        sat_flag = m > self._tau_max
        scale = 1.0
        if sat_flag:
            scale = self._tau_max / m
            tr *= scale
            tl *= scale
        return PlatformCommand(tr, tl, e4, e5, e6, e4d, e5d, e6d, s1, s2, psi, sat_flag, (dv, dw), scale)
