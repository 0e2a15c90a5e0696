"""The seam's end versus a lost contact, from the calibrated touch-sensor readings (ROS-free).

Physical reasoning (doc/derivation.md, "The seam's end"): the roller is kept on the seam wall by the
spring of its roller arm (rotary pot 2); the slider (linear pot, d_e) and the sensor arm (rotary pot
1) follow the wall through the roller.

- **Seam end.** The wall ends under a roller that was tracking it: the roller runs round the wall's end
  edge and the spring swings the roller arm past its contact window towards the side the wall was on
  (+, the same sign as a wall beyond the slider's reach). At that first sample the slider and the
  sensor arm are still where the wall held them, inside their calibrated ranges.
- **Contact lost mid-seam.** The wall runs away from the sensor (the torch strays, the seam bends
  beyond the sensor's travel): the slider or the sensor arm reaches its end stop, outside its
  calibrated range, when (or before) the roller arm leaves its window; or the roller arm swings the
  other way (-, the wall pushed the slider to its inner stop).

So the FIRST sample out of contact decides, and the decision is latched until contact returns
(:class:`SeamEndDetector`): roller arm beyond the + edge of its window with the slider and the sensor
arm inside their ranges = the seam's end; anything else = contact lost. When the seam's expected
length is known (the sim's seam, a goal's length), an end signature well before it (more than
``tolerance`` short) is a lost contact too (e.g. a gap in the wall), never a reason to stop welding
quietly.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional, Tuple

CONTACT = 'contact'
SEAM_END = 'seam_end'
LOST = 'lost'


class TouchState(NamedTuple):
    status: str      # CONTACT, SEAM_END or LOST
    reason: str      # '' in contact


def _within(v: float, rng: Tuple[float, float]) -> bool:
    return math.isfinite(v) and rng[0] <= v <= rng[1]


def classify_touch(reading, rotary_1_range: Tuple[float, float], linear_range: Tuple[float, float],
                   contact_range: Tuple[float, float], distance: Optional[float] = None,
                   expected_length: float = 0.0, tolerance: float = 0.02) -> TouchState:
    """One sample: ``reading`` has ``angle_rotary_1`` [rad], ``angle_rotary_2`` [rad],
    ``displacement`` [m] and ``in_range`` (a wmm_drivers ``TouchReading``); the ranges are the
    calibration's (``TouchSensorCalibration``). ``distance`` [m] along the seam and the seam's
    ``expected_length`` [m] (0 = unknown) gate the end signature."""
    if reading.in_range:
        return TouchState(CONTACT, '')
    a1, a2, d = (float(v) for v in (reading.angle_rotary_1, reading.angle_rotary_2,
                                    reading.displacement))
    slider_ok = _within(d, linear_range)
    arm_ok = _within(a1, rotary_1_range)
    swung_out = math.isfinite(a2) and a2 > contact_range[1]
    if not (slider_ok and arm_ok and swung_out):
        what = []
        if not slider_ok:
            what.append(f'slider at d_e = {d * 1e3:.2f} mm (outside its range)')
        if not arm_ok:
            what.append(f'sensor arm at {math.degrees(a1):.1f} deg (outside its range)')
        if not (math.isfinite(a2) and a2 > contact_range[1]):
            what.append(f'roller arm at {math.degrees(a2):.1f} deg')
        return TouchState(LOST, 'contact lost: ' + ', '.join(what))
    if expected_length > 0.0 and distance is not None and math.isfinite(distance) \
            and distance < expected_length - tolerance:
        return TouchState(LOST, f'contact lost: the roller swung out at {distance:.3f} m, '
                                f'{expected_length - distance:.3f} m before the seam\'s expected end')
    return TouchState(SEAM_END, 'seam end: the roller arm swung out past the end of the wall')


class SeamEndDetector:
    """Per-sample classification with the first out-of-contact sample's decision latched."""

    def __init__(self, rotary_1_range, linear_range, contact_range, expected_length: float = 0.0,
                 tolerance: float = 0.02):
        for name, v in (('expected_length', expected_length), ('tolerance', tolerance)):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} must be a finite number >= 0, got {v!r}')
        self.ranges = (tuple(rotary_1_range), tuple(linear_range), tuple(contact_range))
        self.expected_length = float(expected_length)
        self.tolerance = float(tolerance)
        self._latched: Optional[TouchState] = None

    @classmethod
    def from_calibration(cls, cal, expected_length: float = 0.0, tolerance: float = 0.02):
        """From a ``wmm_drivers.conversions.TouchSensorCalibration`` (duck-typed: its three ranges)."""
        return cls(cal.rotary_1_range, cal.linear_range, cal.contact_range, expected_length, tolerance)

    def reset(self) -> None:
        self._latched = None

    def update(self, reading, distance: Optional[float] = None) -> TouchState:
        if reading.in_range:
            self._latched = None
            return TouchState(CONTACT, '')
        if self._latched is None:
            self._latched = classify_touch(reading, *self.ranges, distance=distance,
                                           expected_length=self.expected_length,
                                           tolerance=self.tolerance)
        return self._latched


__all__ = ['CONTACT', 'SEAM_END', 'LOST', 'TouchState', 'classify_touch', 'SeamEndDetector']
