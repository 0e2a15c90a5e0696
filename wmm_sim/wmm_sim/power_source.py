"""The welding power source as the weld board sees it (ROS-free; the weld board emulator and the sim use it).

Inputs: the gas valve and the arc contactor (the weld board's two relays), each set at a time t on
the model's clock (the emulator's steady clock, the sim's sim time). Outputs at any t, evaluated
from the switching instants (O(1), no stepping, so a sim that samples it rarely pays nothing):

- the contactor closes at t_c -> the arc is established at t_c + ``ignition_delay_s`` (wire touch-off
  and the power source's start-up); until then 0 A at the open-circuit voltage;
- while established: the setpoints (:meth:`PowerSource.set_setpoints`, sent with the weld command;
  ``current_a`` / ``voltage_v`` while none is set) with read-back noise (Gaussian, ``current_noise_a`` /
  ``voltage_noise_v`` standard deviation, a deterministic function of t and ``seed``, so a sample
  evaluated twice reads the same) plus the voltage offset of a drift (:meth:`set_voltage_offset`: the
  sim's ``voltage_drift`` board fault, scheduled along the seam by ``wmm_sim.board_faults``);
- the gas flow switch sees flow ``gas_flow_delay_s`` after the valve opens, none as soon as it closes;
- the contactor opens -> the arc goes out at once (0 A, 0 V).

Faults (``inject``): ``'no_ignition'`` -- the next ``count`` strikes never establish an arc (the
contactor is closed, 0 A at open-circuit voltage, no "arc established"); ``'arc_drop'`` -- the burning
arc goes out now, or, if none burns, the next arc goes out ``after`` s after it is established; the arc
then stays out (``arc_lost``) until the contactor is opened: a power source does not re-strike by itself.
:class:`DistanceTrigger` fires one of them at a distance along the weld instead of at a time.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import NamedTuple, Optional

FAULTS = ('no_ignition', 'arc_drop')


@dataclass(frozen=True)
class PowerSourceConfig:
    ignition_delay_s: float = 0.12          # contactor closed -> arc established [s]
    current_a: float = 160.0                # weld current while the arc burns [A]
    voltage_v: float = 22.0                 # arc voltage while the arc burns [V]
    open_circuit_voltage_v: float = 55.0    # contactor closed, no arc [V]
    gas_flow_delay_s: float = 0.05          # valve open -> flow switch on [s]
    current_noise_a: float = 1.0            # read-back noise of the current, standard deviation [A]
    voltage_noise_v: float = 0.1            # read-back noise of the voltage, standard deviation [V]
    seed: int = 0

    def __post_init__(self):
        for name in ('ignition_delay_s', 'gas_flow_delay_s', 'current_a', 'voltage_v', 'open_circuit_voltage_v',
                     'current_noise_a', 'voltage_noise_v'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {v!r}')


class PowerSourceState(NamedTuple):
    gas_on: bool               # valve open
    gas_flow: bool             # flow switch
    arc_on: bool               # contactor closed
    arc_established: bool      # the power source's "arc established" signal
    current: float             # [A]
    voltage: float             # [V]
    arc_lost: bool             # the arc went out with the contactor closed (latched until it opens)
    burned_s: float            # how long the current (or lost) arc burned [s]


class PowerSource:
    """See the module docstring. Not thread-safe (the emulator calls it under its lock)."""

    def __init__(self, config: Optional[PowerSourceConfig] = None):
        self.config = config or PowerSourceConfig()
        self._gas_since: Optional[float] = None
        self._arc_since: Optional[float] = None
        self._fails = False                    # the current strike never ignites
        self._drop_at: Optional[float] = None  # the current arc goes out at this time
        self._pending_no_ignition = 0
        self._pending_drop_after: Optional[float] = None
        self.strikes = 0
        self.ignition_failures = 0
        self.arc_drops = 0
        self.current_setpoint: Optional[float] = None   # [A] None: the config's current_a
        self.voltage_setpoint: Optional[float] = None   # [V]
        self.voltage_offset = 0.0                       # [V] a drift (fault) on top of the setpoint

    def set_setpoints(self, current_a: float, voltage_v: float) -> None:
        """The operating point the power source is set to; a value <= 0 or not finite keeps its own."""
        ok = lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v > 0
        self.current_setpoint = float(current_a) if ok(current_a) else None
        self.voltage_setpoint = float(voltage_v) if ok(voltage_v) else None

    def set_voltage_offset(self, volts: float) -> None:
        """An arc-voltage drift: the burning arc reads ``volts`` above its setpoint from now on."""
        if not math.isfinite(volts):
            raise ValueError(f'voltage offset must be finite, got {volts!r}')
        self.voltage_offset = float(volts)

    def _noise(self, t: float):
        """(current, voltage) read-back noise at t: deterministic in (seed, t to the microsecond)."""
        c = self.config
        if not (c.current_noise_a or c.voltage_noise_v):
            return 0.0, 0.0
        r = random.Random(c.seed * 1_000_003 + int(round(t * 1e6)))
        return r.gauss(0.0, c.current_noise_a), r.gauss(0.0, c.voltage_noise_v)

    # ---------------------------------------------------------------- inputs
    def set_outputs(self, gas_on: bool, arc_on: bool, t: float) -> None:
        """The relays as the board drives them from time ``t`` (repeating a state changes nothing)."""
        if gas_on and self._gas_since is None:
            self._gas_since = t
        elif not gas_on:
            self._gas_since = None
        if arc_on and self._arc_since is None:
            self._arc_since = t
            self.strikes += 1
            self._fails = self._pending_no_ignition > 0
            if self._fails:
                self._pending_no_ignition -= 1
                self.ignition_failures += 1
            self._drop_at = None
            if self._pending_drop_after is not None and not self._fails:
                self._drop_at = t + self.config.ignition_delay_s + self._pending_drop_after
                self._pending_drop_after = None
                self.arc_drops += 1
        elif not arc_on:
            self._arc_since = None
            self._fails = False
            self._drop_at = None

    def inject(self, fault: str, t: float, count: int = 1, after: float = 0.0) -> None:
        if fault not in FAULTS:
            raise ValueError(f'unknown power-source fault {fault!r}; known: {", ".join(FAULTS)}')
        if int(count) < 1 or not (math.isfinite(after) and after >= 0):
            raise ValueError('count must be >= 1 and after >= 0')
        if fault == 'no_ignition':
            self._pending_no_ignition += int(count)
            return
        est = self._established_at()
        if est is not None and self._drop_at is None:
            self._drop_at = t if t >= est else est + after    # burning: out now; still igniting: after
            self.arc_drops += 1
        else:
            self._pending_drop_after = float(after)

    # ---------------------------------------------------------------- outputs
    def _established_at(self) -> Optional[float]:
        if self._arc_since is None or self._fails:
            return None
        return self._arc_since + self.config.ignition_delay_s

    def state(self, t: float) -> PowerSourceState:
        c = self.config
        gas_on = self._gas_since is not None
        gas_flow = gas_on and t >= self._gas_since + c.gas_flow_delay_s
        arc_on = self._arc_since is not None
        est = self._established_at()
        lost = est is not None and self._drop_at is not None and t >= self._drop_at
        established = est is not None and t >= est and not lost
        if established:
            n_i, n_u = self._noise(t)
            current = max(0.0, (self.current_setpoint or c.current_a) + n_i)
            voltage = max(0.0, (self.voltage_setpoint or c.voltage_v) + self.voltage_offset + n_u)
        elif arc_on:
            current, voltage = 0.0, c.open_circuit_voltage_v
        else:
            current, voltage = 0.0, 0.0
        burned = 0.0
        if est is not None and t >= est:
            burned = (min(t, self._drop_at) if self._drop_at is not None else t) - est
        return PowerSourceState(gas_on, gas_flow, arc_on, established, current, voltage, lost, max(0.0, burned))


def board_bits(st: PowerSourceState, watchdog: bool = False):
    """(outputs, inputs, flags) bits of a ``protocol.WeldSample`` for a power-source state (the weld
    board emulator and the sim build their samples with this)."""
    from wmm_drivers import protocol as P
    outputs = (P.WELD_GAS if st.gas_on else 0) | (P.WELD_ARC if st.arc_on else 0)
    inputs = (P.WELD_ARC_ESTABLISHED if st.arc_established else 0) | (P.WELD_GAS_FLOW if st.gas_flow else 0)
    flags = (P.FLAG_WATCHDOG if watchdog else 0) | (P.FLAG_FAULT if st.arc_lost else 0)
    return outputs, inputs, flags


class DistanceTrigger:
    """A power-source fault armed to fire at a distance along the weld: once the seam arc length s
    (the sim's s_R of the reference point) is ``at`` [m] past where the first arc of the run was
    established (armed while an arc burns: past where it is then). :meth:`update` is called every step with s and the power source's state; it returns
    True once, in the step the fault is due (the caller injects it then)."""

    def __init__(self, fault: str, at: float):
        if fault not in FAULTS:
            raise ValueError(f'unknown power-source fault {fault!r}; known: {", ".join(FAULTS)}')
        if not (isinstance(at, (int, float)) and math.isfinite(at) and at >= 0):
            raise ValueError(f'the distance of a fault must be a finite number >= 0 [m], got {at!r}')
        self.fault = fault
        self.at = float(at)
        self.s_arc: Optional[float] = None   # s where the first arc was established
        self.fired_at: Optional[float] = None  # s where it fired

    def update(self, s: float, established: bool) -> bool:
        if self.fired_at is not None or not math.isfinite(s):
            return False
        if self.s_arc is None:
            if not established:
                return False
            self.s_arc = float(s)
        if s - self.s_arc >= self.at - 1e-12:
            self.fired_at = float(s)
            return True
        return False


def parse_fault_at(text: str):
    """'arc_drop@M' | 'no_ignition@M' -> (fault, M): the fault once the weld is M metres along the seam
    from its first arc (:class:`DistanceTrigger`); ValueError with the reason."""
    fault, sep, at = text.strip().partition('@')
    if not sep or fault not in FAULTS:
        raise ValueError(f"a fault at a distance must be 'arc_drop@M' or 'no_ignition@M' [m], got {text!r}")
    try:
        value = float(at)
    except ValueError:
        raise ValueError(f'the distance of a fault must be a number [m], got {at!r}') from None
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f'the distance of a fault must be >= 0 [m], got {value!r}')
    return fault, value


def parse_fault(text: str):
    """'no_ignition[:count]' | 'arc_drop[:after_s]' -> (fault, count, after); ValueError with the reason."""
    parts = text.strip().split(':')
    if len(parts) not in (1, 2) or parts[0] not in FAULTS:
        raise ValueError(f"weld fault must be 'no_ignition[:count]' or 'arc_drop[:after_s]', got {text!r}")
    try:
        value = float(parts[1]) if len(parts) == 2 else None
    except ValueError:
        raise ValueError(f'weld fault amount must be a number, got {parts[1]!r}') from None
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise ValueError(f'weld fault amount must be >= 0, got {value!r}')
    if parts[0] == 'no_ignition':
        return 'no_ignition', max(1, int(value or 1)), 0.0
    return 'arc_drop', 1, value or 0.0


__all__ = ['PowerSource', 'PowerSourceConfig', 'PowerSourceState', 'FAULTS', 'board_bits', 'parse_fault',
           'DistanceTrigger', 'parse_fault_at']
