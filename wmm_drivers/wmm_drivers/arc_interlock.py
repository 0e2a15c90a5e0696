"""The arc's last line of defence, ROS-free: what may reach the gas valve and the arc contactor.

:class:`ArcInterlock` wraps :class:`~wmm_drivers.conversions.WeldCommandGate` (stale stream, e-stop,
re-arm) and adds what makes the arc obey only its own weld cycle on a robot that moves. The weld
driver feeds it on the wall clock and the sim's weld board on its own clock (``now``, seconds); the
ROS glue around it checks who published (expected publisher) and computes stamp ages.

Commands (``/wmm/weld/command``) are taken only if their stamp is fresh (``|age| <=
command_timeout_s``) and newer than the last one taken; a refused command changes nothing and is
counted by reason (:attr:`refusals`).

The arc may burn only while all of these hold (checked on every input and by the caller's timer, so
the arc drops within one timer period of the cause):

- the latest ``/wmm/cycle`` is enabled, in a phase that may burn (``weld_cycle.ARC_PERMITTED_PHASES``:
  the arc phases and the strike of ``arc_recovery``) and of the cycle that struck the arc (the same
  ``cycle_id``);
- the supervisor's command and cycle streams are alive: each had a message within
  ``stream_timeout_s`` (two control periods: the supervisor steps every period);
- in ``arc_start``, ``travel`` and ``arc_recovery`` (:data:`SAFE_STOP_PHASES`), neither controller's
  command carries ``safe_stop`` and the platform's motion (``/wmm/platform/motion``) is valid and not
  in safe stop; in ``ramp_down`` and ``crater_fill`` the robot comes to rest by design (at the seam's
  end both controllers stop on the lost seam, which is what ends the weld there) and the cycle governs
  the crater, within its own timeouts and the stream rule below;
- the platform's motion stream is alive;
- in ``travel``, the platform has not stood still (``|v| < stopped_speed``) for longer than the
  cycle's ``max_standstill_s`` (capped by the configuration's).

Outside an arc phase or with ``enable`` false the arc is just held off (the cycle's own end: the
supervisor runs its post flow). Any other cause while the arc burns is an *abnormal arc off*: the arc
opens at once, the gate latches (nothing re-strikes until a command with ``arc_on = false`` re-arms
it) and the gas keeps flowing for the cycle's ``post_flow_s`` so the pool cools shielded, whether or
not the supervisor is still there. On e-stop every output goes off at once, the gas too. A cause that
holds when an arc is asked for refuses the strike (held off, not latched).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Counter, Optional

from wmm_control.weld_cycle import ARC_PERMITTED_PHASES
from wmm_drivers.conversions import WeldCommandGate, WeldOutputs

STREAMS = ('command', 'cycle', 'motion')
# the phases in which a controller's safe stop drops the arc (the robot must move, or is about to)
SAFE_STOP_PHASES = ('arc_start', 'travel', 'arc_recovery')


@dataclass(frozen=True)
class InterlockConfig:
    """Limits of :class:`ArcInterlock` (the weld driver's read-only parameters)."""

    command_timeout_s: float = 0.5     # [s] a command stamped further from now is refused; no command for
    #                                    this long drops gas and arc (the gas-only stream's limit too)
    stream_timeout_s: float = 0.02     # [s] while the arc burns: no command, cycle or motion for this long
    #                                    is an abnormal arc off (two control periods at 100 Hz)
    stopped_speed: float = 0.0005      # [m/s] |v| below this is standing still
    max_standstill_s: float = 1.0      # [s] the longest standstill in travel any cycle may ask for
    post_flow_s: float = 1.0           # [s] gas after an abnormal arc off when the cycle gave none

    def __post_init__(self):
        for name in ('command_timeout_s', 'stream_timeout_s', 'stopped_speed', 'max_standstill_s', 'post_flow_s'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f'{name} = {v!r}: must be a finite number >= 0')
        if self.stream_timeout_s <= 0 or self.command_timeout_s <= 0:
            raise ValueError('stream_timeout_s and command_timeout_s must be > 0')


class ArcInterlock:
    """See the module docstring. All times are seconds on the caller's clock (``now``)."""

    def __init__(self, config: Optional[InterlockConfig] = None):
        self.config = config or InterlockConfig()
        self.gate = WeldCommandGate(self.config.command_timeout_s)
        self.refusals: Counter[str] = collections.Counter()   # reason key -> commands refused
        self.drops: Counter[str] = collections.Counter()      # reason key -> abnormal arc offs
        self.last_refusal = ''
        self.last_drop = ''
        self._last_stamp: Optional[float] = None
        self._rx = dict.fromkeys(STREAMS)                     # stream -> when its last message came
        self._cycle = None                                    # (enable, cycle_id, phase)
        self._cycle_limits = (0.0, 0.0)                       # the cycle's (post_flow_s, max_standstill_s)
        self._travel_since: Optional[float] = None
        self._safe_stop = {'arm': (False, None), 'platform': (False, None)}   # (safe_stop, its stamp)
        self._cycle_stamp: Optional[float] = None
        self._motion_ok = (False, '')                        # (usable, why not)
        self._stopped_since: Optional[float] = None
        self._arc_out = False                                 # what the contactor was last given
        self._arc_cycle: Optional[int] = None                 # the cycle that struck the arc
        self._post_flow_until: Optional[float] = None
        self._fault = ''                                      # an authority fault: latched like a drop

    # -- inputs ------------------------------------------------------------------------------------
    def command(self, gas_on: bool, arc_on: bool, stamp_s: Optional[float], age_s: Optional[float],
                now: float) -> str:
        """A WeldCommand stamped ``stamp_s`` (``age_s`` = now - stamp on the ROS clock, None: unstamped).
        Returns '' when taken, else the refusal (counted)."""
        limit = self.gate.timeout_s
        if stamp_s is None or age_s is None:
            return self.refuse('unstamped', 'unstamped command')
        if not math.isfinite(age_s) or abs(age_s) > limit:
            what = f'stamped {age_s:.3f} s ago' if age_s > 0 else f'stamped {-age_s:.3f} s ahead of this clock'
            return self.refuse('stale', f'stale command ({what}; command_timeout_s = {limit:g} s)')
        if self._last_stamp is not None and stamp_s <= self._last_stamp:
            return self.refuse('not_newer', f'command stamped {stamp_s:.6f} s, not newer than the last one '
                                            f'taken ({self._last_stamp:.6f} s): a replay or a duplicate')
        self._last_stamp = stamp_s
        self._rx['command'] = now
        self.gate.command(gas_on, arc_on, now)
        return ''

    def refuse(self, key: str, why: str) -> str:
        """Count a refused command (also the caller's: not from the expected publisher)."""
        self.refusals[key] += 1
        self.last_refusal = why
        return why

    def authority_fault(self, why: str, now: float) -> None:
        """Another node publishes the supervisor's topics: outputs off (post flow if the arc burned),
        latched until :meth:`clear_fault` and a re-arm."""
        self._fault = why
        self.refuse('authority', why)
        self.outputs(now)

    def clear_fault(self) -> None:
        if self._fault:
            self._fault = ''
            self.gate.latch('a second publisher of the weld topics was in the graph')

    @property
    def fault(self) -> str:
        return self._fault

    def cycle(self, enable: bool, cycle_id: int, phase: str, now: float, post_flow_s: float = 0.0,
              max_standstill_s: float = 0.0, stamp_s: Optional[float] = None) -> None:
        """The latest ``/wmm/cycle`` (with the schedule's limits it carries; 0 = the configuration's),
        stamped ``stamp_s`` (the step it belongs to)."""
        if stamp_s is not None:
            self._cycle_stamp = stamp_s
        if phase == 'travel' and (self._cycle is None or self._cycle[2] != 'travel'):
            self._travel_since = now
        self._cycle = (bool(enable), int(cycle_id), str(phase))
        self._cycle_limits = (float(post_flow_s), float(max_standstill_s))
        self._rx['cycle'] = now

    def controller(self, name: str, safe_stop: bool, stamp_s: Optional[float] = None) -> None:
        """A controller's command (``arm`` or ``platform``): its safe_stop flag, stamped ``stamp_s``. A
        safe stop is judged against the cycle's phase of the same step: one that comes before that step's
        cycle waits for it (the stream rule bounds the wait), so the arm stopping on the lost seam at the
        seam's end, the step the cycle ramps down, does not cut the crater fill."""
        self._safe_stop[name] = (bool(safe_stop), stamp_s)

    def motion(self, v: float, valid: bool, safe_stop: bool, now: float) -> None:
        """The platform's measured motion (``PlatformMotion``)."""
        self._rx['motion'] = now
        if safe_stop:
            self._motion_ok = (False, 'the platform controller is in safe stop')
        elif not valid or not math.isfinite(v):
            self._motion_ok = (False, 'the platform motion estimate is invalid')
        else:
            self._motion_ok = (True, '')
        if valid and math.isfinite(v) and abs(v) >= self.config.stopped_speed:
            self._stopped_since = None
        elif self._stopped_since is None:
            self._stopped_since = now

    def set_estop(self, pressed: bool) -> None:
        self.gate.set_estop(pressed)
        if pressed:
            self._post_flow_until = None

    @property
    def estop(self) -> bool:
        return self.gate.estop

    # -- the decision ------------------------------------------------------------------------------
    def _held(self) -> str:
        """Why the cycle does not ask for an arc now ('' = it does): held off, not a fault."""
        if self._cycle is None:
            return 'no weld cycle seen'
        enable, _, phase = self._cycle
        if not enable or phase not in ARC_PERMITTED_PHASES:
            return f'weld cycle in {phase}' + ('' if enable else ' (disabled)')
        return ''

    def _unsafe(self, now: float) -> str:
        """Why the arc must not burn now ('' = it may): each is an abnormal arc off while it burns."""
        c = self.config
        if self._fault:
            return self._fault
        for stream in STREAMS:
            rx = self._rx[stream]
            if rx is None or now - rx > c.stream_timeout_s:
                what = 'never' if rx is None else f'{(now - rx) * 1e3:.0f} ms ago'
                return f'the {stream} stream stopped (last message {what}; stream_timeout_s {c.stream_timeout_s:g})'
        if self._cycle[2] in SAFE_STOP_PHASES:
            for name, (stop, stamp) in self._safe_stop.items():
                ahead = stamp is not None and self._cycle_stamp is not None and stamp > self._cycle_stamp
                if stop and not ahead:
                    return f'the {name} controller is in safe stop'
            ok, why = self._motion_ok
            if not ok:
                return why
        if self._arc_out and self._arc_cycle is not None and self._cycle[1] != self._arc_cycle:
            return f'the weld cycle changed ({self._arc_cycle} -> {self._cycle[1]}) with the arc on'
        if self._cycle[2] == 'travel' and self._stopped_since is not None:
            asked = self._cycle_limits[1]
            limit = min(asked, c.max_standstill_s) if asked > 0 else c.max_standstill_s
            since = max(self._stopped_since, self._travel_since if self._travel_since is not None else now)
            if now - since > limit:
                return f'the platform stood still for {now - since:.2f} s in travel (limit {limit:g} s)'
        return ''

    def outputs(self, now: float) -> WeldOutputs:
        """What the gas valve and the contactor get now (call on every input and from a timer)."""
        if self.gate.estop:
            self._arc_out, self._post_flow_until = False, None
            return WeldOutputs(False, False, 'e-stop active')
        base = self.gate.outputs(now)
        post_flow = self._post_flow_until is not None and now < self._post_flow_until
        if not post_flow:
            self._post_flow_until = None
        arc, reason = base.arc_on, base.reason
        if self._fault and not self._arc_out:
            arc, reason = False, self._fault
        if arc or self._arc_out:
            held = self._held()
            unsafe = '' if held else self._unsafe(now)
            if unsafe and self._arc_out:
                self._drop(unsafe, now)
                post_flow = True
                arc, reason = False, f'arc dropped: {unsafe}'
            elif held or unsafe:
                arc, reason = False, held or f'arc refused: {unsafe}'
        if arc and not self._arc_out:
            self._arc_cycle = self._cycle[1]
        self._arc_out = arc
        gas = (base.gas_on and not self._fault) or post_flow or arc
        if self._fault and not post_flow:
            reason = reason or self._fault
        if post_flow and not base.gas_on:
            reason = f'post flow after an abnormal arc off ({self.last_drop})'
        return WeldOutputs(gas, arc, reason)

    def _drop(self, why: str, now: float) -> None:
        key = why.split(' (')[0]
        self.drops[key] += 1
        self.last_drop = why
        self.gate.latch(f'arc dropped ({why})')
        asked = self._cycle_limits[0]
        self._post_flow_until = now + (asked if asked > 0 else self.config.post_flow_s)

    @property
    def arc_on(self) -> bool:
        return self._arc_out

    def values(self):
        """Diagnostic key/values (the driver's and the sim's /diagnostics)."""
        return [('commands_refused', str(sum(self.refusals.values()))),
                ('refusals_by_reason', ', '.join(f'{k} {n}' for k, n in sorted(self.refusals.items())) or '-'),
                ('last_refusal', self.last_refusal or '-'),
                ('abnormal_arc_offs', str(sum(self.drops.values()))),
                ('last_abnormal_arc_off', self.last_drop or '-'),
                ('authority_fault', self._fault or '-')]
