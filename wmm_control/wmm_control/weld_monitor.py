"""What the weld supervisor knows, turned into :class:`~wmm_control.weld_cycle.CycleInputs` (ROS-free).

The supervisor node forwards every message it receives to one :class:`CycleMonitor` method (stamps in
seconds of the ROS clock: sim time in the simulation) and, once per control period, asks
:meth:`CycleMonitor.inputs` for the step stamped ``t``:

- freshness: the touch sensor (TrackingError), the joint sensors and the wheel encoders must each be
  younger than ``sensor_timeout_s`` (never received = stale) and not marked invalid by its driver (a
  board fault: WheelEncoders.valid false, wmm_control.validity -- it fails the check at once, named
  '<sensor> marked invalid'); the controllers are alive while both
  command streams and the platform's measured motion (PlatformMotion valid, with a finite v_P) are younger
  than ``command_timeout_s``, the silent ones named: the measured speed decides that the robot stopped
  (crater fill) and that travel had not started at the arc strike, so a stale v_P = 0 must not pass
  for a robot standing still; the weld board is ok while its state is
  younger than ``weld_state_timeout_s`` and valid; its ``board_fault`` (the arc went out with the
  contactor closed, latched until the contactor opens) is the arc fault ``arc_lost``: the board itself
  still works, and the cycle may re-strike (arc_recovery);
- the touch sensor: in contact / in range from TrackingError.valid and the calibrated TouchSensorRaw
  values; the seam's end by :class:`~wmm_control.seam_end.SeamEndDetector` on the raw values with the
  distance along the seam;
- the arm's workspace: every joint inside its limits and |sin th2| above the singular threshold;
- the distance along the seam: the supervisor sets :attr:`CycleMonitor.reference_distance`, the
  reference point's progress along the seam (the sum of v_R dt, which the torch tracks within |E_T|,
  on a curved seam too); without it, the platform's odometry (v_P integrated over the motion stamps
  since :meth:`reset`), which equals the torch's progress only on a straight seam (on an arc of
  radius R the platform runs on a radius differing by the arm's reach). The measured speed is the
  latest v_P.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple

from wmm_control.seam_end import CONTACT, SEAM_END, SeamEndDetector
from wmm_control.weld_cycle import CycleInputs

HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class MonitorConfig:
    """Timeouts and ranges; the touch and joint ranges default to wmm_drivers' default calibrations
    (wmm_sim's test_seam_end checks that they agree)."""

    sensor_timeout_s: float = 0.1
    command_timeout_s: float = 0.1
    weld_state_timeout_s: float = 0.2
    rotary_1_range: Tuple[float, float] = (HALF_PI - math.radians(50.0), HALF_PI + math.radians(50.0))
    linear_range: Tuple[float, float] = (-0.01545 - 0.023, -0.01545 + 0.023)
    contact_range: Tuple[float, float] = (-math.radians(20.0), math.radians(20.0))
    joint_min: Tuple[float, float, float] = (-math.pi / 2, 0.05, -math.pi + 0.05)
    joint_max: Tuple[float, float, float] = (math.pi, math.pi - 0.05, math.pi / 2)
    singular_sin_theta2: float = 0.2
    seam_length: float = 0.0          # [m] expected length (0 = unknown: the end signature decides)
    seam_end_tolerance: float = 0.02  # [m]

    def __post_init__(self):
        for name in ('sensor_timeout_s', 'command_timeout_s', 'weld_state_timeout_s'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {v!r}')
        for name in ('seam_length', 'seam_end_tolerance', 'singular_sin_theta2'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {v!r}')


SENSORS = ('touch sensor', 'joint sensors', 'wheel encoders')
COMMANDS = ('arm', 'platform')
#: the controllers' streams whose silence fails 'controllers alive', by name in the reason
CONTROLLER_STREAMS = ('arm command', 'platform command', 'platform motion')


class CycleMonitor:
    """Latest state of every input of the weld cycle."""

    def __init__(self, config: MonitorConfig = MonitorConfig()):
        self.config = config
        self._stamp: Dict[str, Optional[float]] = {k: None for k in SENSORS}
        self._invalid: Dict[str, bool] = {k: False for k in SENSORS}   # the newest sample marked invalid
        self._cmd_stamp: Dict[str, Optional[float]] = {k: None for k in COMMANDS}
        self._safe_stop: Dict[str, bool] = {k: False for k in COMMANDS}
        self._e = (0.0, 0.0, 0.0)
        self._e_valid = False
        self._raw_in_range = False
        self._have_raw = False            # no raw sample yet: TrackingError.valid decides contact
        self._touch_status = CONTACT
        self._touch_reason = ''
        self._joints_ok = False
        self._joints_reason = 'no joint sample yet'
        self._estop = False
        self._weld_stamp: Optional[float] = None
        self._weld_why = 'no state received'     # '' while the board's state is valid and fault-free
        self._arc_established = False
        self._arc_lost = False
        self._speed = 0.0
        self._motion_stamp: Optional[float] = None    # the newest valid measurement's
        self._motion_invalid = False                   # the newest PlatformMotion was no measurement
        self._distance = 0.0              # platform odometry since reset
        self.reference_distance: Optional[float] = None
        self._detector = SeamEndDetector(config.rotary_1_range, config.linear_range, config.contact_range,
                                         config.seam_length, config.seam_end_tolerance)

    # --- one method per message ---------------------------------------------------------------------
    def tracking_error(self, stamp: float, e1: float, e2: float, e3: float, valid: bool) -> None:
        self._stamp['touch sensor'] = float(stamp)
        self._e = (float(e1), float(e2), float(e3))
        self._e_valid = bool(valid) and all(math.isfinite(v) for v in self._e)

    def touch_raw(self, stamp: float, reading) -> None:
        """``reading``: angle_rotary_1, angle_rotary_2, displacement, in_range (TouchSensorRaw's
        calibrated values; the node maps displacement_linear -> displacement)."""
        self._have_raw = True
        self._raw_in_range = bool(reading.in_range)
        st = self._detector.update(reading, self.distance)
        self._touch_status, self._touch_reason = st.status, st.reason

    def joint_states(self, stamp: float, angles: Sequence[float]) -> None:
        self._stamp['joint sensors'] = float(stamp)
        c = self.config
        a = [float(v) for v in angles]
        if len(a) != 3 or not all(math.isfinite(v) for v in a):
            self._joints_ok, self._joints_reason = False, f'joint angles not 3 finite numbers: {angles!r}'
            return
        for k, (v, lo, hi) in enumerate(zip(a, c.joint_min, c.joint_max)):
            if not lo <= v <= hi:
                self._joints_ok, self._joints_reason = False, f'joint_{k + 1} at {v:.3f} rad outside its limits'
                return
        if abs(math.sin(a[1])) < c.singular_sin_theta2:
            self._joints_ok, self._joints_reason = False, f'near singular: |sin th2| = {abs(math.sin(a[1])):.3f}'
            return
        self._joints_ok, self._joints_reason = True, ''

    def wheel_encoders(self, stamp: float, valid: bool = True) -> None:
        self._stamp['wheel encoders'] = float(stamp)
        self._invalid['wheel encoders'] = not valid

    def estop(self, active: bool) -> None:
        self._estop = bool(active)

    def command(self, which: str, stamp: float, safe_stop: bool) -> None:
        if which not in COMMANDS:
            raise ValueError(f'unknown command stream {which!r}; valid: {", ".join(COMMANDS)}')
        self._cmd_stamp[which] = float(stamp)
        self._safe_stop[which] = bool(safe_stop)

    def motion(self, stamp: float, v_p: float, valid: bool = True) -> None:
        """PlatformMotion: ``valid`` false (the estimate is not from fresh encoders: do not use v) or a
        non-finite v_P is no measurement: the speed keeps its last value and the stream counts as
        silent once no valid one came for ``command_timeout_s``."""
        stamp, v = float(stamp), float(v_p)
        self._motion_invalid = not valid or not math.isfinite(v)
        if self._motion_invalid:
            return
        if self._motion_stamp is not None and stamp > self._motion_stamp:
            self._distance += 0.5 * (self._speed + v) * (stamp - self._motion_stamp)
        self._motion_stamp = stamp
        self._speed = v

    def weld_state(self, stamp: float, valid: bool, board_fault: bool, arc_established: bool) -> None:
        """``board_fault``: WeldState.board_fault, the arc lost with the contactor closed."""
        self._weld_stamp = float(stamp)
        self._weld_why = '' if valid else 'state marked invalid by its driver'
        self._arc_lost = bool(board_fault) and not self._weld_why
        self._arc_established = bool(arc_established) and not self._weld_why and not self._arc_lost

    def reset(self) -> None:
        """A new goal: distance from zero, the seam-end decision cleared."""
        self._distance = 0.0
        self.reference_distance = None
        self._detector.reset()
        self._touch_status, self._touch_reason = CONTACT, ''

    # --- the step's inputs -------------------------------------------------------------------------
    @property
    def distance(self) -> float:
        """[m] along the seam since reset: the reference's progress when set, else the odometry."""
        return self.reference_distance if self.reference_distance is not None else self._distance

    @property
    def odometry_distance(self) -> float:
        return self._distance

    @property
    def touch_reason(self) -> str:
        return self._touch_reason

    @property
    def workspace_reason(self) -> str:
        return self._joints_reason

    def _fresh(self, stamp: Optional[float], t: float, timeout: float) -> bool:
        return stamp is not None and t - stamp <= timeout

    def inputs(self, t: float, cancel_requested: bool = False) -> CycleInputs:
        c = self.config
        stale = [k if not self._fresh(self._stamp[k], t, c.sensor_timeout_s) else f'{k} marked invalid'
                 for k in SENSORS if self._invalid[k] or not self._fresh(self._stamp[k], t, c.sensor_timeout_s)]
        arm, platform, motion = CONTROLLER_STREAMS
        if self._motion_invalid:
            motion += ' (no valid estimate)'
        silent = [name for name, stamp in ((arm, self._cmd_stamp['arm']), (platform, self._cmd_stamp['platform']),
                                           (motion, self._motion_stamp))
                  if not self._fresh(stamp, t, c.command_timeout_s)]
        weld_fresh = self._fresh(self._weld_stamp, t, c.weld_state_timeout_s)
        weld_ok = not self._weld_why and weld_fresh
        weld_why = self._weld_why or ('' if weld_fresh else
                                      f'state {t - self._weld_stamp:.3f} s old (timeout {c.weld_state_timeout_s:g} s)')
        seam_end = self._touch_status == SEAM_END
        # in contact: the roller on the wall (the raw roller-arm check); in range: E_T valid
        in_contact = self._touch_status == CONTACT and (self._raw_in_range if self._have_raw
                                                         else self._e_valid)
        e1, e2, e3 = self._e
        return CycleInputs(
            t=float(t), sensors_fresh=not stale, stale=', '.join(stale),
            touch_in_contact=in_contact, touch_in_range=self._e_valid, seam_end_detected=seam_end,
            e1=e1, e2=e2, e3=e3, arm_in_workspace=self._joints_ok, estop=self._estop,
            controllers_alive=not silent, silent=', '.join(silent), controllers_safe_stop=any(self._safe_stop.values()),
            weld_board_ok=weld_ok, weld_board=weld_why, arc_established=self._arc_established and weld_ok,
            arc_lost=self._arc_lost and weld_ok,
            distance=self.distance, speed=self._speed, cancel_requested=bool(cancel_requested))


__all__ = ['MonitorConfig', 'CycleMonitor', 'SENSORS', 'COMMANDS', 'CONTROLLER_STREAMS']
