"""Simulated sensors: touch sensor (Fig. 6, Eq. 48), joint angle sensors, wheel encoders (ROS-free).

Touch-sensor geometry (doc/ARCHITECTURE.md): the roller (radius r_r) rides on a slider along the
torch's lateral axis, centre O3 = E + d_e y_E (y_E = (-sin Phi_E, cos Phi_E)); it touches the seam wall,
so O3 lies on the platform side of the seam at distance r_r, and the reference point R is the foot of
the perpendicular from O3 onto the seam. The rotary pot at O1 follows the wall tangent:
angle_rotary_1 = pi/2 + e3, e3 = Phi_R - Phi_E. In the torch frame R - E = (-r_r sin e3, d_e + r_r cos e3)
= (e1, e2): exactly Eq. 48, so the sensor reproduces E_T of Eq. 18 w.r.t. R.

Solving for d_e: h(d) = sd(E + d y_E) + r_r = 0 (sd: signed distance, positive on the seam's left) by
Newton with h'(d) = y_E . n(R) = cos e3 (the gradient of sd is the seam normal at the foot point).

Contact is lost (the slider at a stop, or the sensor arm beyond its rotary range): the spring-loaded
roller arm (rotary pot 2) then swings to its end stop, outside the drivers' contact window, so the
drivers' conversions flag ``in_range = False``. In contact the roller arm rests at 0.

The seam has an end (``seam.length``): once R would lie beyond it, there is no wall for the roller.
It runs round the wall's end edge and its spring swings the roller arm to its + end stop while the
slider and the sensor arm stay where the wall left them (inside their ranges). A contact lost
mid-seam instead puts the slider or the sensor arm at its stop; ``wmm_control.seam_end`` tells the
two apart from the calibrated readings (doc/derivation.md, "The seam's end").

The sim produces what the boards produce (ADC counts, joint encoder counts, accumulated wheel ticks)
and turns them into values with the SAME functions the drivers use (``wmm_drivers.conversions``).
Modes: ``ideal`` (no quantisation/noise/delay; values still through Eq. 48), ``quantised`` (ADC and
encoder resolution + seeded ADC noise), ``delayed`` (quantised + transport delay ``delay_s``).
"""
from __future__ import annotations

import dataclasses
import math
import random
from collections import deque
from dataclasses import dataclass
from typing import Deque, NamedTuple, Optional, Tuple


from wmm_control.errors import tracking_error, tracking_error_from_sensor
from wmm_drivers import conversions as conv

SENSOR_MODES = ('ideal', 'quantised', 'delayed')
HALF_PI = 0.5 * math.pi
SEAM_END_EPS = 1e-9   # [m] R beyond seam.length by more than this: the roller is past the wall's end


class Contact(NamedTuple):
    """Touch-sensor contact solution (true geometry, no sensor errors)."""

    in_contact: bool
    d_e: float                 # [m] slider displacement (at its stop when not in contact)
    s: float                   # [m] arc length of R on the seam
    ref_pose: Tuple[float, float, float]   # (X_R, Y_R, Phi_R)
    e1: float                  # [m]   Eq. 18 w.r.t. R (= -r_r sin e3 in contact)
    e2: float                  # [m]
    e3: float                  # [rad]
    angle_rotary_1: float      # [rad] pi/2 + e3 (clipped to the arm's travel when not in contact)
    angle_rotary_2: float      # [rad] roller arm deflection (0 in contact, +-stop without)
    reason: str


@dataclass(frozen=True)
class TouchSensorGeometry:
    """Mechanical travel of the touch sensor (beyond it the roller cannot reach the wall)."""

    d_min: float = -0.01545 - 0.025        # [m] slider travel
    d_max: float = -0.01545 + 0.025
    rotary_1_min: float = HALF_PI - math.radians(60.0)   # [rad] sensor arm travel
    rotary_1_max: float = HALF_PI + math.radians(60.0)
    roller_arm_stop: float = math.radians(25.0)          # [rad] spring end stop of the roller arm

    @classmethod
    def from_calibration(cls, cal: conv.TouchSensorCalibration) -> 'TouchSensorGeometry':
        """Travel = the pots' full spans (what the boards can see)."""
        d0, d1 = cal.linear_offset, cal.linear_offset + cal.linear_gain * cal.adc_max
        a0, a1 = cal.rotary_1_offset, cal.rotary_1_offset + cal.rotary_1_gain * cal.adc_max
        stop = 0.5 * (max(abs(cal.contact_range[0]), abs(cal.contact_range[1]))
                      + max(abs(cal.rotary_2_offset),
                            abs(cal.rotary_2_offset + cal.rotary_2_gain * cal.adc_max)))
        return cls(min(d0, d1), max(d0, d1), min(a0, a1), max(a0, a1), stop)


def touch_calibration(roller_radius: float, base: conv.TouchSensorCalibration = None
                      ) -> conv.TouchSensorCalibration:
    """The drivers' calibration re-centred on a roller radius (d_e = -r_r at zero error): the
    linear pot spans -r_r +- 25 mm (valid +- 23 mm), as the default calibration does for 15.45 mm."""
    base = base or conv.TouchSensorCalibration()
    if not (math.isfinite(roller_radius) and roller_radius > 0):
        raise ValueError(f'roller_radius must be > 0, got {roller_radius!r}')
    shift = -roller_radius - (base.linear_offset + 0.5 * base.linear_gain * base.adc_max)
    lo, hi = base.linear_range
    return dataclasses.replace(base, roller_radius=roller_radius, linear_offset=base.linear_offset + shift,
                               linear_range=(lo + shift, hi + shift))


def touch_contact(seam, torch_pose, roller_radius: float, geometry: TouchSensorGeometry = None,
                  s_guess: Optional[float] = None, d_guess: Optional[float] = None,
                  tol: float = 1e-12, max_iter: int = 20) -> Contact:
    """Solve the touch-sensor geometry for a torch pose (X_E, Y_E, Phi_E) on ``seam``."""
    geo = geometry or TouchSensorGeometry()
    XE, YE, PhiE = (float(v) for v in torch_pose)
    if not all(math.isfinite(v) for v in (XE, YE, PhiE)):
        raise ValueError(f'torch pose is not finite: {torch_pose!r}')
    ny_x, ny_y = -math.sin(PhiE), math.cos(PhiE)
    r = roller_radius
    if d_guess is None or s_guess is None:
        pr = seam.project(XE, YE, s_guess)
        c = math.cos(pr.point.theta - PhiE)
        d = (-r - pr.distance) / (c if abs(c) > 0.2 else 0.2)
        s = pr.s
    else:
        d, s = float(d_guess), float(s_guess)
    # Newton on F(s, d) = E + d y_E - (c(s) - r_r n(s)) = 0 (O3 on the seam normal at R, r_r off
    # the wall); dF/ds = -(1 + r_r kappa) t, dF/dd = y_E, det = -(1 + r_r kappa) cos(theta - Phi_E)
    pt = seam.point(s)
    cos, sin = math.cos, math.sin
    tol2 = tol * tol
    resid2 = float('inf')
    for it in range(max_iter + 1):
        ct, st = cos(pt.theta), sin(pt.theta)
        fx = XE + d * ny_x - (pt.x + r * st)      # n = (-st, ct): c - r n = (x + r st, y - r ct)
        fy = YE + d * ny_y - (pt.y - r * ct)
        resid2 = fx * fx + fy * fy
        if resid2 < tol2 or it == max_iter:
            break
        a = 1.0 + r * pt.kappa
        jsx, jsy = -a * ct, -a * st
        det = jsx * ny_y - jsy * ny_x
        if abs(det) < 0.1 * abs(a):   # sensor axis nearly along the seam: no contact solution
            break
        ds = -(ny_y * fx - ny_x * fy) / det
        dd = -(-jsy * fx + jsx * fy) / det
        if ds > 0.05:
            ds = 0.05
        elif ds < -0.05:
            ds = -0.05
        s += ds
        d += dd
        pt = seam.point(s)
    resid = math.sqrt(resid2)
    if resid >= 1e-9 and s_guess is not None:
        # a warm start too far off (a jump of the pose): solve again from the global projection
        return touch_contact(seam, torch_pose, roller_radius, geo, None, None, tol, max_iter)
    ref = (pt.x, pt.y, pt.theta)
    e1, e2, e3 = tracking_error(ref, (XE, YE, PhiE))
    a1 = HALF_PI + e3
    reason = ''
    converged = resid < 1e-9
    length = getattr(seam, 'length', math.inf)
    if converged and s > length + SEAM_END_EPS:
        # past the seam's end: the roller has run round the wall's end edge and its spring swings the
        # roller arm out towards where the wall was (+ stop); the slider and the sensor arm stay where
        # the wall left them (the straight extension's solution, continuous with the last contact)
        d_c = min(max(d, geo.d_min), geo.d_max)
        a_c = min(max(a1, geo.rotary_1_min), geo.rotary_1_max)
        return Contact(False, d_c, s, ref, e1, e2, e3, a_c, geo.roller_arm_stop,
                       f'roller past the seam end (s = {s:.4f} m > {length:.4f} m)')
    if not converged:
        reason = 'no roller contact solution (sensor axis along the seam)'
    elif not geo.d_min <= d <= geo.d_max:
        reason = f'slider at its stop: the wall needs d_e = {d * 1e3:.2f} mm'
    elif not geo.rotary_1_min <= a1 <= geo.rotary_1_max:
        reason = f'sensor arm at its stop: e3 = {math.degrees(e3):.1f} deg'
    if reason:
        d_c = min(max(d, geo.d_min), geo.d_max) if math.isfinite(d) else geo.d_min
        a_c = min(max(a1, geo.rotary_1_min), geo.rotary_1_max)
        # the roller arm swings towards the wall it cannot reach: + when the wall is beyond d_max
        stop = geo.roller_arm_stop if (not math.isfinite(d) or d > geo.d_max) else -geo.roller_arm_stop
        return Contact(False, d_c, s, ref, e1, e2, e3, a_c, stop, reason)
    return Contact(True, d, s, ref, e1, e2, e3, a1, 0.0, '')


class TouchSample(NamedTuple):
    """One touch-sensor board sample and its conversion (what the driver publishes)."""

    adc: Tuple[int, int, int]               # (rotary 1, rotary 2, linear) counts (ideal: nearest)
    reading: conv.TouchReading              # calibrated values + in_range/reason
    e: Tuple[float, float, float]           # E_T by Eq. 48 (zeros when not valid)
    valid: bool


class JointSample(NamedTuple):
    counts: Tuple[int, int, int]
    angles: Tuple[float, float, float]
    rates: Tuple[float, float, float]
    in_range: bool
    reason: str


class EncoderSample(NamedTuple):
    right_ticks: float        # accumulated (int in quantised modes; float ticks in ideal mode)
    left_ticks: float
    ticks_per_rev: int


class SensorFrame(NamedTuple):
    t: float                  # sampling time [s]
    touch: TouchSample
    joints: JointSample
    encoders: EncoderSample
    contact: Contact          # ground truth behind the touch sample


@dataclass(frozen=True)
class SensorConfig:
    mode: str = 'quantised'
    adc_noise_counts: float = 0.5        # std of additive ADC noise [counts] (quantised/delayed)
    delay_s: float = 0.02                # transport delay in 'delayed' mode [s]
    seed: int = 0

    def __post_init__(self):
        if self.mode not in SENSOR_MODES:
            raise ValueError(f'unknown sensor mode {self.mode!r}; valid: {", ".join(SENSOR_MODES)}')
        if not (math.isfinite(self.adc_noise_counts) and self.adc_noise_counts >= 0):
            raise ValueError(f'adc_noise_counts must be >= 0, got {self.adc_noise_counts!r}')
        if not (math.isfinite(self.delay_s) and self.delay_s >= 0):
            raise ValueError(f'delay_s must be >= 0, got {self.delay_s!r}')


class SensorSuite:
    """All robot sensors on one sampling clock; :meth:`sample` takes the plant's true state."""

    def __init__(self, seam, touch_cal: conv.TouchSensorCalibration,
                 joint_cal: conv.JointSensorCalibration = None, enc_cal: conv.EncoderCalibration = None,
                 config: SensorConfig = SensorConfig(), geometry: TouchSensorGeometry = None):
        self.seam = seam
        self.touch_cal = touch_cal
        self.joint_cal = joint_cal or conv.JointSensorCalibration()
        self.enc_cal = enc_cal or conv.EncoderCalibration()
        self.config = config
        self.geometry = geometry or TouchSensorGeometry.from_calibration(touch_cal)
        self._rng = random.Random(config.seed)     # plain floats: numpy per sample costs more
        self._gauss = self._rng.gauss
        self._noise = config.adc_noise_counts
        self.estimate_joint_rates = True           # the closed loop does not read them
        self._rates = conv.JointRateEstimator(self.joint_cal.rate_window_s)
        self._queue: Deque[SensorFrame] = deque()
        self._s = None
        self._d = None
        self._ideal = config.mode == 'ideal'
        self.last_contact: Optional[Contact] = None

    def reset_guess(self) -> None:
        self._s = self._d = None

    # --- individual sensors ----------------------------------------------------------------------
    def touch(self, torch_pose) -> Tuple[TouchSample, Contact]:
        c = touch_contact(self.seam, torch_pose, self.touch_cal.roller_radius, self.geometry,
                          s_guess=self._s, d_guess=self._d)
        self._s = c.s
        self._d = c.d_e if c.in_contact else None
        cal = self.touch_cal
        if self._ideal:
            adc = conv.adc_from_touch(c.angle_rotary_1, c.angle_rotary_2, c.d_e, cal)
            # ideal: the exact analogue values with the drivers' range checks
            reading = conv.TouchReading(c.angle_rotary_1, c.angle_rotary_2, c.d_e,
                                        c.in_contact, c.reason)
            if c.in_contact:
                chk = conv.touch_sensor_from_adc(*adc, cal)   # same range checks as the board path
                if not chk.in_range:
                    reading = reading._replace(in_range=False, reason=chk.reason)
        else:
            n = self._noise
            a1, a2, de = c.angle_rotary_1, c.angle_rotary_2, c.d_e
            if n > 0:
                # noise in value units: one count of each pot times a Gaussian in counts (drawn in
                # this order: rotary 1, rotary 2, linear; unrolled, it runs every step)
                gauss = self._gauss
                a1 = a1 + gauss(0.0, n) * cal.rotary_1_gain
                a2 = a2 + gauss(0.0, n) * cal.rotary_2_gain
                de = de + gauss(0.0, n) * cal.linear_gain
            adc = conv.adc_from_touch(a1, a2, de, cal)
            reading = conv.touch_sensor_from_adc(*adc, cal)
        e = conv.tracking_error_from_reading(reading, cal) if reading.in_range else (0.0, 0.0, 0.0)
        return TouchSample(tuple(adc), reading, tuple(e), bool(reading.in_range)), c

    def joints(self, theta, theta_dot, t: float) -> JointSample:
        cal = self.joint_cal
        counts = conv.counts_from_joint_angles(theta, cal)
        if self._ideal:
            r = conv.joint_angles_from_counts(counts, cal)   # for the range check only
            return JointSample(counts, tuple(float(a) for a in theta), tuple(float(v) for v in theta_dot),
                               r.in_range, r.reason)
        r = conv.joint_angles_from_counts(counts, cal)
        if self.estimate_joint_rates and r.in_range:
            rates = self._rates.update(r.angles, t)
        else:
            rates = (0.0, 0.0, 0.0)
        return JointSample(counts, r.angles, tuple(rates), r.in_range, r.reason)

    def encoders(self, wheel_angles) -> EncoderSample:
        cal = self.enc_cal
        ar, al = wheel_angles
        if self._ideal:
            k = cal.ticks_per_rev / (2.0 * math.pi)
            return EncoderSample(ar * k, al * k, cal.ticks_per_rev)
        return EncoderSample(conv.angle_to_ticks(ar, cal), conv.angle_to_ticks(al, cal), cal.ticks_per_rev)

    # --- the suite -------------------------------------------------------------------------------
    def sample(self, t: float, torch_pose, theta, theta_dot, wheel_angles) -> SensorFrame:
        """Sample every sensor at time t; in 'delayed' mode return the frame sampled delay_s ago
        (the oldest available until the line has filled)."""
        touch, contact = self.touch(torch_pose)
        self.last_contact = contact     # the truth at t (the frame may be an older one when delayed)
        frame = SensorFrame(t, touch, self.joints(theta, theta_dot, t), self.encoders(wheel_angles),
                            contact)
        if self.config.mode != 'delayed' or self.config.delay_s == 0.0:
            return frame
        self._queue.append(frame)
        while len(self._queue) > 1 and self._queue[1].t <= t - self.config.delay_s + 1e-9:
            self._queue.popleft()
        return self._queue[0]


def eq48_round_trip(e2: float, e3: float, roller_radius: float) -> Tuple[float, float, float]:
    """Helper for tests: E_T -> (angle_rotary_1, d_e) -> Eq. 48 (wmm_control.errors)."""
    a1, d = conv.touch_from_tracking_error(e3, e2, roller_radius)
    return tracking_error_from_sensor(a1, d, roller_radius)


__all__ = ['SENSOR_MODES', 'Contact', 'TouchSensorGeometry', 'touch_calibration', 'touch_contact',
           'TouchSample', 'JointSample', 'EncoderSample', 'SensorFrame', 'SensorConfig', 'SensorSuite',
           'eq48_round_trip']
