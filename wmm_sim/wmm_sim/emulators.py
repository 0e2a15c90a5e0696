"""Board emulators: the WMM boards on pseudo-terminals, speaking wmm_drivers.protocol (ROS-free).

Each emulator owns one pty per board interface (``os.openpty``), advertises the slave through a
symlink (``link_path``, e.g. ``/tmp/wmm/touch``) and runs one thread that answers hello requests,
streams samples at ``rate_hz`` once the host enables streaming, applies commands, and enforces the
firmware rules (motor watchdog: no valid command for ``watchdog_s`` -> outputs zero).

Device-model API (what the physics sim calls, from any thread)::

    emu = TouchBoardEmulator(link_path='/tmp/wmm/touch'); emu.start()
    emu.set_sensor_state(angle_rotary_1=..., angle_rotary_2=..., displacement=...)   # or adc=(c1, c2, c3)
    arm = ArmBoardEmulator(joints_path=..., motors_path=...); arm.set_sensor_state(angles=(t1, t2, t3))
    arm.last_command()  -> (th1', th2', th3') applied [rad/s]; zeros while the watchdog is tripped
    base = BaseBoardEmulator(link_path=...); base.set_sensor_state(right_angle=..., left_angle=...)
    base.last_command() -> (tau_rw, tau_lw) applied [N m]
    weld = WeldBoardEmulator(link_path=...); weld.outputs() -> (gas_on, arc_on); weld.state() (power source)
    emu.inject('garbage' | 'bad_crc' | 'truncated', count=1); emu.inject('stall' | 'vanish', duration=s)
    weld.inject('no_ignition', count=n); weld.inject('arc_drop', duration=s)   (wmm_sim.power_source)
    emu.inject('reset', duration=s)     # the board reboots, the port stays: silent for s, then counters,
                                        # device clock and sequence restart at 0 and it waits for a hello
    emu.set_board_fault(P.ErrorCode.OVERCURRENT)   # FLAG_FAULT latched + one ErrorReport; clear_board_fault()
    emu.peak_applied, emu.host_heartbeats          # largest |output| ever applied; heartbeats from the host
    emu.stop()

Sampling a moving plant: a physics sim updates the state once per physics/control step, but a real
board samples continuous motion at its own instants. ``set_sensor_state(..., rates, at=t)`` gives the
state at this emulator's clock time t and its rates; a sample taken at t' reads state + rates (t' - t)
(first-order hold, at most ``MAX_EXTRAPOLATION_S`` ahead), so each sample is consistent with its
``device_time_us`` instead of repeating or skipping states when the two clocks beat.

With ``integrate=True`` (default for the standalone node) the arm integrates its applied joint rates
into the joint angles and the base integrates ``set_sensor_state(right_speed=, left_speed=)`` into
ticks, so the boards are alive without a physics sim.
"""
from __future__ import annotations

import errno
import math
import os
import random
import select
import struct
import termios
import threading
import time
import tty
from collections import deque
from typing import Callable, Deque, Dict, List, Optional, Tuple

from wmm_drivers import conversions as C
from wmm_drivers import protocol as P
from wmm_sim import power_source as PS

FAULTS = ('garbage', 'bad_crc', 'truncated', 'stall', 'vanish', 'reset')   # every board
WELD_FAULTS = PS.FAULTS                                              # the weld board's power source too
MAX_EXTRAPOLATION_S = 0.05     # first-order hold of a fed state: never further ahead than this [s]


def first_order_hold(values, rates, at: float, now: float) -> List[float]:
    """``values`` (which held at clock time ``at``, changing at ``rates``) read at ``now``: values +
    rates (now - at), with the lead clamped to 0..MAX_EXTRAPOLATION_S."""
    h = min(max(now - at, 0.0), MAX_EXTRAPOLATION_S)
    return [v + w * h for v, w in zip(values, rates)]
FW_VERSION = (1, 0, 0)

_BAUDS = {getattr(termios, f'B{b}'): b for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800,
                                                 500000, 576000, 921600, 1000000, 2000000)
          if hasattr(termios, f'B{b}')}


class EmulatedPort:
    """One pty pair + its advertised symlink; survives 'vanish' (close) and 'reappear' (reopen)."""

    def __init__(self, link_path: Optional[str], baud: int):
        self.link_path = link_path
        self.baud = baud
        self.master: Optional[int] = None
        self.slave: Optional[int] = None
        self.slave_name = ''
        self.decoder = P.FrameDecoder()
        self.streaming = False
        self.open()

    @property
    def path(self) -> str:
        """What a driver opens: the symlink if one was asked for, else the pts device."""
        return self.link_path or self.slave_name

    def open(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)                     # no echo / line discipline before the host opens it
        attrs = termios.tcgetattr(slave)
        speed = next((k for k, v in _BAUDS.items() if v == self.baud), termios.B115200)
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        os.set_blocking(master, False)
        self.master, self.slave = master, slave
        self.slave_name = os.ttyname(slave)
        self.decoder.reset()
        self.streaming = False                # a re-enumerated board starts silent
        if self.link_path:
            os.makedirs(os.path.dirname(os.path.abspath(self.link_path)), exist_ok=True)
            tmp = f'{self.link_path}.{os.getpid()}.tmp'
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            os.symlink(self.slave_name, tmp)
            os.replace(tmp, self.link_path)   # atomic: the path never points nowhere mid-swap

    def close(self) -> None:
        if self.link_path:
            try:
                if os.path.islink(self.link_path) and os.readlink(self.link_path) == self.slave_name:
                    os.unlink(self.link_path)
            except OSError:
                pass
        for fd in (self.master, self.slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = None

    @property
    def is_open(self) -> bool:
        return self.master is not None

    def host_baud(self) -> Optional[int]:
        """The baud rate the host configured on the tty (a pty carries it without using it)."""
        try:
            attrs = termios.tcgetattr(self.slave)
        except (termios.error, TypeError, OSError):
            return None
        return _BAUDS.get(attrs[5])

    def write(self, data: bytes) -> None:
        if self.master is None:
            return
        if self.host_baud() not in (None, self.baud):
            # what a UART at the wrong baud receives: bytes, but not ours
            data = bytes(((b * 37) ^ 0x5A) & 0xFF for b in data)
        try:
            os.write(self.master, data)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EIO):
                raise

    def read(self) -> bytes:
        if self.master is None:
            return b''
        try:
            data = os.read(self.master, 4096)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EIO):
                return b''
            raise
        if self.host_baud() not in (None, self.baud):
            return bytes(((b * 37) ^ 0x5A) & 0xFF for b in data)
        return data


class BoardEmulator:
    """Common loop: ports, hello, streaming, heartbeat, faults, motor watchdog. Subclass per board."""

    FAULTS: Tuple[str, ...] = FAULTS

    def __init__(self, ports: Dict[P.BoardKind, Optional[str]], *, rate_hz: float = 100.0,
                 baud: int = 115200, watchdog_s: float = 0.2, serial_number: int = 1,
                 clock: Callable[[], float] = time.monotonic, seed: Optional[int] = None):
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 2000.0):
            raise ValueError(f'rate_hz must be in 1..2000, got {rate_hz!r}')
        self.rate_hz, self.baud, self.watchdog_s = float(rate_hz), int(baud), float(watchdog_s)
        self.serial_number = serial_number
        self.clock = clock
        self.rng = random.Random(seed)
        self._lock = threading.RLock()
        self.ports: Dict[P.BoardKind, EmulatedPort] = {k: EmulatedPort(p, self.baud) for k, p in ports.items()}
        self._t0 = clock()
        self._seq = {k: 0 for k in ports}
        self._faults: Deque[Tuple[str, P.BoardKind]] = deque()
        self._stalled_until = 0.0
        self._vanished_until: Optional[float] = None
        self._last_cmd_time: Optional[float] = None
        self._watchdog_tripped = True          # outputs start at zero
        self.watchdog_trips = 0
        self.commands_received = 0
        self.peak_applied = 0.0                 # largest |output| the motors were ever given
        self.host_heartbeats = 0                # Heartbeat frames received from the host
        self.resets = 0
        self._rebooting_until: Optional[float] = None
        self._fault_flags = 0                   # FLAG_FAULT while a hardware fault is latched
        self.samples_sent = 0
        self._reports: List[P.Message] = []    # queued by the device model, sent on the command ports
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()

    # -- public API ----------------------------------------------------------------------------
    @property
    def path(self) -> str:
        """Path of the (first) interface."""
        return next(iter(self.ports.values())).path

    def paths(self) -> Dict[str, str]:
        return {k.name.lower(): p.path for k, p in self.ports.items()}

    def start(self) -> 'BoardEmulator':
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with self._lock:
            for port in self.ports.values():
                port.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def inject(self, fault: str, count: int = 1, duration: float = 1.0,
               interface: Optional[P.BoardKind] = None) -> None:
        """Queue a fault: 'garbage', 'bad_crc', 'truncated' (``count`` frames, next samples),
        'stall' (no samples for ``duration`` s), 'vanish' (ports closed for ``duration`` s; the board comes
        back power-cycled, as after 'reset'), 'reset'
        (the board reboots with its port open: deaf and silent for ``duration`` s, then device clock,
        sequence numbers and wheel counters restart at 0, outputs zero, and it streams only after a new
        StreamControl(1), firmware rule 3)."""
        if fault not in self.FAULTS:
            raise ValueError(f'unknown fault {fault!r}; known: {", ".join(self.FAULTS)}')
        if not (math.isfinite(duration) and duration >= 0) or int(count) < 1:
            raise ValueError('count must be >= 1 and duration >= 0')
        iface = interface if interface is not None else next(iter(self.ports))
        with self._lock:
            now = self.clock()
            if fault == 'stall':
                self._stalled_until = now + duration
            elif fault == 'vanish':
                self._vanished_until = now + duration
                for port in self.ports.values():
                    port.close()
                self._apply_zero()
            elif fault == 'reset':
                self._rebooting_until = now + duration
                self._reboot()
            elif fault not in FAULTS:
                self._inject_model(fault, int(count), duration)
            else:
                self._faults.extend([(fault, iface)] * int(count))

    def _reboot(self) -> None:
        """Power-up state: outputs zero, silent, clocks and counters from 0 (port kept open)."""
        self.resets += 1
        self._t0 = self.clock()
        self._seq = {k: 0 for k in self._seq}
        self._last_cmd_time = None
        self._watchdog_tripped = True
        self._fault_flags = 0
        self._apply_zero()
        self._reset_counters()
        for port in self.ports.values():
            port.streaming = False
            port.decoder.reset()

    def set_board_fault(self, code: P.ErrorCode = P.ErrorCode.OVERCURRENT, channel: int = 0) -> None:
        """A hardware fault: FLAG_FAULT latched in every sample/heartbeat from now on, one
        ErrorReport(code, channel) on every interface; motor outputs zero (the firmware's own reaction)."""
        with self._lock:
            self._fault_flags = P.FLAG_FAULT
            self._apply_zero()
            for port in self.ports.values():
                if port.is_open:
                    self._send(port, P.ErrorReport(int(code), int(channel)))

    def clear_board_fault(self) -> None:
        with self._lock:
            self._fault_flags = 0

    @property
    def rebooting(self) -> bool:
        return self._rebooting_until is not None

    @property
    def vanished(self) -> bool:
        return self._vanished_until is not None

    @property
    def watchdog_tripped(self) -> bool:
        return self._watchdog_tripped

    def streaming(self, interface: Optional[P.BoardKind] = None) -> bool:
        port = self.ports[interface] if interface is not None else next(iter(self.ports.values()))
        return port.streaming

    def rejected(self) -> Dict[str, int]:
        """Frames the board rejected, by reason, over all interfaces."""
        out: Dict[str, int] = {}
        for port in self.ports.values():
            for k, v in port.decoder.rejected.items():
                out[k] = out.get(k, 0) + v
        return out

    # -- subclass hooks ------------------------------------------------------------------------
    def _hello_fields(self, kind: P.BoardKind) -> Tuple[int, int]:
        """(sample_rate_hz, watchdog_ms) advertised in Hello."""
        return int(self.rate_hz), int(self.watchdog_s * 1000) if kind in P.COMMAND_TYPE else 0

    def _make_sample(self, kind: P.BoardKind, seq: int, time_us: int) -> Optional[P.Message]:
        raise NotImplementedError

    def _apply_command(self, msg: P.Message) -> None:
        pass

    def _apply_zero(self) -> None:
        pass

    def _reset_counters(self) -> None:
        """Board reset: the device's counters (wheel ticks) restart at 0."""

    def _note_applied(self, values) -> None:
        self.peak_applied = max([self.peak_applied] + [abs(float(v)) for v in values])

    def _step_model(self, dt: float) -> None:
        pass

    def _inject_model(self, fault: str, count: int, duration: float) -> None:
        """A device-model fault of the subclass's FAULTS."""

    # -- loop ----------------------------------------------------------------------------------
    def _device_time_us(self) -> int:
        return int((self.clock() - self._t0) * 1e6) & 0xFFFFFFFF

    def _send(self, port: EmulatedPort, msg: P.Message, fault: Optional[str] = None) -> None:
        frame = P.encode(msg)
        if fault == 'bad_crc':
            body = P.cobs_decode(frame[:-1])
            body = body[:-2] + struct.pack('<H', P.crc16(body[:-2]) ^ 0x0101)
            frame = P.cobs_encode(body) + b'\x00'
        elif fault == 'truncated':
            frame = frame[:max(1, len(frame) // 2)] + b'\x00'
        elif fault == 'garbage':
            n = self.rng.randint(8, 80)
            port.write(bytes(self.rng.randrange(256) for _ in range(n)))
        port.write(frame)

    def _handle(self, kind: P.BoardKind, port: EmulatedPort, msg: P.Message) -> None:
        if isinstance(msg, P.HelloRequest):
            rate, wd = self._hello_fields(kind)
            self._send(port, P.Hello(int(kind), P.PROTOCOL_VERSION, *FW_VERSION, rate, wd, self.serial_number))
        elif isinstance(msg, P.StreamControl):
            port.streaming = bool(msg.enable)
        elif isinstance(msg, P.Heartbeat):
            self.host_heartbeats += 1          # liveness only: it does not feed the motor watchdog
        elif kind in P.COMMAND_TYPE and isinstance(msg, P.COMMAND_TYPE[kind]):
            self.commands_received += 1
            self._last_cmd_time = self.clock()
            self._watchdog_tripped = False
            if self._fault_flags:
                self._apply_zero()              # a latched hardware fault keeps the outputs at zero
            else:
                self._apply_command(msg)
        else:
            self._send(port, P.ErrorReport(int(P.ErrorCode.UNSUPPORTED), msg.TYPE))

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_sample = self.clock()
        next_heartbeat = self.clock() + 1.0
        last_step = self.clock()
        while not self._stop.is_set():
            with self._lock:
                now = self.clock()
                if self._vanished_until is not None and now >= self._vanished_until:
                    for port in self.ports.values():
                        port.open()
                    self._vanished_until = None
                    self._reboot()              # re-enumerated = power-cycled: counters, clock from 0
                if self._rebooting_until is not None and now >= self._rebooting_until:
                    self._reboot()              # back up: clocks and counters from 0 again
                    self.resets -= 1            # (one reset, counted when it began)
                    self._rebooting_until = None
                rebooting = self._rebooting_until is not None
                fds = [p.master for p in self.ports.values() if p.is_open]
            timeout = max(0.0, min(next_sample - self.clock(), 0.05))
            try:
                ready = select.select(fds, [], [], timeout)[0] if fds else []
            except (OSError, ValueError):
                ready = []                      # a port was closed under us by inject('vanish')
            if not fds:
                self._stop.wait(timeout)
            with self._lock:
                for kind, port in self.ports.items():
                    if port.is_open and port.master in ready and rebooting:
                        port.read()             # a rebooting board hears nothing
                        continue
                    if port.is_open and port.master in ready:
                        rejected_before = port.decoder.rejected_total
                        for msg in port.decoder.feed(port.read()):
                            self._handle(kind, port, msg)
                        if port.decoder.rejected_total > rejected_before:
                            self._send(port, P.ErrorReport(int(P.ErrorCode.BAD_FRAME),
                                                           port.decoder.rejected_total))
                now = self.clock()
                self._step_model(now - last_step)
                last_step = now
                if self._reports:
                    for msg in self._reports:
                        for kind, port in self.ports.items():
                            if kind in P.COMMAND_TYPE and port.is_open:
                                self._send(port, msg)
                    self._reports.clear()
                # firmware rule: no valid command within the watchdog timeout -> outputs zero
                if (not self._watchdog_tripped and self._last_cmd_time is not None
                        and now - self._last_cmd_time > self.watchdog_s):
                    self._watchdog_tripped = True
                    self.watchdog_trips += 1
                    self._apply_zero()
                    for kind, port in self.ports.items():
                        if kind in P.COMMAND_TYPE and port.is_open:
                            ms = int((now - self._last_cmd_time) * 1000)
                            self._send(port, P.ErrorReport(int(P.ErrorCode.WATCHDOG), ms))
                if now >= next_heartbeat and not rebooting:
                    next_heartbeat = now + 1.0
                    for port in self.ports.values():
                        if port.is_open:
                            self._send(port, P.Heartbeat(int((now - self._t0) * 1000) & 0xFFFFFFFF,
                                                         self._flags()))
                if now >= next_sample:
                    next_sample += period
                    if next_sample < now:
                        next_sample = now + period   # fell behind: do not burst
                    if now >= self._stalled_until and not rebooting:
                        self._emit_samples()

    def _emit_samples(self) -> None:
        t_us = self._device_time_us()
        for kind, port in self.ports.items():
            if not (port.is_open and port.streaming):
                continue
            msg = self._make_sample(kind, self._seq[kind] & 0xFFFFFFFF, t_us)
            if msg is None:
                continue
            self._seq[kind] += 1
            fault = None
            if self._faults and self._faults[0][1] == kind:
                fault = self._faults.popleft()[0]
            self._send(port, msg, fault)
            self.samples_sent += 1

    def _flags(self) -> int:
        return (P.FLAG_WATCHDOG if self._watchdog_tripped else 0) | self._fault_flags


class TouchBoardEmulator(BoardEmulator):
    """Touch-sensor board: three potentiometers sampled by a 12-bit ADC (Eq. 48 inverse in the sim)."""

    def __init__(self, link_path: Optional[str] = None, cal: Optional[C.TouchSensorCalibration] = None,
                 noise_counts: float = 0.0, **kw):
        super().__init__({P.BoardKind.TOUCH: link_path}, **kw)
        self.cal = cal or C.TouchSensorCalibration()
        self.noise_counts = noise_counts
        a1, d = C.touch_from_tracking_error(0.0, 0.0, self.cal.roller_radius)
        self._adc = C.adc_from_touch(a1, 0.5 * sum(self.cal.contact_range), d, self.cal)

    def set_sensor_state(self, angle_rotary_1: Optional[float] = None, angle_rotary_2: Optional[float] = None,
                         displacement: Optional[float] = None, adc: Optional[Tuple[int, int, int]] = None) -> None:
        """Either calibrated values (rad, rad, m; converted with ``cal``) or raw counts ``adc``."""
        with self._lock:
            if adc is not None:
                self._adc = tuple(int(c) & 0xFFFF for c in adc)
                return
            cur = C.touch_sensor_from_adc(*self._adc, self.cal)
            self._adc = C.adc_from_touch(
                cur.angle_rotary_1 if angle_rotary_1 is None else angle_rotary_1,
                cur.angle_rotary_2 if angle_rotary_2 is None else angle_rotary_2,
                cur.displacement if displacement is None else displacement, self.cal)

    def set_tracking_error(self, e2: float, e3: float, contact: bool = True) -> None:
        """Convenience: the pots of a sensor in contact with tracking error (e2, e3) (Eq. 48 inverse)."""
        a1, d = C.touch_from_tracking_error(e3, e2, self.cal.roller_radius)
        a2 = 0.5 * sum(self.cal.contact_range) if contact else self.cal.contact_range[1] + 0.1
        self.set_sensor_state(a1, a2, d)

    def adc(self) -> Tuple[int, int, int]:
        return self._adc

    def _make_sample(self, kind, seq, time_us):
        counts = list(self._adc)
        if self.noise_counts > 0:
            counts = [min(max(int(round(c + self.rng.gauss(0, self.noise_counts))), 0), self.cal.adc_max)
                      for c in counts]
        return P.TouchSample(seq, time_us, counts[0], counts[1], counts[2], self.cal.adc_max)


class ArmBoardEmulator(BoardEmulator):
    """Arm board: composite device, interface 0 = joint encoders, interface 1 = joint velocity servos."""

    def __init__(self, joints_path: Optional[str] = None, motors_path: Optional[str] = None,
                 cal: Optional[C.JointSensorCalibration] = None, integrate: bool = False,
                 max_rate: float = 2.0, angles: Tuple[float, float, float] = (math.pi / 4, math.pi / 2, -math.pi / 4),
                 status_rate_hz: float = 50.0, **kw):
        super().__init__({P.BoardKind.ARM_JOINTS: joints_path, P.BoardKind.ARM_MOTORS: motors_path}, **kw)
        self.cal = cal or C.JointSensorCalibration()
        self.integrate = integrate
        self.max_rate = max_rate
        self._angles = list(angles)
        self._angle_rates = [0.0, 0.0, 0.0]
        self._angles_at: Optional[float] = None
        self._applied = [0.0, 0.0, 0.0]
        self._last_cmd_seq = 0
        self._saturated = False
        self._status_every = max(1, int(round(self.rate_hz / status_rate_hz)))
        self._status_count = 0

    def set_sensor_state(self, angles: Tuple[float, float, float],
                         rates: Optional[Tuple[float, float, float]] = None, at: Optional[float] = None) -> None:
        """True joint angles th1..th3 [rad] (the encoders quantise them); with ``rates`` [rad/s] and
        ``at`` (this emulator's clock when the angles hold) later samples read the moving joints."""
        with self._lock:
            self._angles = [float(a) for a in angles]
            self._angle_rates = [float(r) for r in rates] if rates is not None else [0.0, 0.0, 0.0]
            self._angles_at = at if rates is not None else None

    def _sampled_angles(self) -> List[float]:
        if self._angles_at is None:
            return self._angles
        return first_order_hold(self._angles, self._angle_rates, self._angles_at, self.clock())

    def last_command(self) -> Tuple[float, float, float]:
        """Joint rates the servos apply now [rad/s]; zeros while the watchdog is tripped."""
        with self._lock:
            return tuple(self._applied)

    def angles(self) -> Tuple[float, float, float]:
        return tuple(self._angles)

    def _apply_command(self, msg):
        v = list(msg.velocity)
        peak = max(abs(x) for x in v)
        self._saturated = peak > self.max_rate
        if self._saturated:
            v = [x * self.max_rate / peak for x in v]
        self._applied = v
        self._note_applied(v)
        self._last_cmd_seq = msg.sequence

    def apply_foreign_command(self, sequence: int, velocity: Tuple[float, float, float]) -> None:
        """Another host (or a stray process) got a command through to the servos: applied as if
        received (the driver sees it in ArmMotorStatus.last_cmd_sequence)."""
        with self._lock:
            self._last_cmd_time = self.clock()
            self._watchdog_tripped = False
            self._apply_command(P.JointVelocityCmd(int(sequence) & 0xFFFFFFFF, tuple(velocity)))

    def _reset_counters(self):
        self._last_cmd_seq = 0
        self._status_count = 0

    def _apply_zero(self):
        self._applied = [0.0, 0.0, 0.0]

    def _step_model(self, dt):
        if self.integrate and 0 < dt < 0.5:
            self._angles = [a + w * dt for a, w in zip(self._angles, self._applied)]

    def _hello_fields(self, kind):
        rate, wd = super()._hello_fields(kind)
        if kind == P.BoardKind.ARM_MOTORS:
            rate = int(self.rate_hz / self._status_every)
        return rate, wd

    def _make_sample(self, kind, seq, time_us):
        if kind == P.BoardKind.ARM_JOINTS:
            return P.JointSample(seq, time_us, C.counts_from_joint_angles(self._sampled_angles(), self.cal),
                                 self._flags())
        self._status_count += 1
        if self._status_count % self._status_every:
            return None
        flags = self._flags() | (P.FLAG_SATURATED if self._saturated else 0)
        return P.ArmMotorStatus(seq, time_us, tuple(self._applied), self._last_cmd_seq & 0xFFFFFFFF, flags)


class BaseBoardEmulator(BoardEmulator):
    """Base board: two quadrature wheel encoders (i32 counters) and two torque-controlled motors."""

    def __init__(self, link_path: Optional[str] = None, cal: Optional[C.EncoderCalibration] = None,
                 max_torque: float = 5.0, integrate: bool = False, **kw):
        super().__init__({P.BoardKind.BASE: link_path}, **kw)
        self.cal = cal or C.EncoderCalibration()
        self.max_torque = max_torque
        self.integrate = integrate
        self._wheel = [0.0, 0.0]       # wheel angles right, left [rad]
        self._speed = [0.0, 0.0]
        self._wheel_at: Optional[float] = None
        self._torque = [0.0, 0.0]
        self._saturated = False
        self._tick_zero = (0, 0)       # counter value subtracted since the last board reset

    def set_sensor_state(self, right_angle: Optional[float] = None, left_angle: Optional[float] = None,
                         right_speed: Optional[float] = None, left_speed: Optional[float] = None,
                         at: Optional[float] = None) -> None:
        """True wheel angles [rad] (forward positive) and/or speeds [rad/s], integrated when
        ``integrate``; otherwise with ``at`` (this emulator's clock when the angles hold) later samples
        read angle + speed (t - at)."""
        with self._lock:
            self._wheel_at = at
            if right_angle is not None:
                self._wheel[0] = float(right_angle)
            if left_angle is not None:
                self._wheel[1] = float(left_angle)
            if right_speed is not None:
                self._speed[0] = float(right_speed)
            if left_speed is not None:
                self._speed[1] = float(left_speed)

    def last_command(self) -> Tuple[float, float]:
        """Wheel torques applied now (tau_rw, tau_lw) [N m]; zeros while the watchdog is tripped."""
        with self._lock:
            return tuple(self._torque)

    def ticks(self) -> Tuple[int, int]:
        wheel = self._wheel
        if self._wheel_at is not None and not self.integrate:
            wheel = first_order_hold(wheel, self._speed, self._wheel_at, self.clock())
        return ((C.angle_to_ticks(wheel[0], self.cal) - self._tick_zero[0]) * self.cal.right_sign,
                (C.angle_to_ticks(wheel[1], self.cal) - self._tick_zero[1]) * self.cal.left_sign)

    def _apply_command(self, msg):
        t = [msg.right_torque, msg.left_torque]
        self._saturated = any(abs(x) > self.max_torque for x in t)
        self._torque = [min(max(x, -self.max_torque), self.max_torque) for x in t]
        self._note_applied(self._torque)

    def _apply_zero(self):
        self._torque = [0.0, 0.0]

    def _reset_counters(self):
        # the quadrature counters restart at 0 wherever the wheels stand
        r, l = self.ticks()
        self._tick_zero = (self._tick_zero[0] + r * self.cal.right_sign, self._tick_zero[1] + l * self.cal.left_sign)

    def _step_model(self, dt):
        if self.integrate and 0 < dt < 0.5:
            self._wheel = [a + w * dt for a, w in zip(self._wheel, self._speed)]

    def _make_sample(self, kind, seq, time_us):
        r, l = self.ticks()
        wrap = lambda x: ((x + 2 ** 31) % 2 ** 32) - 2 ** 31   # the board's i32 counter wraps
        flags = self._flags() | (P.FLAG_SATURATED if self._saturated else 0)
        return P.BaseSample(seq, time_us, wrap(r), wrap(l), self._torque[0], self._torque[1], flags)


class WeldBoardEmulator(BoardEmulator):
    """Weld board beside the power source: gas valve and arc contactor relays, the power source's "arc
    established" and the gas flow switch as inputs, current and voltage read-back (12-bit ADC). The
    power source is :class:`wmm_sim.power_source.PowerSource` on this emulator's clock. Firmware rules
    (doc/protocol.md rule 5): the watchdog opens both relays by itself; a command with unknown bits is
    refused (BAD_VALUE, relays open, watchdog not fed); the arc going out with the contactor closed
    sends one ErrorReport(ARC_LOST) and sets flags.FAULT until the contactor opens."""

    FAULTS = FAULTS + WELD_FAULTS

    def __init__(self, link_path: Optional[str] = None, cal: Optional[C.WeldCalibration] = None,
                 power: Optional[PS.PowerSourceConfig] = None, **kw):
        super().__init__({P.BoardKind.WELD: link_path}, **kw)
        self.cal = cal or C.WeldCalibration()
        self.power = PS.PowerSource(power)
        self._outputs = 0
        self._last_cmd_seq = 0
        self._lost_reported = False
        self.bad_values = 0

    def outputs(self) -> Tuple[bool, bool]:
        """(gas valve open, arc contactor closed) now."""
        with self._lock:
            return bool(self._outputs & P.WELD_GAS), bool(self._outputs & P.WELD_ARC)

    def state(self) -> PS.PowerSourceState:
        """The power source now (what its inputs and read-backs show)."""
        with self._lock:
            return self.power.state(self.clock())

    def _set(self, outputs: int) -> None:
        self._outputs = outputs & P.WELD_OUTPUT_MASK
        self.power.set_outputs(bool(self._outputs & P.WELD_GAS), bool(self._outputs & P.WELD_ARC), self.clock())
        if not self._outputs & P.WELD_ARC:
            self._lost_reported = False

    def _handle(self, kind, port, msg):
        if isinstance(msg, P.WeldOutputCmd) and msg.outputs & ~P.WELD_OUTPUT_MASK:
            self.bad_values += 1
            self._set(0)                       # refused: both relays open, the watchdog is not fed
            self._send(port, P.ErrorReport(int(P.ErrorCode.BAD_VALUE), msg.outputs))
            return
        super()._handle(kind, port, msg)

    def _apply_command(self, msg):
        self._set(msg.outputs)
        self.power.set_setpoints(msg.current_setpoint, msg.voltage_setpoint)
        self._last_cmd_seq = msg.sequence

    def _apply_zero(self):
        self._set(0)

    def _inject_model(self, fault, count, duration):
        self.power.inject(fault, self.clock(), count=count, after=duration)

    def _step_model(self, dt):
        st = self.power.state(self.clock())
        if st.arc_lost and not self._lost_reported:
            self._lost_reported = True
            self._reports.append(P.ErrorReport(int(P.ErrorCode.ARC_LOST), int(st.burned_s * 1000) & 0xFFFFFFFF))

    def _make_sample(self, kind, seq, time_us):
        st = self.power.state(self.clock())
        ci, vi = C.adc_from_weld(st.current, st.voltage, self.cal)
        _, inputs, flags = PS.board_bits(st, self._watchdog_tripped)
        return P.WeldSample(seq, time_us, self._outputs, inputs, ci, vi, self.cal.adc_max,
                            self._last_cmd_seq & 0xFFFFFFFF, flags)

