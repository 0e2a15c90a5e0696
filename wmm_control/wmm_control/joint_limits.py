"""Joint soft limits of the arm (ROS-free; issue 14, finding 9).

The joint driver stops publishing past its calibrated limits, and the last in-range sample was used
for up to ``input_timeout_s``: about 0.1 rad of overshoot. The controllers therefore know the limits
themselves (``safety.joint_<i>_min`` / ``_max`` with ``safety.joint_limit_margin``, PARAMETER_SPECS):
the soft limit is the limit moved inward by the margin. Toward a soft limit the commanded rate is cut
so that the command, held for one period dt, cannot cross it (zero at or past it); away from it the
rate is never changed, so a joint that is past its soft limit can always be brought back.
"""
from __future__ import annotations

import math
from typing import Sequence, Tuple


def soft_limits(profile) -> Tuple[Tuple[float, float, float], Tuple[float, float, float]]:
    """(lower, upper) soft limits of (th1, th2, th3) [rad] of a ControlProfile (margin applied)."""
    s = profile.safety
    m = s.joint_limit_margin
    lo = (s.joint_1_min + m, s.joint_2_min + m, s.joint_3_min + m)
    hi = (s.joint_1_max - m, s.joint_2_max - m, s.joint_3_max - m)
    return lo, hi


def limit_rates(theta: Sequence[float], theta_dot: Sequence[float], lo: Sequence[float],
                hi: Sequence[float], dt: float) -> Tuple[Tuple[float, ...], Tuple[int, ...]]:
    """``theta_dot`` with every rate toward a soft limit cut to what one period ``dt`` allows.

    Returns (rates, indices of the joints whose rate was cut). Non-finite inputs pass through
    unchanged (the caller refuses them).
    """
    out = []
    blocked = []
    for i, (th, td) in enumerate(zip(theta, theta_dot)):
        r = td
        if math.isfinite(th) and math.isfinite(td) and dt > 0.0:
            if td > 0.0:
                room = max(0.0, (hi[i] - th) / dt)
                if td > room:
                    r = room
            elif td < 0.0:
                room = min(0.0, (lo[i] - th) / dt)
                if td < room:
                    r = room
        if r != td:
            blocked.append(i)
        out.append(r)
    return tuple(out), tuple(blocked)
