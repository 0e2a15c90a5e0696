"""CDR serialisation of rosidl messages in Python, generated per message type (issue 15).

The composed sim's recorder stores the CDR bytes of every message the in-process bus delivers (a bag holds
CDR, as ``ros2 bag record`` does). ``rclpy.serialization.serialize_message`` costs ~20-30 us a message (the
Python -> C conversion of every field, then Fast CDR); a 100 Hz composed step records 13 messages, so it was
a third of a recorded step. :func:`serializer` compiles, once per message class, one Python function:
- where the message's variable parts are strings and sequences of basic types or strings (every topic of a
  step), ONE ``Struct.pack`` of the whole message, the Struct looked up by the message's shape (its
  strings' byte lengths and its sequences' counts) (:func:`_one_pack`; 0.2-2.3 us a message, ~2.3x less
  than the encoder below for a step's 13 types);
- else (sequences of messages: markers, diagnostics) precompiled ``struct.Struct`` s run by run:
  consecutive fixed-size fields (nested messages flattened) are one ``pack`` each, for the 8 possible
  alignments of the run's start.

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
_SERIALIZERS: Dict[Tuple[type, bool], Optional[Callable]] = {}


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


# ---------------------------------------------------------------------------------- one pack a message
# A message whose variable parts are only strings and sequences of basic types or strings (every topic of
# the step but the markers and diagnostics, which hold sequences of messages) is encoded by ONE
# ``Struct.pack``: the generated function reads its strings and sequences, looks up the Struct of that
# shape (the byte length of each string, the count of each sequence: the offsets and so the padding
# depend on nothing else) and packs the header, every field, the padding and the bytes of every string
# and sequence at once. ~2x cheaper than the run-by-run encoder above (bytearray appends, a pack per
# run), which still encodes the rest.
_SHAPES_MAX = 512       # Structs kept per message class (a string of changing length makes new shapes)


def _plan(cls: type, acc: str, out: list) -> None:
    """The fields of ``cls`` reached through ``acc``, nested messages inlined, as (kind, ...) items:
    ('basic', code, size, acc), ('string', acc), ('seq', code, size, acc, fixed_size_or_None),
    ('strings', acc, fixed_size_or_None). Unsupported: a sequence or array of messages, wide strings,
    octet arrays."""
    from rosidl_parser import definition as d
    for slot, t in zip(cls.__slots__, cls.SLOT_TYPES):
        a = f'{acc}.{slot}'
        if isinstance(t, d.BasicType):
            if t.typename not in _BASIC:
                raise Unsupported(t.typename)
            out.append(('basic', *_BASIC[t.typename], a))
        elif isinstance(t, d.AbstractWString):
            raise Unsupported('wstring')
        elif isinstance(t, d.AbstractString):
            out.append(('string', a))
        elif isinstance(t, d.NamespacedType):
            _plan(message_class_of(t), a, out)
        elif isinstance(t, (d.Array, d.AbstractSequence)):
            vt = t.value_type
            size = t.size if isinstance(t, d.Array) else None
            if isinstance(vt, d.BasicType) and vt.typename in _BASIC and vt.typename != 'octet':
                out.append(('seq', *_BASIC[vt.typename], a, size))
            elif isinstance(vt, d.AbstractString) and not isinstance(vt, d.AbstractWString):
                out.append(('strings', a, size))
            else:
                raise Unsupported(f'{type(t).__name__} of {vt}')
        else:
            raise Unsupported(type(t).__name__)


def _shape_format(plan: list, shape: tuple) -> struct.Struct:
    """The Struct of one shape: ``shape`` holds, in plan order, each string's byte length, each
    sequence's element count and each string sequence's count then its strings' byte lengths."""
    fmt, off, k = ['<4s'], 0, 0

    def align(n):
        nonlocal off
        pad = -off % n
        if pad:
            fmt.append('x' * pad)
        off += pad

    def count():                    # a sequence's or a string's uint32 length
        nonlocal off
        align(4)
        fmt.append('I')
        off += 4

    def string(n):
        nonlocal off
        count()
        fmt.append(f'{n + 1}s')         # the NUL: 's' pads with zero bytes
        off += n + 1

    for item in plan:
        kind = item[0]
        if kind == 'basic':
            align(item[2])
            fmt.append(item[1])
            off += item[2]
        elif kind == 'string':
            string(shape[k])
            k += 1
        elif kind == 'seq':
            n = shape[k]
            k += 1
            if item[4] is None:
                count()
            if n:
                align(item[2])      # Fast CDR does not align an empty sequence's elements
            fmt.append(f'{n * item[2]}s')
            off += n * item[2]
        else:                       # strings
            n = shape[k]
            k += 1
            if item[2] is None:
                count()
            for _ in range(n):
                string(shape[k])
                k += 1
    return struct.Struct(''.join(fmt))


def _strings_args(encoded: list) -> list:
    out = []
    for e in encoded:
        out.append(len(e) + 1)
        out.append(e)
    return out


def _one_pack(cls: type) -> Callable[[object], bytes]:
    """``serialize_cdr(m) -> bytes`` packing message class ``cls`` in one Struct call (Unsupported when
    its plan has a part this does not cover: the run-by-run encoder then)."""
    plan: list = []
    _plan(cls, 'm', plan)
    env: Dict[str, object] = {'_ENC': ENCAPSULATION, '_structs': {}, '_plan': plan, '_shape_format': _shape_format,
                              '_strings_args': _strings_args, '_pack': struct.pack, '_MAX': _SHAPES_MAX}
    body, shape, args = [], [], ['_ENC']
    for i, item in enumerate(plan):
        kind = item[0]
        if kind == 'basic':
            args.append(item[3])
        elif kind == 'string':
            body.append(f's{i} = {item[1]}.encode()')
            shape.append(f'len(s{i})')
            args += [f'len(s{i}) + 1', f's{i}']
        elif kind == 'seq':
            code, size, a, fixed = item[1:]
            body.append(f'v{i} = {a}')
            shape.append(f'len(v{i})')
            if fixed is None:
                args.append(f'len(v{i})')
            if code == '?':          # bool sequences and arrays are lists
                body.append(f'b{i} = bytes(v{i})')
            else:                    # numeric: array.array (sequences) or numpy (fixed arrays), native LE
                body.append(f'b{i} = v{i}.tobytes() if hasattr(v{i}, "tobytes") else '
                            f'_pack("<%d{code}" % len(v{i}), *v{i})')
            args.append(f'b{i}')
        else:
            a, fixed = item[1:]
            body.append(f'l{i} = [e.encode() for e in {a}]')
            shape.append(f'len(l{i})')
            shape.append(f'*[len(e) for e in l{i}]')
            if fixed is None:
                args.append(f'len(l{i})')
            args.append(f'*_strings_args(l{i})')
    lines = ['def serialize_cdr(m):', *('    ' + b for b in body)]
    if shape:
        lines.append(f'    shape = ({", ".join(shape)},)')
    else:
        lines.append('    shape = ()')
    lines += ['    S = _structs.get(shape)',
              '    if S is None:',
              '        if len(_structs) >= _MAX:',
              '            _structs.clear()',
              '        S = _structs[shape] = _shape_format(_plan, shape)',
              f'    return S.pack({", ".join(args)})']
    src = '\n'.join(lines) + '\n'
    exec(compile(src, f'<cdr1 {cls.__module__}.{cls.__name__}>', 'exec'), env)  # noqa: S102 - our own source
    fn = env['serialize_cdr']
    fn.source = src
    return fn


def serializer(cls: type, one_pack: bool = True) -> Optional[Callable[[object], bytes]]:
    """The generated CDR serialiser of message class ``cls`` (``f(msg) -> bytes``), or None when it has
    a field type this module does not generate (use rclpy's). ``one_pack``: the one-Struct encoder where
    the type allows it (False: always the run-by-run one; the tests compare both)."""
    key = (cls, one_pack)
    if key in _SERIALIZERS:
        return _SERIALIZERS[key]
    if one_pack:
        try:
            f = _SERIALIZERS[key] = _one_pack(cls)
            return f
        except Unsupported:
            pass
    try:
        body = _body(cls)
    except Unsupported:
        _SERIALIZERS[key] = None
        return None

    def serialize_cdr(msg) -> bytes:
        o = bytearray(ENCAPSULATION)
        body(msg, o)
        return bytes(o)

    _SERIALIZERS[key] = serialize_cdr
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
