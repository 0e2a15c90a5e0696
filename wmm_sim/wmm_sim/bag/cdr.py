"""CDR serialisation of rosidl messages in Python, generated per message type (issue 15).

The composed sim's recorder stores the CDR bytes of every message the in-process bus delivers (a bag holds
CDR, as ``ros2 bag record`` does). ``rclpy.serialization.serialize_message`` costs ~20-30 us a message (the
Python -> C conversion of every field, then Fast CDR); a 100 Hz composed step records 13 messages, so it was
a third of a recorded step. :func:`serializer` compiles, once per message class, one Python function
that packs the fields with precompiled ``struct.Struct`` s: consecutive fixed-size fields (nested messages
flattened) are one ``pack`` each, for the 8 possible alignments of the run's start.

The encoding is plain CDR (XCDR1, little endian), what rmw_fastrtps_cpp writes on Jazzy:
- a 4-byte encapsulation header ``00 01 00 00`` (CDR_LE); alignment is relative to the byte after it;
- every primitive aligned to its own size (bool/octet/int8 1, ... float64/int64 8);
- a string: uint32 length including the NUL, the UTF-8 bytes, the NUL;
- a sequence: uint32 count, then the elements (aligned only when there is at least one: Fast CDR does not
  align an empty sequence's elements); a fixed array: the elements alone;
- no padding after the last field: what a reader takes from DDS (``raw=True``) is exactly that long.
``serialize_message`` 's buffers can be longer: rmw_fastrtps sizes them by its estimate (which reserves
the alignment of empty sequences and a trailing pad) and leaves padding bytes uninitialised. All decode
to the same message, which ``test_cdr`` checks for every recorded type, with random values, against
``deserialize_message``, and byte for byte against ``serialize_message`` outside the padding.

Types this does not generate (wchar, wstring, long double, octet sequences) fall back to rclpy's
serialiser. A value of the wrong type (set on the slot past rosidl's setters) is a TypeError here, where
rclpy's conversion would abort the process on an assertion.
"""
from __future__ import annotations

import struct
from array import array
from typing import Callable, Dict, List, Optional, Tuple

__all__ = ['serializer', 'serialize', 'message_class_of', 'ENCAPSULATION', 'Unsupported']

ENCAPSULATION = b'\x00\x01\x00\x00'      # CDR, little endian
# struct code and size of each rosidl basic type this encoder packs
_BASIC = {
    'boolean': ('?', 1), 'octet': ('c', 1), 'int8': ('b', 1), 'uint8': ('B', 1), 'int16': ('h', 2),
    'uint16': ('H', 2), 'int32': ('i', 4), 'uint32': ('I', 4), 'int64': ('q', 8), 'uint64': ('Q', 8),
    'float': ('f', 4), 'double': ('d', 8), 'short': ('h', 2), 'unsigned short': ('H', 2), 'long': ('i', 4),
    'unsigned long': ('I', 4), 'long long': ('q', 8), 'unsigned long long': ('Q', 8),
}
_PAD = tuple(bytes(k) for k in range(8))


class Unsupported(TypeError):
    """A field type this encoder does not generate (the caller uses rclpy's serialiser)."""


def _struct_by_residue(fields: List[Tuple[str, int]]) -> Tuple[struct.Struct, ...]:
    """For each start offset mod 8, the Struct that packs ``fields`` ((code, size) each) with CDR's
    alignment padding as pad bytes."""
    out = []
    for r in range(8):
        off, fmt = r, '<'
        for code, size in fields:
            pad = -off % size
            fmt += 'x' * pad + code
            off += pad + size
        out.append(struct.Struct(fmt))
    return tuple(out)


def message_class_of(t) -> type:
    """The Python class of a rosidl ``NamespacedType`` (``pkg/msg/Name``)."""
    from wmm_control.topics import message_class
    return message_class('/'.join([*t.namespaces, t.name]))


class _Gen:
    """Writes the source of one message class's encoder: ``def enc(m, o)`` appends m's CDR to bytearray
    ``o`` (whose first 4 bytes are the encapsulation, so the CDR offset is ``len(o) - 4``)."""

    def __init__(self) -> None:
        self.lines: List[str] = []
        self.env: Dict[str, object] = {'_PAD': _PAD, '_array': array, '_pack': struct.pack}
        self.run: List[Tuple[str, int, str]] = []     # pending fixed fields: (code, size, accessor)
        self.n = 0

    def name(self, prefix: str, value) -> str:
        self.n += 1
        key = f'{prefix}{self.n}'
        self.env[key] = value
        return key

    def emit(self, line: str, indent: int = 1) -> None:
        self.lines.append('    ' * indent + line)

    def flush(self) -> None:
        if not self.run:
            return
        s = self.name('_S', _struct_by_residue([(c, z) for c, z, _ in self.run]))
        args = ', '.join(a for _, _, a in self.run)
        self.emit(f'o += {s}[(len(o) + 4) & 7].pack({args})')
        self.run = []

    def var(self, expr: str) -> str:
        self.n += 1
        v = f'v{self.n}'
        self.emit(f'{v} = {expr}')
        return v

    def string(self, acc: str, indent: int = 1) -> None:
        self.n += 1
        s = f's{self.n}'
        self.emit(f'{s} = {acc}.encode()', indent)
        self.emit(f'o += _PAD[-len(o) & 3]', indent)
        self.emit(f'o += _pack("<I", len({s}) + 1); o += {s}; o.append(0)', indent)

    def members(self, cls: type, acc: str) -> None:
        """The fields of ``cls`` reached through ``acc`` (nested messages inlined)."""
        from rosidl_parser import definition as d
        for slot, t in zip(cls.__slots__, cls.SLOT_TYPES):
            a = f'{acc}.{slot}'
            if isinstance(t, d.BasicType):
                if t.typename not in _BASIC:
                    raise Unsupported(t.typename)
                code, size = _BASIC[t.typename]
                self.run.append((code, size, a))
            elif isinstance(t, d.AbstractWString):
                raise Unsupported('wstring')
            elif isinstance(t, d.AbstractString):
                self.flush()
                self.string(a)
            elif isinstance(t, d.NamespacedType):
                self.members(message_class_of(t), a)
            elif isinstance(t, d.Array):
                self.flush()
                self.array(t.value_type, a, t.size)
            elif isinstance(t, d.AbstractSequence):
                self.flush()
                v = self.var(a)
                self.emit(f'o += _PAD[-len(o) & 3]; o += _pack("<I", len({v}))')
                self.array(t.value_type, v, None)
            else:
                raise Unsupported(type(t).__name__)

    def array(self, vt, acc: str, size: Optional[int]) -> None:
        """The elements of a fixed array (``size``) or of a sequence (its count already written)."""
        from rosidl_parser import definition as d
        if isinstance(vt, d.BasicType):
            if vt.typename not in _BASIC or vt.typename == 'octet':
                raise Unsupported(f'{vt.typename} array')
            code, z = _BASIC[vt.typename]
            v = acc if size is None else self.var(acc)
            self.emit(f'if len({v}):')
            if z > 1:
                self.emit(f'o += _PAD[(4 - len(o)) & {z - 1}]', 2)
            if code == '?':          # bool arrays are lists
                self.emit(f'o += _pack("<%d?" % len({v}), *{v})', 2)
            else:                    # numeric: array.array (sequences) or numpy (fixed arrays), native LE
                self.emit(f'o += {v}.tobytes() if hasattr({v}, "tobytes") else _pack("<%d{code}" % len({v}), *{v})', 2)
        elif isinstance(vt, d.AbstractWString):
            raise Unsupported('wstring')
        elif isinstance(vt, d.AbstractString):
            self.n += 1
            e = f'e{self.n}'
            self.emit(f'for {e} in {acc}:')
            self.string(e, 2)
        elif isinstance(vt, d.NamespacedType):
            sub = self.name('_enc', _body(message_class_of(vt)))
            self.n += 1
            e = f'e{self.n}'
            self.emit(f'for {e} in {acc}:')
            self.emit(f'{sub}({e}, o)', 2)
        else:
            raise Unsupported(type(vt).__name__)


_BODIES: Dict[type, Callable] = {}
_SERIALIZERS: Dict[type, Optional[Callable]] = {}


def _body(cls: type) -> Callable:
    """``enc(m, o)``: append the CDR of message ``m`` (class ``cls``) to ``o``."""
    fn = _BODIES.get(cls)
    if fn is None:
        g = _Gen()
        g.members(cls, 'm')
        g.flush()
        src = 'def enc(m, o):\n' + ('\n'.join(g.lines) if g.lines else '    pass') + '\n'
        exec(compile(src, f'<cdr {cls.__module__}.{cls.__name__}>', 'exec'), g.env)  # noqa: S102 - our own source
        fn = _BODIES[cls] = g.env['enc']
        fn.source = src
    return fn


def serializer(cls: type) -> Optional[Callable[[object], bytes]]:
    """The generated CDR serialiser of message class ``cls`` (``f(msg) -> bytes``), or None when it has
    a field type this module does not generate (use rclpy's)."""
    if cls in _SERIALIZERS:
        return _SERIALIZERS[cls]
    try:
        body = _body(cls)
    except Unsupported:
        _SERIALIZERS[cls] = None
        return None

    def serialize_cdr(msg) -> bytes:
        o = bytearray(ENCAPSULATION)
        body(msg, o)
        return bytes(o)

    _SERIALIZERS[cls] = serialize_cdr
    return serialize_cdr


def serialize(msg) -> bytes:
    """CDR of ``msg``: the generated serialiser, or rclpy's for a type it does not generate.

    A value the setters would have refused (put on the slot directly) raises TypeError: rclpy's
    conversion asserts on it and aborts the process."""
    f = serializer(type(msg))
    if f is None:
        from rclpy.serialization import serialize_message
        return serialize_message(msg)
    try:
        return f(msg)
    except (struct.error, TypeError, AttributeError, UnicodeEncodeError) as exc:
        raise TypeError(f'{type(msg).__module__}.{type(msg).__name__}: a field value cannot be serialised '
                        f'({exc})') from None
