"""Platform motion (v_P, w_P) from quantised wheel encoder counts (Eq. 7 inverted).

At the welding speed the wheels turn slowly: v = 7.5 mm/s, r = 25 mm -> 0.3 rad/s, i.e. about 196
counts/s with 4096 counts/rev. Differencing consecutive samples at 1 kHz gives 0 or 1 count per step:
a wheel-speed error up to 1.5 rad/s (38 mm/s in v, five times the speed; test_estimation quantifies
it). Two remedies, both rate independent:

- ``bandwidth = 0``: difference the counts over a fixed *time* window W. The error is bounded by
  one count per W, and the window difference telescopes, so the integral of the error (what the
  torch position sees) stays below one count of wheel travel. But the estimate lags by W/2, and in
  the closed loop (manipulator compensation of the platform motion, sliding surface s2) that lag
  makes a limit cycle at low control rates.
- ``bandwidth > 0`` (default): per wheel, a third-order observer of (angle, speed, acceleration
  bias) with all poles at -bandwidth. Its prediction uses the wheel-space model (platform_model)
  driven by the torques commanded for the period (``set_torque``), so commanded accelerations show up
  without lag; the bias state absorbs disturbances f (Eq. 11-12) and model errors with zero steady
  error for a constant f. The count quantisation (a sawtooth at the tick rate) is far above the
  bandwidth and is filtered out.

Counter resets: a board reset or reconnect makes the accumulated counts jump (issue 14, finding 8).
A change of the counts larger than ``max_wheel_speed`` allows over max(h, JUMP_WINDOW_S) (plus a
count each side of quantisation; the floor on h keeps the stamp jitter of real boards, samples 1 ms
apart with a few counts between them, from looking like a jump) is not trusted:
:meth:`PlatformMotionEstimator.update` restarts the estimator at the new counts (at rest) and raises
:class:`EncoderJump`, which the platform node treats as a fault.
"""
from __future__ import annotations

from collections import deque
from math import exp, isfinite, pi

from .params import ControlProfile, Geometry, Inertia
from .platform_model import wheel_accelerations

TWO_PI = 2.0 * pi


class EncoderJump(ValueError):
    """The counts jumped implausibly (counter reset): the estimator has restarted at the new counts."""


class PlatformMotionEstimator:
    """(v_P, w_P) from accumulated encoder counts. Call ``update`` once per sample.

    g: geometry; window_s: differencing window (bandwidth = 0); bandwidth [rad/s]: observer poles;
    inertia: enables the model prediction from ``set_torque`` (None: constant-acceleration model).
    """

    MAX_GAP_S = 0.5      # a longer gap between samples restarts the observer
    JUMP_WINDOW_S = 0.05  # the count-jump check allows max_wheel_speed over at least this long

    def __init__(self, g: Geometry, window_s: float = 0.2, bandwidth: float = 4.0,
                 inertia: Inertia | None = None, max_wheel_speed: float = 40.0):
        if not (window_s > 0.0 and isfinite(window_s)):
            raise ValueError(f'window_s must be > 0, got {window_s!r}')
        if not (bandwidth >= 0.0 and isfinite(bandwidth)):
            raise ValueError(f'bandwidth must be >= 0, got {bandwidth!r}')
        self.g = g
        self.inertia = inertia
        self.window_s = float(window_s)
        self.bandwidth = float(bandwidth)
        if not max_wheel_speed > 0.0:
            raise ValueError(f'max_wheel_speed must be > 0, got {max_wheel_speed!r}')
        self.max_wheel_speed = float(max_wheel_speed)
        self.reset()

    @classmethod
    def from_profile(cls, profile: ControlProfile) -> 'PlatformMotionEstimator':
        """As the platform controller uses it: profile.estimation's bandwidth/window, with the model
        (feed it the commanded torques with ``set_torque`` after every control step)."""
        est = profile.estimation
        return cls(profile.geometry, window_s=est.window_s, bandwidth=est.bandwidth,
                   inertia=profile.inertia, max_wheel_speed=est.max_wheel_speed)

    def reset(self) -> None:
        self._buf = deque()                 # window mode: (t, right_rad, left_rad)
        self._t = None
        self._last = None                   # (right_rad, left_rad) of the previous sample
        self._x = None                      # observer: [[angle, speed, bias] right, ... left]
        self._tau = (0.0, 0.0)
        self.v = 0.0
        self.w = 0.0

    def set_torque(self, tau_rw: float, tau_lw: float) -> None:
        """Wheel torques applied from now until the next sample (zero-order hold)."""
        if isfinite(tau_rw) and isfinite(tau_lw):
            self._tau = (tau_rw, tau_lw)

    @property
    def wheel_speeds(self):
        """Estimated (w_rw, w_lw) [rad/s]."""
        if self._x is not None:
            return (self._x[0][1], self._x[1][1])
        g = self.g
        return ((self.v + g.b * self.w) / g.r, (self.v - g.b * self.w) / g.r)

    def update(self, right_ticks: int, left_ticks: int, ticks_per_rev: int, t: float):
        """Accumulated counts at time t [s] -> (v_P [m/s], w_P [rad/s]).

        Raises ValueError for non-finite time or counts, time going backwards, ticks_per_rev <= 0.
        """
        try:
            tpr_ok = ticks_per_rev > 0
            finite = isfinite(t + right_ticks + left_ticks)
        except TypeError:
            raise ValueError(f'encoder sample must be numbers: t={t!r}, ticks=({right_ticks!r}, '
                             f'{left_ticks!r}), ticks_per_rev={ticks_per_rev!r}') from None
        if not tpr_ok:
            raise ValueError(f'ticks_per_rev must be > 0, got {ticks_per_rev!r}')
        if not finite:
            raise ValueError(f'non-finite encoder sample: t={t!r}, ticks=({right_ticks!r}, {left_ticks!r})')
        k = TWO_PI / ticks_per_rev
        ar = (right_ticks + 0.5) * k         # centre of the count interval (floor quantisation)
        al = (left_ticks + 0.5) * k
        if self._t is not None:
            if t < self._t:
                raise ValueError(f'encoder time went backwards: {t} < {self._t}')
            if t == self._t:
                return self.v, self.w
            h = t - self._t
            bound = self.max_wheel_speed * max(h, self.JUMP_WINDOW_S) + 2.0 * k   # + a count each side
            dr, dl = ar - self._last[0], al - self._last[1]
            if abs(dr) > bound or abs(dl) > bound:
                self.reset()                                  # restart from rest at the new counts
                self._first(ar, al, t)
                raise EncoderJump(
                    f'encoder counts jump by ({round(dr / k)}, {round(dl / k)}) in {h:.3f} s (more than '
                    f'max_wheel_speed {self.max_wheel_speed:g} rad/s allows over '
                    f'{max(h, self.JUMP_WINDOW_S):.3f} s): counter reset? estimator restarted')
        self._last = (ar, al)
        if self.bandwidth > 0.0:
            wr, wl = self._observe(ar, al, t)
        else:
            wr, wl = self._window(ar, al, t)
        self._t = t
        g = self.g
        self.v = 0.5 * g.r * (wr + wl)
        self.w = 0.5 * g.r * (wr - wl) / g.b
        return self.v, self.w

    def _first(self, ar, al, t):
        """Take the sample at t as the start of a fresh estimate (at rest)."""
        self._last = (ar, al)
        self._t = t
        if self.bandwidth > 0.0:
            self._x = [[ar, 0.0, 0.0], [al, 0.0, 0.0]]
        else:
            self._buf.append((t, ar, al))

    def _window(self, ar, al, t):
        buf = self._buf
        buf.append((t, ar, al))
        lo = t - self.window_s
        while len(buf) > 2 and buf[1][0] <= lo:
            buf.popleft()
        if len(buf) < 2:
            return self.wheel_speeds
        t0, r0, l0 = buf[0]
        span = t - t0
        return ((ar - r0) / span, (al - l0) / span)

    def _observe(self, right, left, t):
        x = self._x
        if x is None or t - self._t > self.MAX_GAP_S:
            # (re)start: at rest is the only safe guess of the speed
            self._x = [[right, 0.0, 0.0], [left, 0.0, 0.0]]
            return (0.0, 0.0)
        h = t - self._t
        # discrete pole placement (alpha-beta-gamma form): all three poles of the error dynamics at
        # z = exp(-bandwidth h), stable for any sample period (1 kHz .. 50 Hz and jitter)
        z = exp(-self.bandwidth * h)
        ga = 0.5 * (1.0 - z) ** 3
        al = 1.0 - z * z * z
        be = 2.0 - 3.0 * z + z * z * z - ga
        g1, g2, g3 = al, be / h, 2.0 * ga / (h * h)
        if self.inertia is not None:
            a = wheel_accelerations(self._tau, (x[0][1], x[1][1]), self.g, self.inertia)
        else:
            a = (0.0, 0.0)
        for i, meas in ((0, right), (1, left)):
            phi, om, bias = x[i]
            acc = a[i] + bias
            # predict over h with the held acceleration, then correct with the count innovation
            phi += h * om + 0.5 * h * h * acc
            om += h * acc
            eps = meas - phi
            x[i] = [phi + g1 * eps, om + g2 * eps, bias + g3 * eps]
        return (x[0][1], x[1][1])
