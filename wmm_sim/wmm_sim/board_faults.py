"""Weld-board faults placed along the seam (ROS-free): ``make sim ARGS="--board-fault KIND@WHERE"``.

A fault is placed by the distance the torch has travelled along the seam since the arc was first
established (the sim's true contact point s_R: the seam's own arc length, not anything the supervisor
computes), so a record that locates a stretch can be checked against where the fault really was.

- ``voltage_drift@START_M:LENGTH_M[:VOLTS]``: from START_M to START_M + LENGTH_M the burning arc reads
  VOLTS (default +6 V: out of the default schedule's voltage window) above its setpoint, then back;
- ``arc_loss@M``: at M the arc goes out with the contactor closed (the power source's ``arc_drop``):
  the board reports the arc lost and keeps it out until the contactor opens.

:func:`parse` turns the text into a :class:`BoardFault` (ValueError naming what is wrong);
:class:`FaultSchedule` applies a list of them to a :class:`~wmm_sim.power_source.PowerSource` once per
step (:meth:`FaultSchedule.apply`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

KINDS = ('voltage_drift', 'arc_loss')
DEFAULT_DRIFT_V = 6.0
USAGE = "'voltage_drift@START_M:LENGTH_M[:VOLTS]' or 'arc_loss@M' (distances along the seam in m)"


@dataclass(frozen=True)
class BoardFault:
    kind: str
    start_m: float              # [m] along the seam from where the arc was first established
    length_m: float = 0.0       # [m] voltage_drift: how long
    volts: float = 0.0          # [V] voltage_drift: the offset

    def text(self) -> str:
        if self.kind == 'arc_loss':
            return f'arc_loss@{self.start_m:g}'
        return f'voltage_drift@{self.start_m:g}:{self.length_m:g}:{self.volts:g}'


def parse(text: str) -> BoardFault:
    """``'voltage_drift@0.10:0.02'`` -> BoardFault; ValueError with the reason and the usage."""
    kind, sep, where = str(text).strip().partition('@')
    if kind not in KINDS or not sep:
        raise ValueError(f'board fault {text!r}: expected {USAGE}')
    parts = where.split(':')
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f'board fault {text!r}: distances must be numbers ({USAGE})') from None
    if not all(math.isfinite(x) for x in nums):
        raise ValueError(f'board fault {text!r}: distances must be finite')
    if kind == 'arc_loss':
        if len(nums) != 1 or nums[0] < 0:
            raise ValueError(f'board fault {text!r}: arc_loss takes one distance M >= 0 (arc_loss@M)')
        return BoardFault(kind, nums[0])
    if len(nums) not in (2, 3) or nums[0] < 0 or nums[1] <= 0:
        raise ValueError(f'board fault {text!r}: voltage_drift takes START_M >= 0 and LENGTH_M > 0 '
                         f'(voltage_drift@START_M:LENGTH_M[:VOLTS])')
    return BoardFault(kind, nums[0], nums[1], nums[2] if len(nums) == 3 else DEFAULT_DRIFT_V)


@dataclass
class FaultSchedule:
    """The faults of one run and where they stand."""

    faults: Sequence[BoardFault]
    origin: Optional[float] = None        # [m] s_R where the arc was first established
    fired: List[bool] = field(default_factory=list)
    distance: float = math.nan            # [m] the last apply()'s distance (nan before the arc)

    def __post_init__(self):
        self.faults = tuple(self.faults)
        self.fired = [False] * len(self.faults)

    @classmethod
    def from_texts(cls, texts: Sequence[str]) -> 'FaultSchedule':
        return cls([parse(t) for t in texts if t])

    def apply(self, power, s_true: float, t: float) -> None:
        """At time ``t`` with the torch's contact point at arc length ``s_true``: set the power source's
        drift and fire the faults whose distance is reached."""
        if self.origin is None:
            if not power.state(t).arc_established:
                return
            self.origin = s_true
        d = self.distance = s_true - self.origin
        offset = 0.0
        for i, f in enumerate(self.faults):
            if f.kind == 'voltage_drift':
                if f.start_m <= d < f.start_m + f.length_m:
                    offset += f.volts
            elif f.kind == 'arc_loss' and not self.fired[i] and d >= f.start_m:
                self.fired[i] = True
                power.inject('arc_drop', t)
        if offset != power.voltage_offset:
            power.set_voltage_offset(offset)


__all__ = ['KINDS', 'BoardFault', 'parse', 'FaultSchedule', 'DEFAULT_DRIFT_V', 'USAGE']
