"""The simulated WMM: platform dynamics + wheel/arm actuators, fixed-step RK4 (ROS-free).

State (SI): platform pose (X_P, Y_P, Phi_P), wheel speeds eta = (w_rw, w_lw), wheel angles (for the
encoders), joint angles th1..th3 and, with the first-order servo, joint rates th1'..th3'.

    X' = v cos Phi, Y' = v sin Phi, Phi' = w, (v, w) = body_velocity(eta)          (Eq. 2-7)
    eta' = M-bar^-1 (tau - V-bar eta) - N^-1 f                                     (Eq. 10-12)
    th' = sat(th'_cmd)                       (ideal servo)   or
    th'' = (sat(th'_cmd) - th') / T_servo    (first-order lag)

The platform dynamics are ``wmm_control.platform_model`` (one model in the project): the inner loop
uses its M-bar and V-bar (``mass_matrix``, ``coriolis_matrix``) as constants and is checked against
``wheel_accelerations`` at construction. Integration is classic RK4 on a fixed grid t_k = k dt
(dt = 1/physics_rate_hz, >= 1 kHz) for the platform; the arm servos (decoupled, linear, constant input
over a step) are integrated exactly. Inputs are held (zero-order hold): :meth:`Plant.step_for` only decides
for how long the held inputs act, so the trajectory does not depend on the control rate as long as the
control period is a multiple of dt (and otherwise differs only by where the input switches).

Actuator limits: wheel torques are clipped to +-max_wheel_torque (the motor's limit); joint rates to
+-max_joint_rate; joints stop at hard limits (the rate into a stop is zeroed). A non-finite command is
never integrated: the plant applies zero (the safe state) and reports ``input_fault``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np

from wmm_control import kinematics
from wmm_control.errors import platform_error, platform_error_rates
from wmm_control.params import GOOD_POSTURE, Geometry, Inertia
from wmm_control.platform_model import coriolis_matrix, mass_matrix, wheel_accelerations

DISTURBANCE_KINDS = ('none', 'constant', 'sinusoid', 'bounded_random')
SERVO_KINDS = ('ideal', 'lag')


@dataclass(frozen=True)
class Disturbance:
    """Bounded disturbance f = (f_v [m/s^2], f_w [rad/s^2]) of Eq. 11-12 (F_d = M-bar N^-1 f).

    A pure function of time (so it is the same at every control rate and RK4 stage):
    - ``none``: 0;  ``constant``: amplitude;
    - ``sinusoid``: amplitude * sin(2 pi frequency_hz t + phase per channel);
    - ``bounded_random``: seeded random knots every ``correlation_s`` in [-amplitude, amplitude],
      joined by a C1 cubic blend: |f_i| <= amplitude_i always.
    """

    kind: str = 'none'
    amplitude: Tuple[float, float] = (0.005, 0.02)
    frequency_hz: float = 0.2
    correlation_s: float = 0.5
    seed: int = 0

    def __post_init__(self):
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(f'unknown disturbance {self.kind!r}; valid: {", ".join(DISTURBANCE_KINDS)}')
        if len(self.amplitude) != 2 or not all(math.isfinite(a) and a >= 0 for a in self.amplitude):
            raise ValueError(f'disturbance amplitude must be two finite values >= 0, got {self.amplitude!r}')
        if not (math.isfinite(self.frequency_hz) and self.frequency_hz > 0):
            raise ValueError(f'disturbance frequency_hz must be > 0, got {self.frequency_hz!r}')
        if not (math.isfinite(self.correlation_s) and self.correlation_s > 0):
            raise ValueError(f'disturbance correlation_s must be > 0, got {self.correlation_s!r}')


class DisturbanceSignal:
    """Evaluates a :class:`Disturbance` at time t (random knots generated in order, so the value at t
    does not depend on the order of the queries)."""

    def __init__(self, spec: Disturbance):
        self.spec = spec
        self._knots: List[Tuple[float, float]] = []
        self._rng = np.random.default_rng(spec.seed)

    def __call__(self, t: float) -> Tuple[float, float]:
        sp = self.spec
        if sp.kind == 'none':
            return 0.0, 0.0
        a1, a2 = sp.amplitude
        if sp.kind == 'constant':
            return a1, a2
        if sp.kind == 'sinusoid':
            ph = 2.0 * math.pi * sp.frequency_hz * t
            return a1 * math.sin(ph), a2 * math.sin(ph + 0.5 * math.pi)
        # bounded_random
        u = max(t, 0.0) / sp.correlation_s
        i = int(u)
        while len(self._knots) < i + 2:
            k1, k2 = self._rng.uniform(-1.0, 1.0, 2)
            self._knots.append((float(k1), float(k2)))
        z = u - i
        w = z * z * (3.0 - 2.0 * z)       # smoothstep: convex blend, stays within the bound
        (p1, p2), (q1, q2) = self._knots[i], self._knots[i + 1]
        return a1 * (p1 + w * (q1 - p1)), a2 * (p2 + w * (q2 - p2))


@dataclass(frozen=True)
class PlantConfig:
    """Physical parameters of the simulated robot (defaults: Table 1, production actuators)."""

    geometry: Geometry = field(default_factory=Geometry)
    inertia: Inertia = field(default_factory=Inertia)
    physics_rate_hz: float = 1000.0
    max_wheel_torque: float = 1.5                 # [N m] motor limit per wheel
    servo: str = 'ideal'                          # 'ideal' | 'lag'
    servo_time_constant: float = 0.02             # [s] first-order joint servo lag
    max_joint_rate: float = 2.0                   # [rad/s] servo rate limit
    joint_min: Tuple[float, float, float] = (-math.pi / 2, 0.05, -math.pi + 0.05)   # [rad] hard stops
    joint_max: Tuple[float, float, float] = (math.pi, math.pi - 0.05, math.pi / 2)
    disturbance: Disturbance = field(default_factory=Disturbance)
    # > 0: a zero wheel-torque command (a controller holding still, in safe stop, or e-stopped) is the
    # motor board's brake: the torque that would stop the wheels with this time constant, within the
    # motor limit (a shorted motor's braking). 0 = the paper's frictionless model: a zero torque coasts.
    zero_torque_brake_s: float = 0.0              # [s]

    def __post_init__(self):
        if not (math.isfinite(self.physics_rate_hz) and self.physics_rate_hz >= 1000.0):
            raise ValueError(f'physics_rate_hz must be >= 1000, got {self.physics_rate_hz!r}')
        if self.servo not in SERVO_KINDS:
            raise ValueError(f'unknown servo {self.servo!r}; valid: {", ".join(SERVO_KINDS)}')
        for name in ('max_wheel_torque', 'servo_time_constant', 'max_joint_rate'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a positive finite number, got {v!r}')
        if not (math.isfinite(self.zero_torque_brake_s) and self.zero_torque_brake_s >= 0):
            raise ValueError(f'zero_torque_brake_s must be a finite number >= 0, got {self.zero_torque_brake_s!r}')
        if any(lo >= hi for lo, hi in zip(self.joint_min, self.joint_max)):
            raise ValueError('joint_min must be below joint_max for every joint')


@dataclass
class PlantState:
    """Plant state at time t (SI; angles unwrapped)."""

    t: float = 0.0
    X: float = 0.0
    Y: float = 0.0
    Phi: float = 0.0
    w_rw: float = 0.0
    w_lw: float = 0.0
    wheel_angle_r: float = 0.0
    wheel_angle_l: float = 0.0
    theta: Tuple[float, float, float] = GOOD_POSTURE
    theta_dot: Tuple[float, float, float] = (0.0, 0.0, 0.0)

    def as_list(self) -> List[float]:
        return [self.X, self.Y, self.Phi, self.w_rw, self.w_lw, self.wheel_angle_r, self.wheel_angle_l,
                *self.theta, *self.theta_dot]

    @classmethod
    def from_list(cls, t: float, y: Sequence[float]) -> 'PlantState':
        return cls(t, y[0], y[1], y[2], y[3], y[4], y[5], y[6], (y[7], y[8], y[9]), (y[10], y[11], y[12]))


class Plant:
    """Fixed-step RK4 simulation of the WMM; inputs held constant over :meth:`step_for`."""

    def __init__(self, config: PlantConfig = PlantConfig(), state: Optional[PlantState] = None):
        self.config = config
        self.dt = 1.0 / config.physics_rate_hz
        self._g = config.geometry
        self._inertia = config.inertia
        self._f = DisturbanceSignal(config.disturbance)
        self._lag = config.servo == 'lag'
        # exact first-order servo over one step: decay e^(-h/T), position integral T (1 - e^(-h/T))
        self._lag_decay = math.exp(-self.dt / config.servo_time_constant)
        self._lag_int = config.servo_time_constant * (1.0 - self._lag_decay)
        self._no_f = config.disturbance.kind == 'none'
        self._jmin, self._jmax = tuple(config.joint_min), tuple(config.joint_max)
        self._compile_model()
        self._k = 0                     # physics step counter: t = t0 + k dt (no drift)
        st = state or PlantState()
        self._t0 = st.t
        self._goal = st.t               # accumulated target time of step_for
        self._y = st.as_list()
        self._check_finite(self._y, 'initial state')
        self.tau_applied = (0.0, 0.0)
        self.rate_cmd_applied = (0.0, 0.0, 0.0)
        self.torque_saturated = False
        self.rate_saturated = False
        self.input_fault = ''

    # --- state -----------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self._t0 + self._k * self.dt

    @property
    def state(self) -> PlantState:
        return PlantState.from_list(self.t, self._y)

    def set_state(self, state: PlantState) -> None:
        y = state.as_list()
        self._check_finite(y, 'state')
        self._y = y
        self._t0, self._k, self._goal = state.t, 0, state.t

    @staticmethod
    def _check_finite(y, what):
        if not all(math.isfinite(v) for v in y):
            raise ValueError(f'{what} is not finite: {y!r}')

    # --- integration -----------------------------------------------------------------------------
    def _inputs(self, tau, theta_dot_cmd):
        """Clip/validate the commands; a non-finite or malformed command becomes the safe zero."""
        cfg = self.config
        fault = ''
        isf = math.isfinite
        try:
            tr, tl = float(tau[0]), float(tau[1])
        except (TypeError, ValueError, IndexError):
            tr = tl = float('nan')
        if not (isf(tr) and isf(tl)):
            fault = f'wheel torque command {tau!r} not finite: applying zero torque'
            tr = tl = 0.0
        try:
            r0, r1, r2 = theta_dot_cmd
            r0, r1, r2 = float(r0), float(r1), float(r2)
        except (TypeError, ValueError):
            r0 = r1 = r2 = float('nan')
        if not (isf(r0) and isf(r1) and isf(r2)):
            msg = f'joint rate command {theta_dot_cmd!r} not a finite 3-vector: holding the arm'
            fault = f'{fault}; {msg}' if fault else msg
            r0 = r1 = r2 = 0.0
        m = cfg.max_wheel_torque
        if tr == 0.0 and tl == 0.0 and cfg.zero_torque_brake_s > 0:
            # the board's brake: tau = -M-bar eta / T_b (M-bar = [[a, c], [c, a]], Eq. 13), held for the period
            wr, wl, k = self._y[3], self._y[4], 1.0 / cfg.zero_torque_brake_s
            tr = max(-m, min(m, -k * (self._a * wr + self._c * wl)))
            tl = max(-m, min(m, -k * (self._c * wr + self._a * wl)))
            self.torque_saturated = False
            return self._rates(tr, tl, r0, r1, r2, fault)
        self.torque_saturated = abs(tr) > m or abs(tl) > m
        if self.torque_saturated:
            tr, tl = max(-m, min(m, tr)), max(-m, min(m, tl))
        return self._rates(tr, tl, r0, r1, r2, fault)

    def _rates(self, tr, tl, r0, r1, r2, fault):
        mr = self.config.max_joint_rate
        self.rate_saturated = abs(r0) > mr or abs(r1) > mr or abs(r2) > mr
        if self.rate_saturated:
            r0, r1, r2 = (max(-mr, min(mr, v)) for v in (r0, r1, r2))
        self.input_fault = fault
        return (tr, tl), (r0, r1, r2)

    def _compile_model(self) -> None:
        """Constants of ``platform_model`` for the inner loop: M-bar (constant), the V-bar slope
        dV/dw_P (V-bar is linear in w_P, Eq. 10). Checked against ``wheel_accelerations`` at probe
        states, so the model stays the single source of truth: a mismatch raises."""
        g, inertia = self._g, self._inertia
        (a, c), _ = mass_matrix(g, inertia)
        q1 = coriolis_matrix(g, inertia, 1.0)[0][1]
        self._a, self._c, self._det = a, c, a * a - c * c
        self._q1 = q1
        self._r, self._b = g.r, g.b
        for tau, eta, f in (((0.3, -0.2), (1.5, -0.7), (0.01, 0.2)), ((-1.0, 0.4), (-3.0, 2.0), (0.0, 0.0))):
            ref = wheel_accelerations(tau, eta, g, inertia, f)
            got = self._eta_dot(tau, eta[0], eta[1], f[0], f[1])
            if any(abs(x - y) > 1e-9 * (1.0 + abs(x)) for x, y in zip(ref, got)):
                raise RuntimeError(f'plant inner loop disagrees with platform_model.wheel_accelerations: '
                                   f'{got} != {ref}')

    def _eta_dot(self, tau, wr, wl, fv, fw):
        """eta' = M-bar^-1 (tau - V-bar eta) - N^-1 f, as platform_model.wheel_accelerations."""
        a, c, r, b = self._a, self._c, self._r, self._b
        q = self._q1 * 0.5 * r * (wr - wl) / b
        r0 = tau[0] - q * wl
        r1 = tau[1] + q * wr
        return ((a * r0 - c * r1) / self._det - (fv + b * fw) / r,
                (a * r1 - c * r0) / self._det - (fv - b * fw) / r)

    def _platform_rates(self, Phi, wr, wl, tau, f):
        hr = 0.5 * self._r
        v = hr * (wr + wl)
        w = hr * (wr - wl) / self._b
        ar, al = self._eta_dot(tau, wr, wl, f[0], f[1])
        return v * math.cos(Phi), v * math.sin(Phi), w, ar, al

    def _rk4(self, tau, cmd):
        """One physics step: RK4 for the platform (X, Y, Phi, eta, wheel angles); the arm servos are
        decoupled linear ODEs with constant input over the step and are integrated exactly.

        The four RK4 stages of :meth:`_platform_rates` are written out inline: this loop runs at
        >= 1 kHz and function calls dominate its cost in CPython (a test keeps both forms equal)."""
        h = self.dt
        t = self.t
        y = self._y
        X, Y, Phi, wr, wl = y[0], y[1], y[2], y[3], y[4]
        a, c, idet, q1, b, hr, ir = self._a, self._c, 1.0 / self._det, self._q1, self._b, 0.5 * self._r, 1.0 / self._r
        t0, t1 = tau
        if self._no_f:
            fr0 = fl0 = frm = flm = fr1 = fl1 = 0.0
        else:
            (fv0, fw0), (fvm, fwm), (fv1, fw1) = self._f(t), self._f(t + 0.5 * h), self._f(t + h)
            fr0, fl0 = (fv0 + b * fw0) * ir, (fv0 - b * fw0) * ir
            frm, flm = (fvm + b * fwm) * ir, (fvm - b * fwm) * ir
            fr1, fl1 = (fv1 + b * fw1) * ir, (fv1 - b * fw1) * ir
        hh = 0.5 * h
        # stage 1
        v1 = hr * (wr + wl); w1 = hr * (wr - wl) / b; q = q1 * w1
        r0 = t0 - q * wl; r1 = t1 + q * wr
        ar1 = (a * r0 - c * r1) * idet - fr0; al1 = (a * r1 - c * r0) * idet - fl0
        # stage 2
        P2 = Phi + hh * w1; wr2 = wr + hh * ar1; wl2 = wl + hh * al1
        v2 = hr * (wr2 + wl2); w2 = hr * (wr2 - wl2) / b; q = q1 * w2
        r0 = t0 - q * wl2; r1 = t1 + q * wr2
        ar2 = (a * r0 - c * r1) * idet - frm; al2 = (a * r1 - c * r0) * idet - flm
        # stage 3
        P3 = Phi + hh * w2; wr3 = wr + hh * ar2; wl3 = wl + hh * al2
        v3 = hr * (wr3 + wl3); w3 = hr * (wr3 - wl3) / b; q = q1 * w3
        r0 = t0 - q * wl3; r1 = t1 + q * wr3
        ar3 = (a * r0 - c * r1) * idet - frm; al3 = (a * r1 - c * r0) * idet - flm
        # stage 4
        P4 = Phi + h * w3; wr4 = wr + h * ar3; wl4 = wl + h * al3
        v4 = hr * (wr4 + wl4); w4 = hr * (wr4 - wl4) / b; q = q1 * w4
        r0 = t0 - q * wl4; r1 = t1 + q * wr4
        ar4 = (a * r0 - c * r1) * idet - fr1; al4 = (a * r1 - c * r0) * idet - fl1
        h6 = h / 6.0
        cos, sin = math.cos, math.sin
        yn = [X + h6 * (v1 * cos(Phi) + 2.0 * v2 * cos(P2) + 2.0 * v3 * cos(P3) + v4 * cos(P4)),
              Y + h6 * (v1 * sin(Phi) + 2.0 * v2 * sin(P2) + 2.0 * v3 * sin(P3) + v4 * sin(P4)),
              Phi + h6 * (w1 + 2.0 * w2 + 2.0 * w3 + w4),
              wr + h6 * (ar1 + 2.0 * ar2 + 2.0 * ar3 + ar4),
              wl + h6 * (al1 + 2.0 * al2 + 2.0 * al3 + al4),
              # wheel angles: integral of the wheel speeds (same RK4 stages)
              y[5] + h6 * (wr + 2.0 * wr2 + 2.0 * wr3 + wr4),
              y[6] + h6 * (wl + 2.0 * wl2 + 2.0 * wl3 + wl4),
              0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        lo_, hi_ = self._jmin, self._jmax
        lag = self._lag
        for i in (0, 1, 2):
            th, u = y[7 + i], cmd[i]
            lo, hi = lo_[i], hi_[i]
            if (th <= lo and u < 0.0) or (th >= hi and u > 0.0):
                u = 0.0                          # the servo cannot drive into the stop
            if lag:
                dr = y[10 + i] - u
                th_n = th + u * h + dr * self._lag_int
                rate_n = u + dr * self._lag_decay
            else:
                th_n = th + u * h
                rate_n = u
            if th_n < lo or th_n > hi:           # hit a hard stop during the step
                th_n = lo if th_n < lo else hi
                rate_n = 0.0
            yn[7 + i] = th_n
            yn[10 + i] = rate_n
        self._y = yn
        self._k += 1

    def step_for(self, duration: float, tau, theta_dot_cmd) -> PlantState:
        """Hold (tau_rw, tau_lw) [N m] and (th1', th2', th3') [rad/s] for ``duration`` [s] and
        integrate. The target times accumulate and the plant advances by whole physics steps to the
        grid point nearest the target, so any control period works without drift (a period that is
        a multiple of dt gives exactly period/dt steps). Returns the new state."""
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) \
                or not math.isfinite(duration) or duration <= 0:
            raise ValueError(f'duration must be a positive finite number of seconds, got {duration!r}')
        tau_c, cmd = self._inputs(tau, theta_dot_cmd)
        self.tau_applied, self.rate_cmd_applied = tau_c, cmd
        self._goal += duration
        n = int(round((self._goal - self._t0) / self.dt)) - self._k
        for _ in range(n):
            self._rk4(tau_c, cmd)
        y = self._y
        if not math.isfinite(sum(y)):
            raise FloatingPointError(f'plant state diverged at t = {self.t:.4f} s: {y!r}')
        return self.state

    # --- ground truth ----------------------------------------------------------------------------
    @property
    def platform_pose(self) -> Tuple[float, float, float]:
        return self._y[0], self._y[1], self._y[2]

    @property
    def wheel_speeds(self) -> Tuple[float, float]:
        return self._y[3], self._y[4]

    @property
    def wheel_angles(self) -> Tuple[float, float]:
        return self._y[5], self._y[6]

    @property
    def theta(self) -> Tuple[float, float, float]:
        return self._y[7], self._y[8], self._y[9]

    @property
    def theta_dot(self) -> Tuple[float, float, float]:
        return self._y[10], self._y[11], self._y[12]

    def platform_velocity(self) -> Tuple[float, float]:
        """(v_P, w_P) from the wheel speeds (Eq. 7 inverted)."""
        return kinematics.body_velocity(self._y[3], self._y[4], self._g)

    def disturbance(self) -> Tuple[float, float]:
        return self._f(self.t)

    def torch_pose(self) -> Tuple[float, float, float]:
        """(X_E, Y_E, Phi_E) in the world frame."""
        return kinematics.torch_world_pose(self.platform_pose, self.theta, self._g)

    def torch_velocity(self) -> Tuple[float, float, float]:
        """(X_E', Y_E', Phi_E') by Eq. 17."""
        v, w = self.platform_velocity()
        return kinematics.torch_world_velocity(self.platform_pose, v, w, self.theta, self.theta_dot,
                                               self._g)

    def platform_error(self) -> Tuple[float, float, float]:
        """True E_mb = (e4, e5, e6) (Eq. 32 corrected)."""
        return platform_error(self.theta, self._g)

    def platform_error_rates(self) -> Tuple[float, float, float]:
        return platform_error_rates(self.theta, self.theta_dot, self._g)

    def true_tracking_error(self, seam, roller_radius: float, s_guess: Optional[float] = None,
                            geometry=None):
        """True E_T w.r.t. the seam by the touch-sensor geometry: a :class:`wmm_sim.sensors.Contact`
        (e1, e2, e3, the contact point R, in_contact); ``geometry`` = the sensor's travel
        (``TouchSensorGeometry``, default: the drivers' default calibration)."""
        from .sensors import touch_contact
        return touch_contact(seam, self.torch_pose(), roller_radius, geometry, s_guess=s_guess)

    def torch_speed_along_seam(self, seam, s: Optional[float] = None) -> float:
        """v_E: torch velocity projected on the seam tangent at arc length s [m/s] (default: at the
        foot of the perpendicular from the torch tip)."""
        vx, vy, _ = self.torch_velocity()
        if s is None:
            x, y, _ = self.torch_pose()
            s = seam.project(x, y).s
        th = seam.tangent_angle(s)
        return vx * math.cos(th) + vy * math.sin(th)

    def energy(self) -> float:
        """Kinetic energy 1/2 eta^T M-bar eta of the platform [J] (tests: power balance)."""
        (a, c), _ = mass_matrix(self._g, self._inertia)
        wr, wl = self._y[3], self._y[4]
        return 0.5 * (a * wr * wr + 2.0 * c * wr * wl + a * wl * wl)


def replace_config(config: PlantConfig, **changes) -> PlantConfig:
    """``dataclasses.replace`` re-exported for callers that build variants (validated)."""
    return dataclasses.replace(config, **changes)
