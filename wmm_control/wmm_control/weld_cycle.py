"""The weld cycle as a state machine stepped once per control period (ROS-free; issue 13 item 2).

The weld supervisor node is thin glue around :class:`WeldCycle`: every control period it fills a
:class:`CycleInputs` from what it reads (sensor freshness, the touch sensor, E_T, the controllers'
state, the weld board's state, the measured distance and speed, a cancel request) and publishes the
:class:`CycleOutput` (``enable`` + ``v_r`` on /wmm/cycle, ``gas_on`` + ``arc_on`` on
/wmm/weld/command, ``phase`` + ``reason`` in the action feedback and on /diagnostics).

Phases (each with its own timeout from the :class:`~wmm_control.weld_schedule.WeldSchedule`)::

    idle -> checks -> acquire -> pre_flow -> arc_start -> travel -> ramp_down -> crater_fill -> post_flow -> done
                                                            |    ^
                                                            v    |
                                                         arc_recovery

- ``checks``: :func:`failing_checks` must be empty. The supervisor runs it in its goal callback so a
  failing check REJECTS the goal with the check named; the cycle repeats it once accepted and aborts
  if the checks do not pass within ``checks_timeout_s`` (an e-stop at once).
- ``acquire``: enable on, v_R = 0: the controllers bring the torch onto the standing reference point
  until |e2| and |e3| stay within the schedule's tolerance for ``acquire_dwell_s``.
- ``pre_flow``: gas on for ``pre_flow_s``. ``arc_start``: arc on, wait for "arc established"
  (``arc_establish_timeout_s``, then abort). The arc is struck only on an acquired seam.
- ``travel``: v_R ramps from 0 to the goal's speed with |dv_R/dt| <= ``acceleration`` (no step).
- ``ramp_down``: at the goal's length (started early by the braking distance v^2 / 2 deceleration so
  the weld stops at the length) or when the seam's end is detected (:mod:`wmm_control.seam_end`):
  v_R ramps to 0 with ``deceleration``. ``crater_fill``: travel stopped (measured speed below
  ``stopped_speed``), arc on for ``crater_fill_s``, then arc off. ``post_flow``: gas on for
  ``post_flow_s``, then ``done``.
- ``arc_recovery`` (the arc lost in travel: "arc established" false, or the board's arc fault
  ``arc_lost``, while the contactor is commanded closed; at most ``max_restarts`` re-strikes per weld,
  0 = abort as for any fault): the arc off at once, then in order (:attr:`WeldCycle.recovery_step`)
  ``stop`` (v_R to 0 with ``deceleration``), ``back`` (v_R < 0: the reference backs up along the seam
  at up to ``restart_backtrack_speed``, ramped with ``acceleration`` and braked by v^2 / 2 deceleration,
  to ``restart_overlap`` behind the point of the loss, never behind the weld's start), ``still``
  (measured speed below ``stopped_speed``, within ``stop_timeout_s``), ``pre_flow`` (``pre_flow_s``,
  the gas stays on all along), ``strike`` (arc on, v_R = 0, ``arc_establish_timeout_s``). Established:
  ``travel`` again, v_R ramped from 0 with ``acceleration``; the zone (lost at, re-struck at) is
  recorded. Not established: arc off, ``pre_flow`` and ``strike`` again while the weld has re-strikes
  left, else ABORTED (the reason says where the arc was lost and how many strikes failed).
- Cancel: the same controlled stop from wherever the cycle is (travel -> ramp_down -> crater_fill ->
  post_flow; arc_recovery: v_R to 0, then post_flow, no re-strike; before the arc: gas post flow if the
  gas was on, else done at once). Outcome CANCELLED.
- Fault (e-stop, a controller in safe stop or silent, a stale sensor, the weld board lost, the arc
  lost while it should burn, the touch sensor losing contact before the seam's end, the arm out of its
  workspace, the torch off the seam during travel, a phase timeout): abort. In the same step: arc off,
  enable off and v_R = 0 (the controllers hold still), gas post flow if the gas was on. Outcome ABORTED
  with the reason (a fault during a cancel's stop overrides CANCELLED).

Invariants, true at every step (tests assert them after every step): the arc is never on with the
travel reference stopped outside ``arc_start``, ``crater_fill`` and the ``strike`` of ``arc_recovery``;
the arc is never on while the reference moves backwards (v_R < 0 only in ``arc_recovery``, arc off);
during ``travel`` the arc is on and the reference moves forwards; arc on implies gas on and enable on;
enable off implies v_R = 0; the reference speed |v_R| rises by at most ``acceleration * dt`` per step
and falls by at most ``deceleration * dt`` unless enable is off, and v_R changes sign only through a
step with v_R = 0; phases only move forward in :data:`PHASES` but for ``arc_recovery -> travel``.

Result statistics (:class:`CycleResult`): the distance welded (measured distance along the seam from
arc on to arc off: the seam's span, an overlap counted once), the duration (accepted goal to done),
e2_rms over the arc-on travel (``travel`` and ``ramp_down`` steps with a valid touch reading), where/when
the arc went on and off, and the restarts with their zones (lost at, re-struck at: the stretch in
between is welded twice).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, List, Optional, Tuple

from wmm_control.weld_schedule import WeldSchedule

PHASES = ('idle', 'checks', 'acquire', 'pre_flow', 'arc_start', 'travel', 'arc_recovery', 'ramp_down',
          'crater_fill', 'post_flow', 'done')
# the phases that burn gas / that strike the arc (arc_recovery: only in its strike step) / that enable motion
GAS_PHASES = ('pre_flow', 'arc_start', 'travel', 'arc_recovery', 'ramp_down', 'crater_fill', 'post_flow')
ARC_PHASES = ('arc_start', 'travel', 'ramp_down', 'crater_fill')
# the phases in which the weld driver's arc interlock lets the arc burn (arc_recovery: for its strike)
ARC_PERMITTED_PHASES = ARC_PHASES + ('arc_recovery',)
ENABLED_PHASES = ('acquire', 'pre_flow', 'arc_start', 'travel', 'arc_recovery', 'ramp_down', 'crater_fill')
# the phases whose reference moves (v_R published)
MOVING_PHASES = ('travel', 'arc_recovery', 'ramp_down')
# the steps of arc_recovery, in order (pre_flow and strike repeat after a failed strike)
RECOVERY_STEPS = ('stop', 'back', 'still', 'pre_flow', 'strike')

# the outcome constants of wmm_msgs/action/Weld (Result)
COMPLETED, CANCELLED, ABORTED = 0, 1, 2
OUTCOME_NAMES = {COMPLETED: 'COMPLETED', CANCELLED: 'CANCELLED', ABORTED: 'ABORTED'}


class GoalError(ValueError):
    """A goal that cannot be run (reason in ``str()``): the supervisor rejects it."""


@dataclass(frozen=True)
class WeldGoal:
    """A resolved goal: the travel speed to ramp to and the length to weld (0 = to the seam's end)."""

    travel_speed: float   # [m/s] > 0
    length: float         # [m]   >= 0 (0 = until the seam ends)


def resolve_goal(travel_speed: float, length: float, schedule: WeldSchedule,
                 profile_v_R: float) -> WeldGoal:
    """The goal's speed (0 = the schedule's travel_speed, 0 there = the profile's v_R) and length,
    checked against the schedule; GoalError with the reason otherwise."""
    for name, v in (('travel_speed', travel_speed), ('length', length)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise GoalError(f'goal {name} = {v!r} must be a finite number >= 0')
    speed = float(travel_speed) or schedule.travel_speed or float(profile_v_R)
    if not (math.isfinite(speed) and speed > 0.0):
        raise GoalError(f'no travel speed: the goal, the schedule {schedule.name!r} and the profile '
                        f'all give {speed!r} m/s')
    if speed > schedule.max_travel_speed:
        raise GoalError(f'travel speed {speed * 1e3:g} mm/s is above the schedule {schedule.name!r}\'s '
                        f'max_travel_speed {schedule.max_travel_speed * 1e3:g} mm/s')
    if length > schedule.max_length:
        raise GoalError(f'length {length:g} m is above the schedule {schedule.name!r}\'s max_length '
                        f'{schedule.max_length:g} m (0 welds to the seam\'s end)')
    return WeldGoal(speed, float(length))


@dataclass(frozen=True)
class CycleInputs:
    """What the supervisor knows at the step stamped ``t`` (every field required: no silent default
    can make an unknown state look healthy)."""

    t: float                      # [s] stamp of the step
    sensors_fresh: bool           # every sensor stream younger than its timeout
    stale: str                    # which sensor is stale ('' when fresh), for the reason
    touch_in_contact: bool        # the roller is on the seam wall (roller arm in its contact window)
    touch_in_range: bool          # every touch-sensor pot inside its calibrated range (E_T valid)
    seam_end_detected: bool       # the roller has passed the seam's end (wmm_control.seam_end)
    e1: float                     # [m]   E_T (valid only with touch_in_contact and touch_in_range)
    e2: float                     # [m]
    e3: float                     # [rad]
    arm_in_workspace: bool        # the joints inside their range, the arm away from singularity
    estop: bool                   # an e-stop is active (any board or operator)
    controllers_alive: bool       # both controllers publishing (their commands and the platform's motion)
    silent: str                   # which of those streams is silent ('' when alive), for the reason
    controllers_safe_stop: bool   # either controller holds a latched fault (safe_stop)
    weld_board_ok: bool           # the weld board streams valid state, no board fault
    weld_board: str               # why it is not ok ('' when ok), for the reason
    arc_established: bool         # the power source's "arc established" input
    arc_lost: bool                # the board's arc fault: the arc went out with the contactor closed
    distance: float               # [m]   measured distance along the seam since the goal
    speed: float                  # [m/s] measured travel speed along the seam
    cancel_requested: bool        # the operator asked to cancel

    @property
    def touch_ok(self) -> bool:
        """In contact, in range and a finite E_T."""
        return (self.touch_in_contact and self.touch_in_range
                and all(math.isfinite(v) for v in (self.e1, self.e2, self.e3)))

    @property
    def contact_lost(self) -> bool:
        """The touch sensor has no usable reading and it is not the seam's end."""
        return not self.touch_ok and not self.seam_end_detected


@dataclass(frozen=True)
class CycleOutput:
    """What the supervisor publishes for the step (enable, v_r -> CycleCommand; gas_on, arc_on ->
    WeldCommand; phase, reason -> feedback and /diagnostics)."""

    phase: str
    enable: bool
    v_r: float                 # [m/s] reference speed along the seam
    gas_on: bool
    arc_on: bool
    reason: str                # why the cycle ends/ended ('' while running normally)
    done: bool
    outcome: Optional[int]     # COMPLETED / CANCELLED / ABORTED once decided, else None


@dataclass(frozen=True)
class CycleResult:
    """The statistics of a finished (or running) cycle; the Weld result takes the first five."""

    outcome: Optional[int]
    reason: str
    distance: float            # [m] welded: measured distance from arc on to arc off
    duration: float            # [s] from the accepted goal to done (or to now)
    e2_rms: float              # [m] RMS of e2 over the arc-on travel (0 without samples)
    arc_on_s: float            # [s] time with the arc established (arc_start end to arc off)
    arc_on_at: Optional[float]     # [m] distance along the seam where the arc was established
    arc_off_at: Optional[float]    # [m] distance along the seam where the arc went off
    speed_at_arc_on: Optional[float]  # [m/s] measured travel speed when the arc was established
    last_phase: str            # the phase the cycle was in when the outcome was decided
    restarts: int = 0          # re-strikes that established the arc again after a loss in travel
    # (lost_at, restruck_at) [m] per restart, measured distance along the seam as arc_on_at: the arc
    # went out at lost_at and burned again from restruck_at; [restruck_at, lost_at] is welded twice
    restart_zones: Tuple[Tuple[float, float], ...] = ()
    restart_strikes: int = 0   # strikes after a loss, failed ones included (at most max_restarts)


# --- the checks (name, predicate) -------------------------------------------------------------------
CHECKS: Tuple[Tuple[str, Callable[[CycleInputs], bool]], ...] = (
    ('no e-stop', lambda i: not i.estop),
    ('sensors fresh', lambda i: i.sensors_fresh),
    ('touch sensor in contact', lambda i: i.touch_in_contact),
    ('touch sensor in range', lambda i: i.touch_in_range and all(math.isfinite(v) for v in (i.e1, i.e2, i.e3))),
    ('arm in workspace', lambda i: i.arm_in_workspace),
    ('controllers alive', lambda i: i.controllers_alive),
    ('controllers not in safe stop', lambda i: not i.controllers_safe_stop),
    ('weld board ready', lambda i: i.weld_board_ok and not i.arc_lost),
    ('arc off', lambda i: not i.arc_established),
)


def failing_checks(i: CycleInputs) -> List[str]:
    """The names of the checks that fail (empty: a goal may start)."""
    out = [name for name, ok in CHECKS if not ok(i)]
    if not i.sensors_fresh and i.stale:
        out[out.index('sensors fresh')] = f'sensors fresh ({i.stale} stale)'
    if not i.controllers_alive and i.silent:
        out[out.index('controllers alive')] = f'controllers alive ({i.silent} silent)'
    return out


def check_reason(i: CycleInputs) -> str:
    """'' when every check passes, else 'check failed: <names>' (the goal's rejection reason)."""
    failing = failing_checks(i)
    return f'check failed: {", ".join(failing)}' if failing else ''


class WeldCycle:
    """One weld goal's cycle; :meth:`start` then :meth:`step` once per control period."""

    def __init__(self, schedule: WeldSchedule, goal: WeldGoal):
        if not (math.isfinite(goal.travel_speed) and 0 < goal.travel_speed <= schedule.max_travel_speed):
            raise GoalError(f'travel speed {goal.travel_speed!r} m/s outside (0, '
                            f'{schedule.max_travel_speed:g}] m/s')
        if not (math.isfinite(goal.length) and goal.length >= 0):
            raise GoalError(f'length {goal.length!r} m must be >= 0')
        self.schedule = schedule
        self.goal = goal
        self.phase = 'idle'
        self.outcome: Optional[int] = None
        self.reason = ''
        self.v_r = 0.0
        self.s_ref = 0.0               # [m] reference distance travelled since arc on (sum v_r dt)
        self._t_prev: Optional[float] = None
        self._t_start: Optional[float] = None
        self._t_end: Optional[float] = None
        self._t_phase = 0.0
        self._ok_since: Optional[float] = None      # acquire: E_T within tolerance since
        self._stopped_since: Optional[float] = None  # crater_fill: travel stopped since
        self._seam_end = False
        self._cancelled = False
        self._acquired = False
        self._end_cause = ''
        self._decided_in = ''
        self._arc_on_t: Optional[float] = None
        self._arc_off_t: Optional[float] = None
        self._arc_on_at: Optional[float] = None
        self._arc_off_at: Optional[float] = None
        self._speed_at_arc_on: Optional[float] = None
        self._e2_sq = 0.0
        self._e2_n = 0
        self._last_distance = 0.0
        self._front = 0.0              # [m] furthest measured distance with the arc on
        # arc_recovery
        self.recovery_step = ''        # one of RECOVERY_STEPS while in arc_recovery, else ''
        self._rec_t = 0.0              # the step's start
        self._rec_target = 0.0         # [m] s_ref to back up to
        self._lost_t: Optional[float] = None     # the arc is out since (None: burning or never lit)
        self._lost_at: Optional[float] = None    # [m] measured distance where it went out
        self._lost_phase = ''
        self._arc_gap_s = 0.0          # [s] arc-out time of the restarts so far
        self._zones: List[Tuple[float, float]] = []
        self._strikes = 0              # strikes after a loss (failed ones included)
        self._last = self._output()

    # --- driving the cycle ----------------------------------------------------------------------
    def start(self, t: float) -> CycleOutput:
        """The goal is accepted at ``t``: phase ``checks``."""
        if self.phase != 'idle':
            raise RuntimeError(f'the cycle has already started (phase {self.phase})')
        t = self._time(t)
        self._t_start = self._t_prev = t
        self._enter('checks', t)
        self._last = self._output()
        return self._last

    def step(self, i: CycleInputs) -> CycleOutput:
        """Advance to the step stamped ``i.t``; the outputs to publish for it."""
        t = self._time(i.t)
        if self.phase in ('idle', 'done'):
            return self._last
        if self._t_prev is not None and t < self._t_prev:
            return self._last            # an older sample (reordered delivery): the cycle only moves forward
        dt = t - self._t_prev if self._t_prev is not None else 0.0
        self._t_prev = t
        if math.isfinite(i.distance):
            self._last_distance = float(i.distance)
        self.s_ref += self.v_r * dt          # the reference advanced at the previous step's v_r
        if i.seam_end_detected and self.phase in ('travel', 'ramp_down', 'crater_fill', 'post_flow',
                                                  'acquire', 'pre_flow', 'arc_start'):
            self._seam_end = True
        fault = self._fault(i)
        if fault:
            self._abort(fault, t)
        elif self.phase == 'travel' and self._arc_out(i):
            self._lose_arc(i, t)         # re-strikes left (else _fault aborted)
        if not fault and i.cancel_requested and not self._cancelled:
            self._cancel(t)
        self._advance(i, t, dt)
        if self.phase in ARC_PHASES and self._lost_t is None and self._arc_on_t is not None:
            self._front = max(self._front, self._last_distance)
        if self.phase in ('travel', 'ramp_down') and self.v_r > 0 and i.touch_ok:
            self._e2_sq += i.e2 * i.e2
            self._e2_n += 1
        self._last = self._output()
        return self._last

    # --- queries --------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.phase == 'done'

    @property
    def acquired(self) -> bool:
        """The seam was acquired (E_T within tolerance for the dwell): the arc may be struck."""
        return self._acquired

    @property
    def seam_end(self) -> bool:
        """The seam's end has been detected during the cycle."""
        return self._seam_end

    @property
    def output(self) -> CycleOutput:
        return self._last

    @property
    def restarts(self) -> int:
        """Re-strikes that established the arc again after a loss in travel."""
        return len(self._zones)

    @property
    def restart_zones(self) -> Tuple[Tuple[float, float], ...]:
        """(lost_at, restruck_at) [m] of every restart so far (see :class:`CycleResult`)."""
        return tuple(self._zones)

    def welded_distance(self) -> float:
        """[m] measured distance with the arc on so far (the feedback's distance): from the arc's
        start to the furthest point welded (backing up in arc_recovery does not shorten it)."""
        if self._arc_on_at is None:
            return 0.0
        if self._arc_off_at is not None:
            end = self._arc_off_at
        else:
            end = self._front if self._lost_t is not None else max(self._front, self._last_distance)
        return max(0.0, end - self._arc_on_at)

    def result(self) -> CycleResult:
        t_end = self._t_end if self._t_end is not None else self._t_prev
        duration = (t_end - self._t_start) if (self._t_start is not None and t_end is not None) else 0.0
        arc_end = self._arc_off_t if self._arc_off_t is not None else t_end
        arc_on_s = (arc_end - self._arc_on_t) if (self._arc_on_t is not None and arc_end is not None) else 0.0
        arc_on_s -= self._arc_gap_s
        if self._lost_t is not None and self._arc_off_t is None and arc_end is not None:
            arc_on_s -= arc_end - self._lost_t          # out since the loss (a recovery running)
        e2_rms = math.sqrt(self._e2_sq / self._e2_n) if self._e2_n else 0.0
        return CycleResult(self.outcome, self.reason, self.welded_distance(), duration, e2_rms,
                           max(0.0, arc_on_s), self._arc_on_at, self._arc_off_at, self._speed_at_arc_on,
                           self._decided_in, self.restarts, self.restart_zones, self._strikes)

    # --- internals ------------------------------------------------------------------------------
    @staticmethod
    def _time(t) -> float:
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise ValueError(f'cycle time must be a finite number, got {t!r}')
        return float(t)

    def _enter(self, phase: str, t: float) -> None:
        self.phase = phase
        if phase != 'arc_recovery':
            self.recovery_step = ''
        self._t_phase = t
        if phase == 'done':
            self._t_end = t

    def _decide(self, outcome: int, reason: str) -> None:
        if self.outcome == ABORTED:
            return                       # the first fault's reason stands
        self.outcome = outcome
        self.reason = reason
        self._decided_in = self.phase

    def _arc_off(self, t: float) -> None:
        if self._arc_on_t is not None and self._arc_off_t is None:
            if self._lost_t is not None:     # out since a loss in travel (arc_recovery): it went off there
                self._arc_off_t, self._arc_off_at = self._lost_t, self._lost_at
            else:
                self._arc_off_t = t
                self._arc_off_at = self._last_distance

    @staticmethod
    def _arc_out(i: CycleInputs) -> bool:
        """The arc the cycle keeps on is out: not established, or the board's arc fault."""
        return not i.arc_established or i.arc_lost

    def _may_restart(self) -> bool:
        return self._strikes < self.schedule.max_restarts

    def _fault(self, i: CycleInputs) -> str:
        """The reason of a fault for the current phase, '' if none."""
        ph = self.phase
        if ph == 'checks':
            return 'e-stop' if i.estop else ''
        if i.estop:
            return f'e-stop in {ph}'
        if not i.weld_board_ok:
            return f'weld board lost in {ph}' + (f': {i.weld_board}' if i.weld_board else '')
        if ph == 'post_flow':
            return ''                    # arc off, motion disabled: only the gas matters now
        if not i.controllers_alive:
            return f'controller silent in {ph}' + (f': {i.silent}' if i.silent else '')
        if i.controllers_safe_stop and not (self._seam_end and ph in ('ramp_down', 'crater_fill')):
            # after the seam's end the controllers see the touch sensor out of range and hold still:
            # expected, the travel is then stopped (ramp_down goes straight to crater_fill)
            return f'controller in safe stop in {ph}'
        if not i.sensors_fresh:
            return f'sensor stale in {ph}' + (f': {i.stale}' if i.stale else '')
        if not i.arm_in_workspace:
            return f'arm left its workspace in {ph}'
        if not i.touch_ok:
            if self._seam_end:
                if ph in ('acquire', 'pre_flow', 'arc_start'):
                    return f'seam end reached in {ph}, before the weld started'
            else:
                why = 'lost contact' if not i.touch_in_contact else 'reading out of range'
                return f'touch sensor {why} mid-seam in {ph} at {i.distance:.4f} m'
        if ph in ('travel', 'ramp_down', 'crater_fill') and self._arc_out(i):
            if ph == 'travel' and self._may_restart():
                pass                     # arc_recovery (step): no fault
            elif ph == 'travel' and self.schedule.max_restarts > 0:
                return (f'arc lost in travel at {i.distance:.4f} m: no re-strike left '
                        f'({self._strikes} of max_restarts {self.schedule.max_restarts} used)')
            else:
                return f'arc lost in {ph} at {i.distance:.4f} m'
        if ph in ('travel', 'arc_recovery') and i.touch_ok and abs(i.e2) > self.schedule.travel_max_e2:
            return (f'torch off the seam in {ph}: |e2| = {abs(i.e2) * 1e3:.2f} mm > '
                    f'{self.schedule.travel_max_e2 * 1e3:g} mm')
        return ''

    def _abort(self, reason: str, t: float) -> None:
        self._decide(ABORTED, reason)
        self._arc_off(t)
        self.v_r = 0.0
        if self.phase == 'post_flow':
            return                       # keep the gas on for the rest of its post flow
        if self.phase in GAS_PHASES:
            self._enter('post_flow', t)
        else:
            self._enter('done', t)

    def _cancel(self, t: float) -> None:
        self._cancelled = True
        self._decide(CANCELLED, f'cancelled by the operator in {self.phase}')
        ph = self.phase
        if ph in ('checks', 'acquire'):
            self._enter('done', t)
        elif ph in ('pre_flow', 'arc_start'):
            self._arc_off(t)
            self._enter('post_flow', t)
        elif ph == 'travel':
            self._end_cause = 'cancel'
            self._enter('ramp_down', t)
        elif ph == 'arc_recovery':
            self._end_cause = 'cancel'
            self._rec_enter('stop', t)   # v_R to 0, then post_flow: no re-strike
        # ramp_down, crater_fill, post_flow: already the controlled stop

    def _advance(self, i: CycleInputs, t: float, dt: float) -> None:
        s = self.schedule
        ph = self.phase
        elapsed = t - self._t_phase
        if ph == 'checks':
            reason = check_reason(i)
            if not reason:
                self._enter('acquire', t)
            elif elapsed >= s.checks_timeout_s:
                self._abort(f'{reason} (checks timed out after {s.checks_timeout_s:g} s)', t)
        elif ph == 'acquire':
            on = i.touch_ok and abs(i.e2) <= s.acquire_tol_e2 and abs(i.e3) <= s.acquire_tol_e3
            if on:
                if self._ok_since is None:
                    self._ok_since = t
                if t - self._ok_since >= s.acquire_dwell_s:
                    self._acquired = True
                    self._enter('pre_flow', t)
                    return
            else:
                self._ok_since = None
            if elapsed >= s.acquire_timeout_s:
                self._abort(f'acquire timed out after {s.acquire_timeout_s:g} s: |e2| = '
                            f'{abs(i.e2) * 1e3:.2f} mm, |e3| = {math.degrees(abs(i.e3)):.2f} deg '
                            f'(tolerance {s.acquire_tol_e2 * 1e3:g} mm, '
                            f'{math.degrees(s.acquire_tol_e3):g} deg for {s.acquire_dwell_s:g} s)', t)
        elif ph == 'pre_flow':
            if elapsed >= s.pre_flow_s:
                self._enter('arc_start', t)
        elif ph == 'arc_start':
            if i.arc_established and dt > 0.0:
                self._arc_on_t = t
                self._arc_on_at = self._last_distance
                self._speed_at_arc_on = float(i.speed)
                self.s_ref = 0.0
                self._enter('travel', t)
                self._travel(i, t, dt)
            elif elapsed >= s.arc_establish_timeout_s:
                self._abort(f'arc failed to ignite within {s.arc_establish_timeout_s:g} s', t)
        elif ph == 'travel':
            if elapsed >= s.travel_timeout_s:
                self._abort(f'travel timed out after {s.travel_timeout_s:g} s', t)
                return
            self._travel(i, t, dt)
        elif ph == 'arc_recovery':
            self._recover(i, t, dt)
        elif ph == 'ramp_down':
            if elapsed >= s.ramp_down_timeout_s:
                self._abort(f'ramp down timed out after {s.ramp_down_timeout_s:g} s', t)
                return
            self._ramp_down(i, t, dt)
        elif ph == 'crater_fill':
            if abs(i.speed) <= s.stopped_speed or (self._seam_end and i.controllers_safe_stop):
                if self._stopped_since is None:
                    self._stopped_since = t
            if self._stopped_since is not None:
                if t - self._stopped_since >= s.crater_fill_s:
                    self._arc_off(t)
                    self._enter('post_flow', t)
            elif elapsed >= s.stop_timeout_s:
                self._abort(f'travel did not stop within {s.stop_timeout_s:g} s: measured speed '
                            f'{i.speed * 1e3:.2f} mm/s', t)
        elif ph == 'post_flow':
            if elapsed >= s.post_flow_s:
                if self.outcome is None:
                    self._decide(COMPLETED, 'completed: ' + (
                        'seam end' if self._end_cause == 'seam_end' else
                        f'length {self.goal.length:g} m reached'))
                self._enter('done', t)

    def _travel(self, i: CycleInputs, t: float, dt: float) -> None:
        s = self.schedule
        self.v_r = min(self.goal.travel_speed, self.v_r + s.acceleration * dt)
        if self._seam_end:
            self._end_cause = 'seam_end'
        elif self.goal.length > 0.0:
            braking = self.v_r * self.v_r / (2.0 * s.deceleration)
            if self.s_ref + self.v_r * dt + braking >= self.goal.length:
                self._end_cause = 'length'
        if self._end_cause:
            self._enter('ramp_down', t)
            # this step's v_r already respects the acceleration bound; the next ones decelerate

    def _ramp_down(self, i: CycleInputs, t: float, dt: float) -> None:
        if self._seam_end and not self._end_cause:
            self._end_cause = 'seam_end'
        self.v_r = max(0.0, self.v_r - self.schedule.deceleration * dt)
        if self._seam_end and i.controllers_safe_stop:
            self.v_r = 0.0               # the controllers already hold still at the seam's end
        if self.v_r <= 0.0:
            self.v_r = 0.0
            self._stopped_since = None
            self._enter('crater_fill', t)

    # --- arc_recovery -----------------------------------------------------------------------------
    def _lose_arc(self, i: CycleInputs, t: float) -> None:
        """The arc went out in travel (re-strikes left): arc off now, the reference stops, backs up."""
        self._lost_t, self._lost_at, self._lost_phase = t, self._last_distance, self.phase
        self._rec_target = max(0.0, self.s_ref - self.schedule.restart_overlap)
        self._enter('arc_recovery', t)
        self._rec_enter('stop', t)

    def _rec_enter(self, step: str, t: float) -> None:
        self.recovery_step = step
        self._rec_t = t

    def _recover(self, i: CycleInputs, t: float, dt: float) -> None:
        """One step of arc_recovery (the module docstring lists its steps)."""
        s = self.schedule
        step = self.recovery_step
        elapsed = t - self._rec_t
        if step == 'stop':               # |v_R| to 0 with the deceleration
            self.v_r = math.copysign(max(0.0, abs(self.v_r) - s.deceleration * dt), self.v_r) if self.v_r else 0.0
            if self.v_r == 0.0:
                self.v_r = 0.0
                if self._cancelled:
                    self._arc_off(t)             # out since the loss: it went off there
                    self._enter('post_flow', t)
                elif self.s_ref > self._rec_target:
                    self._rec_enter('back', t)
                else:
                    self._rec_enter('still', t)
        elif step == 'back':             # v_R < 0 to the target, braked (v^2 / 2 deceleration) onto it
            remaining = self.s_ref - self._rec_target
            speed = min(s.restart_backtrack_speed, -self.v_r + s.acceleration * dt)
            if remaining - speed * dt - speed * speed / (2.0 * s.deceleration) <= 0.0:
                speed = max(0.0, -self.v_r - s.deceleration * dt)
            self.v_r = -speed if speed > 0.0 else 0.0
            if speed == 0.0:
                self._rec_enter('still', t)
        elif step == 'still':            # the measured travel stopped
            if abs(i.speed) <= s.stopped_speed:
                self._rec_enter('pre_flow', t)
            elif elapsed >= s.stop_timeout_s:
                self._abort(f'travel did not stop within {s.stop_timeout_s:g} s in arc_recovery: measured '
                            f'speed {i.speed * 1e3:.2f} mm/s', t)
        elif step == 'pre_flow':
            if elapsed >= s.pre_flow_s:
                self._strikes += 1
                self._rec_enter('strike', t)
        elif step == 'strike':
            if i.arc_established and not i.arc_lost and dt > 0.0:
                self._zones.append((self._lost_at, self._last_distance))
                self._arc_gap_s += t - self._lost_t
                self._lost_t = self._lost_at = None
                self._enter('travel', t)
                self._travel(i, t, dt)
            elif elapsed >= s.arc_establish_timeout_s:
                if self._may_restart():
                    self._rec_enter('pre_flow', t)       # arc off, the contactor opens: strike again
                else:
                    n = self._strikes
                    self._abort(f'arc lost in {self._lost_phase} at {self._lost_at:.4f} m: not re-struck '
                                f'in arc_recovery after {n} strike{"s" if n != 1 else ""} (max_restarts '
                                f'{s.max_restarts}, arc_establish_timeout_s {s.arc_establish_timeout_s:g} s '
                                f'each)', t)

    def _output(self) -> CycleOutput:
        ph = self.phase
        enable = ph in ENABLED_PHASES and self.outcome != ABORTED
        arc = (ph in ARC_PHASES or (ph == 'arc_recovery' and self.recovery_step == 'strike')) \
            and self.outcome != ABORTED
        gas = ph in GAS_PHASES
        v_r = self.v_r if enable and ph in MOVING_PHASES else 0.0
        return CycleOutput(ph, enable, v_r, gas, arc, self.reason, ph == 'done', self.outcome)


def feedback_fields(cycle: WeldCycle, i: Optional[CycleInputs]) -> dict:
    """The Weld feedback's fields for the last step (phase, welded distance, measured speed, E_T, arc)."""
    out = cycle.output
    return {'phase': out.phase, 'distance': cycle.welded_distance(),
            'travel_speed': float(i.speed) if i is not None and math.isfinite(i.speed) else 0.0,
            'e1': float(i.e1) if i is not None else 0.0, 'e2': float(i.e2) if i is not None else 0.0,
            'e3': float(i.e3) if i is not None else 0.0, 'arc_on': out.arc_on}


__all__ = ['PHASES', 'RECOVERY_STEPS', 'COMPLETED', 'CANCELLED', 'ABORTED', 'OUTCOME_NAMES', 'GoalError', 'WeldGoal',
           'resolve_goal', 'CycleInputs', 'CycleOutput', 'CycleResult', 'CHECKS', 'failing_checks',
           'check_reason', 'WeldCycle', 'feedback_fields']
