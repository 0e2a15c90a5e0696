"""WMM board wire protocol (ROS-free; shared by the drivers and the board emulators). Spec: doc/protocol.md.

Frame on the wire::

    COBS( type:u8 | payload | crc16:u16 LE ) 0x00

CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over ``type | payload``; every multi-byte field is
little-endian; floats are IEEE-754 float32. COBS keeps 0x00 out of the frame body, so the receiver
resynchronises at the next 0x00 after any garbage. :class:`FrameDecoder` never raises and counts
every rejected frame by reason.
"""
from __future__ import annotations

import math
import struct
from collections import Counter
from dataclasses import dataclass, fields
from enum import IntEnum
from typing import ClassVar, Dict, List, Optional, Tuple, Type

# 2: WeldOutputCmd carries the procedure's current and voltage setpoints (float32 A, V; 0 = the power
# source's own setting). A board of another version fails the driver's hello with its version named.
PROTOCOL_VERSION = 2
DELIMITER = 0x00
MAX_FRAME = 64          # largest encoded frame (COBS body) a receiver accepts, without the delimiter


class BoardKind(IntEnum):
    """What answers on a port (one serial interface each; the arm board is a composite USB device)."""

    TOUCH = 1          # touch-sensor board: three potentiometers
    ARM_JOINTS = 2     # arm board, interface 0: three absolute joint encoders
    ARM_MOTORS = 3     # arm board, interface 1: three joint velocity servos
    BASE = 4           # base board: two wheel encoders + two wheel motor drivers
    WELD = 5           # weld I/O board beside the power source: gas valve, arc contactor, read-back


BOARD_NAMES = {BoardKind.TOUCH: 'touch-sensor board', BoardKind.ARM_JOINTS: 'arm board (joint sensors)',
               BoardKind.ARM_MOTORS: 'arm board (joint motors)', BoardKind.BASE: 'base board',
               BoardKind.WELD: 'weld board (power source I/O)'}


class ErrorCode(IntEnum):
    """Codes of :class:`ErrorReport` (board -> host)."""

    BAD_FRAME = 1        # the board rejected a frame (detail: count so far)
    UNSUPPORTED = 2      # message type not handled by this board (detail: the type)
    WATCHDOG = 3         # motor watchdog tripped: outputs forced to zero (detail: ms since last command)
    BAD_VALUE = 4        # command with NaN/inf: ignored, outputs zero (detail: field index)
    SENSOR_FAULT = 5     # ADC/encoder read failure (detail: channel)
    OVERCURRENT = 6      # motor driver fault (detail: channel)
    ARC_LOST = 7         # weld board: the arc went out with the contactor closed (detail: ms it burned)


# status flag bits of the sample/status messages
FLAG_WATCHDOG = 0x01      # motor outputs are zero because no valid command arrived in time
FLAG_SATURATED = 0x02     # a command was clipped to the board's limit
FLAG_FAULT = 0x04         # a hardware fault is latched (see ErrorReport)

# weld board: WeldOutputCmd.outputs / WeldSample.outputs (what the relays do) and WeldSample.inputs
WELD_GAS = 0x01           # outputs: gas valve open
WELD_ARC = 0x02           # outputs: arc contactor closed (the power source's trigger)
WELD_OUTPUT_MASK = WELD_GAS | WELD_ARC
WELD_ARC_ESTABLISHED = 0x01   # inputs: the power source's "arc established" (current flowing) signal
WELD_GAS_FLOW = 0x02          # inputs: the gas flow switch sees flow


@dataclass(frozen=True)
class Message:
    """Base of every message: ``TYPE`` code, struct ``FORMAT`` of the payload (little-endian)."""

    TYPE: ClassVar[int] = 0
    FORMAT: ClassVar[str] = '<'

    def pack(self) -> bytes:
        values = []
        for f in fields(self):
            v = getattr(self, f.name)
            values.extend(v if isinstance(v, tuple) else (v,))
        return struct.pack(self.FORMAT, *values)

    @classmethod
    def unpack(cls, payload: bytes) -> 'Message':
        flat = struct.unpack(cls.FORMAT, payload)
        layout = _LAYOUT.get(cls)
        if layout is None:
            layout = _LAYOUT[cls] = tuple(_TUPLE_LEN.get((cls, f.name), 0) for f in fields(cls))
        if not any(layout):
            return cls(*flat)
        args, i = [], 0
        for n in layout:
            if n:
                args.append(tuple(flat[i:i + n]))
                i += n
            else:
                args.append(flat[i])
                i += 1
        return cls(*args)


_TUPLE_LEN: Dict[Tuple[type, str], int] = {}
_LAYOUT: Dict[type, Tuple[int, ...]] = {}


def _tuple_field(cls, name, n):
    _TUPLE_LEN[(cls, name)] = n


@dataclass(frozen=True)
class HelloRequest(Message):
    """Host -> board: who are you? (sent at configure and after every reconnect)."""

    TYPE: ClassVar[int] = 0x01
    FORMAT: ClassVar[str] = '<B'
    protocol_version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class Hello(Message):
    """Board -> host: answer to :class:`HelloRequest`."""

    TYPE: ClassVar[int] = 0x02
    FORMAT: ClassVar[str] = '<BBBBBHHI'
    board: int                 # BoardKind
    protocol_version: int
    fw_major: int
    fw_minor: int
    fw_patch: int
    sample_rate_hz: int        # rate of the sample stream when enabled
    watchdog_ms: int           # motor watchdog timeout (0: no motors on this interface)
    serial_number: int


@dataclass(frozen=True)
class StreamControl(Message):
    """Host -> board: start (1) or stop (0) the sample stream."""

    TYPE: ClassVar[int] = 0x03
    FORMAT: ClassVar[str] = '<B'
    enable: int


@dataclass(frozen=True)
class Heartbeat(Message):
    """Both directions at 1 Hz: liveness when nothing else flows. It does NOT feed the motor watchdog."""

    TYPE: ClassVar[int] = 0x04
    FORMAT: ClassVar[str] = '<IH'
    uptime_ms: int
    flags: int


@dataclass(frozen=True)
class ErrorReport(Message):
    """Board -> host: something went wrong on the board (see :class:`ErrorCode`)."""

    TYPE: ClassVar[int] = 0x05
    FORMAT: ClassVar[str] = '<BI'
    code: int
    detail: int


@dataclass(frozen=True)
class TouchSample(Message):
    """Touch board -> host at 100 Hz: the three potentiometer ADC counts."""

    TYPE: ClassVar[int] = 0x10
    FORMAT: ClassVar[str] = '<IIHHHH'
    sequence: int              # u32, wraps
    device_time_us: int        # u32, wraps (~71.6 min)
    adc_rotary_1: int
    adc_rotary_2: int
    adc_linear: int
    adc_max: int


@dataclass(frozen=True)
class JointSample(Message):
    """Arm board (joint interface) -> host at 100 Hz: absolute encoder counts of th1..th3."""

    TYPE: ClassVar[int] = 0x20
    FORMAT: ClassVar[str] = '<IIIIIB'
    sequence: int
    device_time_us: int
    counts: Tuple[int, int, int]
    flags: int


@dataclass(frozen=True)
class JointVelocityCmd(Message):
    """Host -> arm board (motor interface): joint rates th1', th2', th3' [rad/s]; feeds the watchdog."""

    TYPE: ClassVar[int] = 0x21
    FORMAT: ClassVar[str] = '<Ifff'
    sequence: int
    velocity: Tuple[float, float, float]


@dataclass(frozen=True)
class ArmMotorStatus(Message):
    """Arm board (motor interface) -> host at 50 Hz: the joint rates actually applied."""

    TYPE: ClassVar[int] = 0x22
    FORMAT: ClassVar[str] = '<IIfffIB'
    sequence: int
    device_time_us: int
    applied: Tuple[float, float, float]
    last_cmd_sequence: int
    flags: int


@dataclass(frozen=True)
class BaseSample(Message):
    """Base board -> host at 100 Hz: accumulated wheel ticks (i32, wrap) and the torques applied."""

    TYPE: ClassVar[int] = 0x30
    FORMAT: ClassVar[str] = '<IIiiffB'
    sequence: int
    device_time_us: int
    right_ticks: int
    left_ticks: int
    right_torque: float
    left_torque: float
    flags: int


@dataclass(frozen=True)
class WheelTorqueCmd(Message):
    """Host -> base board: wheel torques tau_rw, tau_lw [N m]; feeds the watchdog."""

    TYPE: ClassVar[int] = 0x31
    FORMAT: ClassVar[str] = '<Iff'
    sequence: int
    right_torque: float
    left_torque: float


@dataclass(frozen=True)
class WeldSample(Message):
    """Weld board -> host at 100 Hz: relay states, power-source inputs and the current/voltage ADC counts."""

    TYPE: ClassVar[int] = 0x40
    FORMAT: ClassVar[str] = '<IIBBHHHIB'
    sequence: int
    device_time_us: int
    outputs: int               # WELD_GAS | WELD_ARC as the relays are now (zero on watchdog)
    inputs: int                # WELD_ARC_ESTABLISHED | WELD_GAS_FLOW
    current_adc: int           # weld current shunt amplifier, 0..adc_max
    voltage_adc: int           # arc voltage divider, 0..adc_max
    adc_max: int
    last_cmd_sequence: int
    flags: int                 # FLAG_WATCHDOG | FLAG_FAULT (FAULT: the arc was lost, latched until arc off)


@dataclass(frozen=True)
class WeldOutputCmd(Message):
    """Host -> weld board: gas valve and arc contactor (``outputs`` = WELD_GAS | WELD_ARC) and (version 2)
    the power source's current and voltage setpoints; feeds the watchdog."""

    TYPE: ClassVar[int] = 0x41
    FORMAT: ClassVar[str] = '<IBff'
    sequence: int
    outputs: int
    current_setpoint: float = 0.0    # [A] (0 = the power source's own setting)
    voltage_setpoint: float = 0.0    # [V]


_tuple_field(JointSample, 'counts', 3)
_tuple_field(JointVelocityCmd, 'velocity', 3)
_tuple_field(ArmMotorStatus, 'applied', 3)

MESSAGE_TYPES: Dict[int, Type[Message]] = {cls.TYPE: cls for cls in (
    HelloRequest, Hello, StreamControl, Heartbeat, ErrorReport, TouchSample, JointSample,
    JointVelocityCmd, ArmMotorStatus, BaseSample, WheelTorqueCmd, WeldSample, WeldOutputCmd)}

# what each board interface streams when enabled, and which commands it accepts
SAMPLE_TYPE = {BoardKind.TOUCH: TouchSample, BoardKind.ARM_JOINTS: JointSample,
               BoardKind.ARM_MOTORS: ArmMotorStatus, BoardKind.BASE: BaseSample, BoardKind.WELD: WeldSample}
COMMAND_TYPE = {BoardKind.ARM_MOTORS: JointVelocityCmd, BoardKind.BASE: WheelTorqueCmd,
                BoardKind.WELD: WeldOutputCmd}


# ------------------------------------------------------------------------------------------------
def _crc_table():
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xor-out); check '123456789' = 0x29B1.
    Table-driven (one lookup per byte): the firmware uses the same table."""
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[(crc >> 8) ^ byte]
    return crc


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: no 0x00 in the output, overhead 1 byte per 254."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> Optional[bytes]:
    """Inverse of :func:`cobs_encode`; None for an invalid encoding (zero byte or overrun)."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0 or i + code > n:
            return None
        block = data[i + 1:i + code]
        if 0 in block:
            return None
        out += block
        i += code
        if code < 255 and i < n:
            out.append(0)
    return bytes(out)


def encode(message: Message) -> bytes:
    """One complete wire frame (COBS body + 0x00 delimiter) for ``message``."""
    body = bytes([message.TYPE]) + message.pack()
    body += struct.pack('<H', crc16(body))
    return cobs_encode(body) + bytes([DELIMITER])


def decode_body(body: bytes) -> Tuple[Optional[Message], str]:
    """(message, '') or (None, reason) for one frame body between delimiters (COBS-encoded)."""
    if len(body) > MAX_FRAME:
        return None, 'oversize'
    raw = cobs_decode(body)
    if raw is None:
        return None, 'cobs'
    if len(raw) < 3:
        return None, 'short'
    payload, (crc,) = raw[:-2], struct.unpack('<H', raw[-2:])
    if crc16(payload) != crc:
        return None, 'crc'
    cls = MESSAGE_TYPES.get(payload[0])
    if cls is None:
        return None, 'unknown_type'
    if len(payload) - 1 != struct.calcsize(cls.FORMAT):
        return None, 'length'
    try:
        msg = cls.unpack(payload[1:])
    except (struct.error, TypeError, ValueError):
        return None, 'length'
    if 'f' in cls.FORMAT:
        for v in _flat_values(msg):
            if isinstance(v, float) and not math.isfinite(v):
                return None, 'non_finite'
    return msg, ''


def _flat_values(msg: Message):
    for f in fields(msg):
        v = getattr(msg, f.name)
        yield from (v if isinstance(v, tuple) else (v,))


REJECT_REASONS = ('oversize', 'cobs', 'short', 'crc', 'unknown_type', 'length', 'non_finite')


class FrameDecoder:
    """Streaming decoder: ``feed(bytes) -> [Message]``; never raises.

    Bytes accumulate up to the next 0x00; that frame is decoded or rejected (``rejected[reason]``
    counts it). A run longer than ``MAX_FRAME`` without a delimiter is dropped as one 'oversize'
    frame and the decoder skips to the next delimiter, so any garbage costs at most the frames it
    overlaps. Empty frames (0x00 0x00, used as a line flush) are ignored.
    """

    def __init__(self, max_frame: int = MAX_FRAME):
        self.max_frame = max_frame
        self._buf = bytearray()
        self._overflow = False
        self.frames_ok = 0
        self.bytes_in = 0
        self.rejected: Counter = Counter()

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def reset(self) -> None:
        """Forget a partial frame (after a reconnect); the counters are kept."""
        self._buf.clear()
        self._overflow = False

    def feed(self, data: bytes) -> List[Message]:
        out: List[Message] = []
        try:
            data = bytes(data)
        except (TypeError, ValueError):
            self.rejected['not_bytes'] += 1
            return out
        self.bytes_in += len(data)
        start = 0
        while True:
            end = data.find(b'\x00', start)
            chunk = data[start:] if end < 0 else data[start:end]
            if not self._overflow:
                self._buf += chunk
                if len(self._buf) > self.max_frame:
                    self._overflow = True
                    self._buf.clear()
            if end < 0:
                return out
            if self._overflow:
                self.rejected['oversize'] += 1
                self._overflow = False
            elif self._buf:
                msg, reason = decode_body(bytes(self._buf))
                if msg is None:
                    self.rejected[reason] += 1
                else:
                    self.frames_ok += 1
                    out.append(msg)
            self._buf.clear()
            start = end + 1
