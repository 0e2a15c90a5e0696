"""Resume from rest: a jerk-bounded ramp applied to a controller's command after a stop (ROS-free).

After a safe stop has been cleared (explicit reset, a new weld cycle, or the other controller resuming)
the command must not jump from zero to what the control law asks for (issue 14, finding 2: e2 = 5 cm
gave the arm 0 -> 0.71 rad/s in one step). :class:`ResumeRamp` scales the law's command ``u`` by

    s(tau) = 10 x^3 - 15 x^4 + 6 x^5,   x = tau / T in [0, 1]   (s = 1 for tau >= T)

("smootherstep"), tau the time since the first step after the stop, T = ``ramp_s``. s, s' and s'' are
0 at tau = 0 and s', s'' are 0 at tau = T, so the output starts exactly at rest (first command 0) and
its rate and acceleration are continuous: for a command ``u`` with |u| <= U, |u'| <= U1, |u''| <= U2

    |d/dt (s u)|    <= 1.875 U / T + U1
    |d2/dt2 (s u)|  <= 5.774 U / T^2 + 3.75 U1 / T + U2

(max |s'| = 15/8 at x = 1/2, max |s''| = 10/sqrt(3) at x = (3 -+ sqrt 3)/6); the jerk is bounded the same
way (max |s'''| = 60). The bounds are what :func:`ramp_bounds` returns and the unit tests check.
Scaling (rather than a slew limiter that chases ``u``) keeps the direction of the command vector, so a
joint-rate vector scaled for saturation stays inside its limits and nothing overshoots.
"""
from __future__ import annotations

from typing import Sequence, Tuple

MAX_DS = 15.0 / 8.0             # max s'(x)  (per unit x)
MAX_D2S = 10.0 / 3.0 ** 0.5     # max |s''(x)|
MAX_D3S = 60.0                  # max |s'''(x)| (at x = 0 and x = 1)


def smootherstep(x: float) -> float:
    """s(x) = 10 x^3 - 15 x^4 + 6 x^5 on [0, 1], clamped outside."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


def ramp_bounds(ramp_s: float, u_max: float, u1_max: float = 0.0, u2_max: float = 0.0) -> Tuple[float, float]:
    """(rate bound, acceleration bound) of s(t) u(t) for |u| <= u_max, |u'| <= u1_max, |u''| <= u2_max."""
    rate = MAX_DS * u_max / ramp_s + u1_max
    acc = MAX_D2S * u_max / ramp_s ** 2 + 2.0 * MAX_DS * u1_max / ramp_s + u2_max
    return rate, acc


class ResumeRamp:
    """Scale factor s(t) in [0, 1] for the command after a stop.

    :meth:`stop` at every step with a zero (safe-stop) command; :meth:`scale` at every step with a real
    command (``dt`` = time since the previous step). Before the first :meth:`stop` the ramp is inactive
    (scale 1): the controllers start a run at the control law's command; every resume after a stop ramps.
    """

    def __init__(self, ramp_s: float):
        if not ramp_s > 0.0:
            raise ValueError(f'resume ramp time must be > 0 s, got {ramp_s!r}')
        self.ramp_s = float(ramp_s)
        self._tau = None          # time since the resume; None: not ramping

    @property
    def active(self) -> bool:
        return self._tau is not None

    def stop(self) -> None:
        """A zero command was issued: the next real command starts the ramp from rest."""
        self._tau = -1.0

    def reset(self) -> None:
        """A new run: no ramp (the first command is the control law's)."""
        self._tau = None

    def scale(self, dt: float) -> float:
        """The factor for this step's command (0 at the first step after a stop, 1 once T has passed)."""
        tau = self._tau
        if tau is None:
            return 1.0
        tau = 0.0 if tau < 0.0 else tau + max(dt, 0.0)
        if tau >= self.ramp_s:
            self._tau = None
            return 1.0
        self._tau = tau
        return smootherstep(tau / self.ramp_s)

    def apply(self, u: Sequence[float], dt: float) -> Tuple[float, ...]:
        """``u`` scaled by :meth:`scale`."""
        s = self.scale(dt)
        return tuple(s * x for x in u)
