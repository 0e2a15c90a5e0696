"""At most one event per period of two clocks at once (ROS-free): the weld action's feedback rate.

The weld supervisor's feedback is limited to ``feedback_rate_hz`` in ROS time (sim time in the
simulation) and in wall time: a lockstep sim at 15x real time steps 1500 times a wall second, and a
limit in sim time alone sent the operator 150 feedbacks a second (each a DDS write, ~80 us of the
step, and a line of ``ros2 action send_goal --feedback``). In real time both limits are the same. A
change of key (the cycle's phase) always passes: no phase is missing from the feedback.
"""
from __future__ import annotations

import math

# the wall-clock limit, in periods: the steps' wall times jitter around their stamps in real time (a few
# ms), and a strict limit on both clocks would skip a due feedback to the next step now and then
WALL_SLACK = 0.9


class RateGate:
    """``due(key, t, wall)``: an event now would be the first of ``key``, or at least ``period_s`` of
    ROS time and ``WALL_SLACK * period_s`` of wall time after the last one; ``mark(key, t, wall)``: it
    was sent."""

    def __init__(self, period_s: float):
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f'period_s must be a finite number > 0, got {period_s!r}')
        self.period_s = float(period_s)
        self.key = None
        self._t = -math.inf
        self._wall = -math.inf

    def due(self, key, t: float, wall: float) -> bool:
        if key != self.key:
            return True
        p = self.period_s
        # (ROS time: 1 ns of slack, the stamps' resolution; 0.5 - 0.4 s is less than 0.1 in floats)
        return t - self._t >= p - 1e-9 and wall - self._wall >= WALL_SLACK * p

    def mark(self, key, t: float, wall: float) -> None:
        self.key, self._t, self._wall = key, float(t), float(wall)

    def reset(self) -> None:
        """A new goal: its first event passes."""
        self.key = None
        self._t = self._wall = -math.inf


__all__ = ['RateGate', 'WALL_SLACK']
