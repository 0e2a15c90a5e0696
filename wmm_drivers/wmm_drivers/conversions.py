"""Raw board values -> calibrated SI quantities (ROS-free). Shared by the drivers and the simulation.

The simulation (``wmm_sim.sensors``, ``wmm_sim.closed_loop``, the sim node) and the board emulators use
the *same* functions, so the sim publishes exactly what the drivers would publish from the same counts.

Touch sensor (paper Fig. 6/7, Eq. 48; geometry in doc/ARCHITECTURE.md):
    angle_rotary_1 = angle(O1E, O1O3)       rotary pot at O1
    d_e                                      linear pot (roller slider along the torch lateral axis)
    angle_rotary_2                           rotary pot of the spring-loaded roller arm (contact check)
    e3 = angle_rotary_1 - pi/2,  e1 = -r_r sin e3,  e2 = d_e + r_r cos e3          (Eq. 48)
Each pot is linear: value = offset + gain * count. A count at an ADC rail (0 or adc_max: open or
shorted wiper) or a value outside its calibrated range gives ``in_range = False`` with a reason, and
:func:`tracking_error_from_reading` then returns zeros, to be published with ``valid = False`` so the
controllers never chase a reading taken without contact.

Wheel encoders (Eq. 2-7): accumulated ticks -> wheel angles -> wheel speeds (w_rw, w_lw) and the
unicycle odometry through ``wmm_control.kinematics.body_velocity``.

Joint angle sensors: absolute encoder counts -> th1..th3 (relative joint angles) and rates estimated
by a least-squares slope over a short window (robust to quantisation).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Deque, NamedTuple, Optional, Sequence, Tuple

HALF_PI = 0.5 * math.pi


# ------------------------------------------------------------------------------------------------
# Touch sensor
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TouchSensorCalibration:
    """Calibration of the touch-sensor board's three potentiometers (value = offset + gain * count).

    Defaults: 12-bit ADC; rotary pot 1 spans pi/2 +- 60 deg (valid +- 50 deg); the linear pot spans
    d_e in [-r_r - 25 mm, -r_r + 25 mm] (at zero error d_e = -r_r, Eq. 48 with e2 = e3 = 0); the
    roller arm pot spans +- 30 deg and the roller is in contact while it is within +- 20 deg (beyond,
    the arm sits at its spring end stop: no wall). ``roller_radius`` r_r is calibrated (ERRATA: Table 2
    gives r_r = -e1 / sin e3 = 15.45 mm).
    """

    adc_max: int = 4095
    rotary_1_offset: float = HALF_PI - math.radians(60.0)        # [rad] at count 0
    rotary_1_gain: float = math.radians(120.0) / 4095            # [rad/count]
    rotary_2_offset: float = -math.radians(30.0)                 # [rad]
    rotary_2_gain: float = math.radians(60.0) / 4095             # [rad/count]
    linear_offset: float = -0.01545 - 0.025                      # [m] d_e at count 0
    linear_gain: float = 0.050 / 4095                            # [m/count]
    roller_radius: float = 0.01545                               # [m] r_r of Eq. 48
    rotary_1_range: Tuple[float, float] = (HALF_PI - math.radians(50.0), HALF_PI + math.radians(50.0))
    linear_range: Tuple[float, float] = (-0.01545 - 0.023, -0.01545 + 0.023)
    contact_range: Tuple[float, float] = (-math.radians(20.0), math.radians(20.0))  # rotary pot 2 [rad]

    def __post_init__(self):
        validate_touch_calibration(self)


def validate_touch_calibration(cal: TouchSensorCalibration) -> None:
    """Raise ``ValueError`` naming the first bad field (finite, positive gains/radius, ordered ranges)."""
    if not isinstance(cal.adc_max, int) or not 1 <= cal.adc_max <= 65535:
        raise ValueError(f'adc_max must be an integer in 1..65535, got {cal.adc_max!r}')
    for name in ('rotary_1_offset', 'rotary_1_gain', 'rotary_2_offset', 'rotary_2_gain',
                 'linear_offset', 'linear_gain', 'roller_radius'):
        v = getattr(cal, name)
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f'{name} must be a finite number, got {v!r}')
    for name in ('rotary_1_gain', 'rotary_2_gain', 'linear_gain', 'roller_radius'):
        if getattr(cal, name) == 0.0 or (name == 'roller_radius' and cal.roller_radius <= 0.0):
            raise ValueError(f'{name} must be non-zero (roller_radius > 0), got {getattr(cal, name)!r}')
    for name in ('rotary_1_range', 'linear_range', 'contact_range'):
        lo, hi = getattr(cal, name)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f'{name} must be (low, high) with low < high, got {(lo, hi)!r}')


class TouchReading(NamedTuple):
    """Calibrated touch-sensor sample; ``in_range`` False -> ``reason`` says why (never chase it)."""

    angle_rotary_1: float    # [rad] angle(O1E, O1O3)
    angle_rotary_2: float    # [rad] roller arm deflection
    displacement: float      # [m]   d_e
    in_range: bool
    reason: str              # '' when in range


def _pot_value(count, offset: float, gain: float, adc_max: int, label: str):
    """(value, problem) of one pot count; the problem is '' for a usable count."""
    if isinstance(count, bool) or not isinstance(count, (int, float)) or not math.isfinite(count):
        return float('nan'), f'{label} count {count!r} is not a number'
    if count < 0 or count > adc_max:
        return float('nan'), f'{label} count {count} outside 0..{adc_max}'
    value = offset + gain * float(count)
    if count == 0 or count == adc_max:
        return value, f'{label} at ADC rail ({int(count)}): open or shorted wiper'
    return value, ''


def touch_sensor_from_adc(adc_rot1, adc_rot2, adc_lin, cal: TouchSensorCalibration) -> TouchReading:
    """Three ADC counts -> :class:`TouchReading` (angles, d_e, in_range, reason). Never raises."""
    a1, p1 = _pot_value(adc_rot1, cal.rotary_1_offset, cal.rotary_1_gain, cal.adc_max, 'rotary pot 1')
    a2, p2 = _pot_value(adc_rot2, cal.rotary_2_offset, cal.rotary_2_gain, cal.adc_max, 'rotary pot 2')
    d, p3 = _pot_value(adc_lin, cal.linear_offset, cal.linear_gain, cal.adc_max, 'linear pot')
    problems = [p for p in (p1, p2, p3) if p]
    if not p1 and not cal.rotary_1_range[0] <= a1 <= cal.rotary_1_range[1]:
        problems.append(f'rotary pot 1 angle {math.degrees(a1):.1f} deg outside calibrated range')
    if not p3 and not cal.linear_range[0] <= d <= cal.linear_range[1]:
        problems.append(f'linear pot d_e {d * 1e3:.2f} mm outside calibrated range')
    if not p2 and not cal.contact_range[0] <= a2 <= cal.contact_range[1]:
        problems.append(f'roller arm at {math.degrees(a2):.1f} deg: no contact with the seam wall')
    return TouchReading(a1, a2, d, not problems, '; '.join(problems))


def _eq48(angle_rotary_1: float, displacement: float, roller_radius: float) -> Tuple[float, float, float]:
    """Eq. 48 through wmm_control.errors (one implementation of the maths in the project)."""
    from wmm_control.errors import tracking_error_from_sensor
    out = tracking_error_from_sensor(angle_rotary_1, displacement, roller_radius)
    if hasattr(out, 'e1'):
        return float(out.e1), float(out.e2), float(out.e3)
    e1, e2, e3 = out
    return float(e1), float(e2), float(e3)


def tracking_error_from_reading(reading: TouchReading, cal: TouchSensorCalibration) -> Tuple[float, float, float]:
    """E_T = (e1, e2, e3) [m, m, rad] by Eq. 48; zeros for an out-of-range reading.

    Publish the result with ``valid = reading.in_range``: an invalid reading gives (0, 0, 0) so that
    nothing downstream can act on a value measured without contact.
    """
    if not reading.in_range:
        return 0.0, 0.0, 0.0
    return _eq48(reading.angle_rotary_1, reading.displacement, cal.roller_radius)


def adc_from_touch(angle1: float, angle2: float, displacement: float,
                   cal: TouchSensorCalibration) -> Tuple[int, int, int]:
    """Inverse of :func:`touch_sensor_from_adc`: (rotary 1, rotary 2, linear) counts, rounded to the
    nearest count and clipped to 0..adc_max (a rail count then reads as out of range). NaN -> rail 0."""
    def count(value: float, offset: float, gain: float) -> int:
        if not math.isfinite(value):
            return 0
        c = round((value - offset) / gain)
        return int(min(max(c, 0), cal.adc_max))
    return (count(angle1, cal.rotary_1_offset, cal.rotary_1_gain),
            count(angle2, cal.rotary_2_offset, cal.rotary_2_gain),
            count(displacement, cal.linear_offset, cal.linear_gain))


def touch_from_tracking_error(e3: float, e2: float, roller_radius: float) -> Tuple[float, float]:
    """(angle_rotary_1, d_e) of a sensor in contact with tracking error (e2, e3): inverse of Eq. 48
    (e1 = -r_r sin e3 is then implied by the geometry), via wmm_control.errors."""
    from wmm_control.errors import sensor_from_tracking_error
    a1, d = sensor_from_tracking_error(e2, e3, roller_radius)
    return float(a1), float(d)


# ------------------------------------------------------------------------------------------------
# Counter / clock unwrapping (board counters are fixed-width and wrap)
# ------------------------------------------------------------------------------------------------
class Unwrapper:
    """Turns a wrapping ``bits``-wide counter (signed or unsigned) into an unbounded integer."""

    def __init__(self, bits: int = 32):
        self.modulus = 1 << bits
        self._last_raw: Optional[int] = None
        self.value = 0

    def reset(self) -> None:
        self._last_raw = None
        self.value = 0

    def update(self, raw: int) -> int:
        raw = int(raw) % self.modulus
        if self._last_raw is None:
            half = self.modulus // 2
            self.value = raw - self.modulus if raw >= half else raw  # first sample read as signed
        else:
            delta = (raw - self._last_raw) % self.modulus
            if delta >= self.modulus // 2:
                delta -= self.modulus
            self.value += delta
        self._last_raw = raw
        return self.value


# ------------------------------------------------------------------------------------------------
# Wheel encoders and odometry (Eq. 2-7)
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EncoderCalibration:
    """Wheel encoders and the wheel geometry the odometry needs (Table 1: r = 0.025 m, b = 0.105 m).

    ``right_sign``/``left_sign`` = +1 or -1 make forward wheel rotation count positive.
    ``speed_window_s``: wheel speeds are tick differences over this window (quantisation: at 7.5 mm/s
    a 25 mm wheel turns 0.3 rad/s, ~200 ticks/s with 4096 ticks/rev, so 1-2 ticks per 10 ms sample).
    """

    ticks_per_rev: int = 4096
    wheel_radius: float = 0.025      # r [m]
    half_track: float = 0.105        # b [m]
    right_sign: int = 1
    left_sign: int = 1
    speed_window_s: float = 0.05

    def __post_init__(self):
        if not isinstance(self.ticks_per_rev, int) or self.ticks_per_rev <= 0:
            raise ValueError(f'ticks_per_rev must be a positive integer, got {self.ticks_per_rev!r}')
        for name in ('wheel_radius', 'half_track', 'speed_window_s'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a positive finite number, got {v!r}')
        if self.right_sign not in (1, -1) or self.left_sign not in (1, -1):
            raise ValueError('right_sign and left_sign must be +1 or -1')

    @property
    def rad_per_tick(self) -> float:
        return 2.0 * math.pi / self.ticks_per_rev


def ticks_to_angle(ticks: int, cal: EncoderCalibration) -> float:
    """Accumulated ticks -> wheel angle [rad]."""
    return ticks * cal.rad_per_tick


def angle_to_ticks(angle: float, cal: EncoderCalibration) -> int:
    """Wheel angle [rad] -> accumulated ticks (floor: an encoder counts whole edges)."""
    return int(math.floor(angle / cal.rad_per_tick))


def _body_velocity(w_rw: float, w_lw: float, cal: EncoderCalibration) -> Tuple[float, float]:
    """(v, w) from wheel speeds by Eq. 7 inverted, via wmm_control.kinematics.body_velocity."""
    from wmm_control.kinematics import body_velocity
    v, w = body_velocity(w_rw, w_lw, _WheelGeometry(cal.wheel_radius, cal.half_track))
    return float(v), float(w)


class _WheelGeometry(NamedTuple):
    """The two fields of wmm_control.params.Geometry that Eq. 7 needs (r, b)."""

    r: float
    b: float


class Pose2D(NamedTuple):
    x: float      # X_P [m]
    y: float      # Y_P [m]
    phi: float    # Phi_P [rad] (unwrapped)


class Twist2D(NamedTuple):
    v: float      # v_P [m/s]
    w: float      # w_P [rad/s]
    right_speed: float   # omega_rw [rad/s]
    left_speed: float    # omega_lw [rad/s]


class OdometryIntegrator:
    """Platform pose from accumulated wheel ticks (Eq. 2-7).

    Per sample the wheel angle increments (d phi_r, d phi_l) map through Eq. 7 inverted to the
    arc length ds and heading change dPhi (``body_velocity`` is linear, so it maps increments too);
    the pose advances along the arc with the midpoint heading (exact for constant curvature).
    Speeds: tick differences over ``cal.speed_window_s``.
    """

    def __init__(self, cal: EncoderCalibration, pose: Pose2D = Pose2D(0.0, 0.0, 0.0)):
        self.cal = cal
        self.pose = pose
        self._last: Optional[Tuple[int, int, float]] = None
        self._history: Deque[Tuple[float, int, int]] = deque()
        self.twist = Twist2D(0.0, 0.0, 0.0, 0.0)

    def reset(self, pose: Pose2D = Pose2D(0.0, 0.0, 0.0)) -> None:
        self.pose = pose
        self._last = None
        self._history.clear()
        self.twist = Twist2D(0.0, 0.0, 0.0, 0.0)

    def update(self, right_ticks: int, left_ticks: int, t: float) -> Tuple[Pose2D, Twist2D]:
        """Feed one sample (accumulated, forward-positive ticks; time t [s], increasing)."""
        cal = self.cal
        if self._last is not None and t <= self._last[2]:
            return self.pose, self.twist  # duplicate or out-of-order sample: ignore
        if self._last is not None:
            dphi_r = (right_ticks - self._last[0]) * cal.rad_per_tick
            dphi_l = (left_ticks - self._last[1]) * cal.rad_per_tick
            ds, dth = _body_velocity(dphi_r, dphi_l, cal)
            x, y, phi = self.pose
            mid = phi + 0.5 * dth
            self.pose = Pose2D(x + ds * math.cos(mid), y + ds * math.sin(mid), phi + dth)
        self._last = (right_ticks, left_ticks, t)
        self._history.append((t, right_ticks, left_ticks))
        while len(self._history) > 2 and t - self._history[1][0] >= cal.speed_window_s:
            self._history.popleft()
        t0, r0, l0 = self._history[0]
        if t > t0:
            wr = (right_ticks - r0) * cal.rad_per_tick / (t - t0)
            wl = (left_ticks - l0) * cal.rad_per_tick / (t - t0)
            v, w = _body_velocity(wr, wl, cal)
            self.twist = Twist2D(v, w, wr, wl)
        return self.pose, self.twist


# ------------------------------------------------------------------------------------------------
# Joint angle sensors
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointSensorCalibration:
    """Absolute joint encoders of th1..th3: angle_i = offset_i + gain_i * count_i (relative joint angles).

    Defaults: 14-bit absolute encoders (counts 0..16383 per revolution) centred on 0 rad, and joint
    limits wide enough for the good posture (pi/4, pi/2, -pi/4) and its neighbourhood.
    """

    counts_max: int = 16383
    offset: Tuple[float, float, float] = (-math.pi, -math.pi, -math.pi)
    gain: Tuple[float, float, float] = (2 * math.pi / 16384,) * 3
    angle_min: Tuple[float, float, float] = (-math.pi / 2, 0.05, -math.pi + 0.05)
    angle_max: Tuple[float, float, float] = (math.pi, math.pi - 0.05, math.pi / 2)
    rate_window_s: float = 0.05

    def __post_init__(self):
        if not isinstance(self.counts_max, int) or not 1 <= self.counts_max <= 0xFFFFFFFF:
            raise ValueError(f'counts_max must be a positive integer, got {self.counts_max!r}')
        for name in ('offset', 'gain', 'angle_min', 'angle_max'):
            v = getattr(self, name)
            if len(v) != 3 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
                raise ValueError(f'{name} must be 3 finite numbers, got {v!r}')
        if any(g == 0 for g in self.gain):
            raise ValueError(f'gain must be non-zero, got {self.gain!r}')
        if any(lo >= hi for lo, hi in zip(self.angle_min, self.angle_max)):
            raise ValueError('angle_min must be below angle_max for every joint')
        if not (math.isfinite(self.rate_window_s) and self.rate_window_s > 0):
            raise ValueError(f'rate_window_s must be positive, got {self.rate_window_s!r}')


class JointReading(NamedTuple):
    angles: Tuple[float, float, float]    # [rad] th1, th2, th3
    in_range: bool
    reason: str


def joint_angles_from_counts(counts: Sequence[int], cal: JointSensorCalibration) -> JointReading:
    """Encoder counts -> th1..th3 with a range check (never raises)."""
    angles, problems = [], []
    for i, c in enumerate(counts):
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c) \
                or not 0 <= c <= cal.counts_max:
            angles.append(float('nan'))
            problems.append(f'joint_{i + 1} count {c!r} outside 0..{cal.counts_max}')
            continue
        a = cal.offset[i] + cal.gain[i] * float(c)
        angles.append(a)
        if not cal.angle_min[i] <= a <= cal.angle_max[i]:
            problems.append(f'joint_{i + 1} angle {math.degrees(a):.1f} deg outside its limits')
    if len(angles) != 3:
        return JointReading((float('nan'),) * 3, False, f'expected 3 joint counts, got {len(angles)}')
    return JointReading(tuple(angles), not problems, '; '.join(problems))


def counts_from_joint_angles(angles: Sequence[float], cal: JointSensorCalibration) -> Tuple[int, int, int]:
    """Inverse of :func:`joint_angles_from_counts` (nearest count, clipped)."""
    out = []
    for i, a in enumerate(angles):
        c = round((a - cal.offset[i]) / cal.gain[i]) if math.isfinite(a) else 0
        out.append(int(min(max(c, 0), cal.counts_max)))
    return tuple(out)


class JointRateEstimator:
    """th' by a least-squares slope over the samples of the last ``window_s`` seconds.

    A plain two-point difference of quantised angles jumps by one count per sample; the slope over
    a window averages the quantisation down and lags by ~window/2 only.
    """

    def __init__(self, window_s: float = 0.05, n_joints: int = 3):
        if not (math.isfinite(window_s) and window_s > 0):
            raise ValueError(f'window_s must be positive, got {window_s!r}')
        self.window_s = window_s
        self.n = n_joints
        self._samples: Deque[Tuple[float, Tuple[float, ...]]] = deque()

    def reset(self) -> None:
        self._samples.clear()

    def update(self, angles: Sequence[float], t: float) -> Tuple[float, ...]:
        """Add a sample at time t [s]; returns the rates [rad/s] (zeros until two samples)."""
        if self._samples and t <= self._samples[-1][0]:
            return self.rates()
        self._samples.append((t, tuple(float(a) for a in angles)))
        while len(self._samples) > 2 and t - self._samples[0][0] > self.window_s:
            self._samples.popleft()
        return self.rates()

    def rates(self) -> Tuple[float, ...]:
        n = len(self._samples)
        if n < 2:
            return (0.0,) * self.n
        tm = sum(s[0] for s in self._samples) / n
        stt = sum((s[0] - tm) ** 2 for s in self._samples)
        if stt <= 0.0:
            return (0.0,) * self.n
        out = []
        for j in range(self.n):
            am = sum(s[1][j] for s in self._samples) / n
            out.append(sum((s[0] - tm) * (s[1][j] - am) for s in self._samples) / stt)
        return tuple(out)


# ------------------------------------------------------------------------------------------------
# Board clock -> host (ROS) time
# ------------------------------------------------------------------------------------------------
class DeviceClockMapper:
    """Maps a board's device time to host (ROS) time, so a sample is stamped when it was *taken*.

    Sample k is taken at device time s_k [s] (``device_time_us`` unwrapped) and read by the host at
    host time r_k [s]: r_k - s_k = o + n_k, with o the offset between the two clocks and n_k the noise
    of the reading: the transport delay (USB, scheduling; >= 0, with a long tail under load) and, when
    the host clock is a simulation's /clock, its steps and stalls (which make n_k negative). The offset
    is estimated robustly as the median over a sliding window of W = ``window_s`` seconds of device time,
    and the stamp is the device time on the host clock:

        o_k = median{ r_i - s_i : s_k - W < s_i <= s_k },      t_k = s_k + o_k,  clipped to r_k +- L

    - the stamps are spaced as the board sampled, whatever the delays: late samples (up to half of the
      window) and a host clock that stalls and jumps move o_k by (almost) nothing; clock drift between
      board and host is followed within the window (100 ppm x 1 s = 0.1 ms);
    - the constant bias of the stamps is the median delay (0.1-1 ms on USB); a stamp is never more than
      L = ``max_error_s`` away from its receive time (bounds the error right after a change of regime)
      and never goes back in time;
    - a board reset restarts the estimate -- device time going back, or jumping ahead of the host clock
      by more than ``jump_tolerance_s`` (a reset after the 32-bit microsecond clock's half range, 35.8
      min, unwraps as a jump forward; a host clock that stood still for longer, e.g. a paused
      simulation, looks the same and is handled the same) -- and :meth:`update` reports it (``reset``) so the caller restarts
      whatever integrates over device time; a host clock going back (a restarted simulation) restarts
      the estimate too.
    """

    def __init__(self, window_s: float = 1.0, max_error_s: float = 0.1, jump_tolerance_s: float = 1.0):
        for name, v in (('window_s', window_s), ('max_error_s', max_error_s), ('jump_tolerance_s', jump_tolerance_s)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a positive number, got {v!r}')
        self.window_s = float(window_s)
        self.max_error_s = float(max_error_s)
        self.jump_tolerance_s = float(jump_tolerance_s)
        self.resets = 0
        self.reset()

    def reset(self, keep_floor: bool = False) -> None:
        """Restart the estimate; ``keep_floor``: the next stamps still never go back behind the last one
        (a caller that restarts its device-time unwrapping after a board reset)."""
        last_t = self._last_t if keep_floor and hasattr(self, '_last_t') else None
        self._window: Deque[Tuple[float, float]] = deque()   # (s_i, r_i - s_i) in arrival order
        self._sorted: list = []                              # the r_i - s_i of the window, sorted
        self._last_s: Optional[float] = None
        self._last_r: Optional[float] = None
        self._last_t: Optional[float] = last_t

    @property
    def offset(self) -> Optional[float]:
        """Current estimate o_k [s] (host time - device time), None before the first sample."""
        v = self._sorted
        if not v:
            return None
        n = len(v)
        return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])

    def update(self, device_s: float, host_s: float) -> Tuple[float, bool]:
        """Feed one sample (device time s_k, host receive time r_k, both [s]) -> (t_k [s], reset).

        ``reset`` is True when the board's clock restarted (the estimate restarted from this sample)."""
        from bisect import bisect_left, insort
        floor = self._last_t                     # stamps never go back, also across a board reset ...
        reset = False
        if self._last_r is not None and host_s < self._last_r - self.max_error_s:
            self.reset()                         # ... unless the host clock went back (a restarted simulation)
            floor = None
        elif self._last_s is not None and (
                device_s < self._last_s
                or (device_s - self._last_s) - (host_s - self._last_r) > self.jump_tolerance_s):
            reset = True
            self.resets += 1
            self.reset()
        d = host_s - device_s
        self._window.append((device_s, d))
        insort(self._sorted, d)
        while self._window[0][0] <= device_s - self.window_s:
            _, old = self._window.popleft()
            del self._sorted[bisect_left(self._sorted, old)]
        t = device_s + self.offset
        t = min(max(t, host_s - self.max_error_s), host_s + self.max_error_s)
        if floor is not None and t < floor:
            t = floor
        self._last_s, self._last_r, self._last_t = device_s, host_s, t
        return t, reset


# ------------------------------------------------------------------------------------------------
# Weld board (power source I/O): read-back counts -> amperes / volts; the host's weld output policy
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WeldCalibration:
    """Read-back of the weld board: current shunt amplifier and arc-voltage divider, both linear on a
    12-bit ADC (value = offset + gain * count). Defaults: 0.125 A/count (512 A full scale), 0.02 V/count
    (81.9 V full scale, above the power source's open-circuit voltage)."""

    current_gain: float = 0.125      # [A/count]
    current_offset: float = 0.0      # [A] at count 0
    voltage_gain: float = 0.02       # [V/count]
    voltage_offset: float = 0.0      # [V] at count 0
    adc_max: int = 4095

    def __post_init__(self):
        for name in ('current_gain', 'voltage_gain'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a positive finite number, got {v!r}')
        for name in ('current_offset', 'voltage_offset'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f'{name} must be a finite number, got {v!r}')
        if not isinstance(self.adc_max, int) or not 1 <= self.adc_max <= 65535:
            raise ValueError(f'adc_max must be an integer in 1..65535, got {self.adc_max!r}')


class WeldReading(NamedTuple):
    """One weld-board sample in SI units (what ``/wmm/weld/state`` carries)."""

    gas_on: bool               # gas valve open (relay state reported by the board)
    arc_on: bool               # arc contactor closed
    arc_established: bool      # the power source's "arc established" input
    gas_flow: bool             # the gas flow switch
    current: float             # [A] (0 when not valid)
    voltage: float             # [V] (0 when not valid)
    valid: bool                # false: the read-back is out of range (current/voltage set to 0)
    board_fault: bool          # the board latched a fault (arc lost with the contactor closed)
    watchdog: bool             # the board's watchdog dropped arc and gas (no command in time)
    reason: str = ''           # why not valid


def weld_reading_from_sample(outputs: int, inputs: int, current_adc: int, voltage_adc: int, adc_max: int,
                             flags: int, cal: WeldCalibration) -> WeldReading:
    """A ``protocol.WeldSample``'s fields -> :class:`WeldReading` (the weld driver and the sim use this)."""
    reason = ''
    if adc_max != cal.adc_max:
        reason = f'board ADC full scale {adc_max} != calibration.adc_max {cal.adc_max}'
    elif not (0 <= current_adc <= cal.adc_max and 0 <= voltage_adc <= cal.adc_max):
        reason = f'read-back count out of range (current {current_adc}, voltage {voltage_adc})'
    current = cal.current_offset + cal.current_gain * current_adc
    voltage = cal.voltage_offset + cal.voltage_gain * voltage_adc
    if not (math.isfinite(current) and math.isfinite(voltage)):
        reason = reason or 'read-back not finite'
    valid = not reason
    return WeldReading(bool(outputs & 0x01), bool(outputs & 0x02), bool(inputs & 0x01), bool(inputs & 0x02),
                       current if valid else 0.0, voltage if valid else 0.0, valid,
                       bool(flags & 0x04), bool(flags & 0x01), reason)


def adc_from_weld(current: float, voltage: float, cal: WeldCalibration) -> Tuple[int, int]:
    """Inverse of the read-back calibration (the emulator and the sim): counts, rounded and clamped."""
    def count(value, offset, gain):
        return int(min(max(round((value - offset) / gain), 0), cal.adc_max))
    return (count(current, cal.current_offset, cal.current_gain),
            count(voltage, cal.voltage_offset, cal.voltage_gain))


class WeldOutputs(NamedTuple):
    gas_on: bool
    arc_on: bool
    reason: str                # '' when the outputs follow the command; else why they are held off


MAX_CURRENT_SETPOINT_A = 1500.0
MAX_VOLTAGE_SETPOINT_V = 60.0


def weld_setpoints(current_a: float, voltage_v: float) -> Tuple[float, float]:
    """The (current, voltage) setpoints to send to the power source: each finite and within [0, the
    largest a power source takes], else 0 (= the power source keeps its own setting)."""
    def ok(v, hi):
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        return float(v) if number and math.isfinite(v) and 0.0 <= v <= hi else 0.0
    return ok(current_a, MAX_CURRENT_SETPOINT_A), ok(voltage_v, MAX_VOLTAGE_SETPOINT_V)


class WeldCommandGate:
    """The host's weld output policy, ROS-free: what the gas valve and arc contactor should be given the
    commands seen so far. Used by ``weld_driver`` (on the wall clock) and by the sim (the same rules).

    - no command yet, or none for ``timeout_s`` (stale) -> both off;
    - e-stop active -> both off;
    - after any of these ("latched": the weld was interrupted) the outputs stay off until a command with
      ``arc_on = false`` arrives (re-arm), so a stream that resumes with ``arc_on = true`` -- a
      supervisor restarted mid-weld, an e-stop released -- never re-strikes the arc by itself;
    - :meth:`latch` forces the same from outside (deactivate, port lost).
    """

    def __init__(self, timeout_s: float = 0.5):
        self.timeout_s = float(timeout_s)
        self._gas = self._arc = False
        self._last: Optional[float] = None
        self._estop = False
        self.latched = 'no command yet'
        self.commands = 0
        self.stale_events = 0

    def command(self, gas_on: bool, arc_on: bool, now: float) -> None:
        self.commands += 1
        self._gas, self._arc = bool(gas_on), bool(arc_on)
        self._last = now
        if self.latched and not self._arc and not self._estop:
            self.latched = ''            # re-armed: outputs follow the commands again

    def set_estop(self, active: bool) -> None:
        self._estop = bool(active)
        if self._estop:
            self.latched = 'e-stop'

    @property
    def estop(self) -> bool:
        return self._estop

    @property
    def last_command(self) -> Tuple[bool, bool]:
        """(gas_on, arc_on) of the latest command (False, False before any)."""
        return self._gas, self._arc

    def latch(self, reason: str) -> None:
        self.latched = reason

    def age(self, now: float) -> Optional[float]:
        return None if self._last is None else now - self._last

    def outputs(self, now: float) -> WeldOutputs:
        if self._estop:
            return WeldOutputs(False, False, 'e-stop active')
        stale = self._last is not None and now - self._last > self.timeout_s
        if stale and self.latched != 'stale':
            self.latched = 'stale'
            self.stale_events += 1
        if not self.latched:
            return WeldOutputs(self._gas, self._arc, '')
        if self._last is None:
            return WeldOutputs(False, False, 'no weld command yet')
        cause = {'stale': f'no weld command for more than {self.timeout_s:g} s',
                 'no command yet': 'the weld commands started with arc_on = true'}.get(self.latched, self.latched)
        if stale:
            return WeldOutputs(False, False, cause)
        return WeldOutputs(False, False, f'{cause}: off until a command with arc_on = false re-arms')
