"""The generated CDR serialisers (wmm_sim.bag.cdr) against rclpy's, for every type the stack records."""
import math
import random
import struct

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser import definition as d

from wmm_control import topics as T
from wmm_sim.bag import cdr

# every topic type, and the nested-sequence types the sim's markers and diagnostics use in full
TYPES = sorted({t.type for t in T.TOPICS} | {'visualization_msgs/msg/Marker', 'diagnostic_msgs/msg/DiagnosticStatus',
                                             'geometry_msgs/msg/PoseWithCovariance', 'std_msgs/msg/Header'})
INT_RANGE = {'int8': (-128, 127), 'uint8': (0, 255), 'int16': (-2**15, 2**15 - 1), 'uint16': (0, 2**16 - 1),
             'int32': (-2**31, 2**31 - 1), 'uint32': (0, 2**32 - 1), 'int64': (-2**63, 2**63 - 1),
             'uint64': (0, 2**64 - 1)}
TEXT = ['', 'a', 'bc', 'seam', 'torch ✓', 'naïve-ünïcode', 'x' * 13]


def _basic(rng, name):
    if name == 'boolean':
        return rng.random() < 0.5
    if name == 'octet':
        return bytes([rng.randrange(256)])
    if name in ('float', 'double'):
        v = rng.choice([0.0, -1.5, rng.uniform(-1e6, 1e6), rng.uniform(-1, 1)])
        return struct.unpack('<f', struct.pack('<f', v))[0] if name == 'float' else v
    lo, hi = INT_RANGE[name]
    return rng.choice([lo, hi, 0, rng.randint(lo, hi)])


def _value(rng, t, depth):
    if isinstance(t, d.BasicType):
        return _basic(rng, t.typename)
    if isinstance(t, d.AbstractString):
        return rng.choice(TEXT)
    if isinstance(t, d.NamespacedType):
        return random_message(rng, cdr.message_class_of(t), depth + 1)
    if isinstance(t, d.Array):
        return [_value(rng, t.value_type, depth) for _ in range(t.size)]
    if isinstance(t, d.AbstractSequence):
        n = rng.choice([0, 1, 3]) if depth < 3 else 0
        if isinstance(t, d.BoundedSequence):
            n = min(n, t.maximum_size)
        return [_value(rng, t.value_type, depth) for _ in range(n)]
    raise AssertionError(t)


def random_message(rng, cls, depth=0):
    m = cls()
    for name, t in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES):
        setattr(m, name, _value(rng, t, depth))      # through the setters: rosidl's own types and checks
    return m


@pytest.mark.parametrize('one_pack', [True, False], ids=['one_pack', 'runs'])
@pytest.mark.parametrize('type_name', TYPES)
def test_generated_serialiser_decodes_to_the_message_and_matches_rclpy(type_name, one_pack):
    cls = T.message_class(type_name)
    f = cdr.serializer(cls, one_pack=one_pack)
    assert f is not None, f'{type_name}: no generated serialiser (a field type the module should cover)'
    rng = random.Random(type_name)
    for k in range(150):
        m = cls() if k == 0 else random_message(rng, cls)
        ours, theirs = f(m), serialize_message(m)
        assert ours[:4] == cdr.ENCAPSULATION
        assert deserialize_message(ours, cls) == m
        # rclpy's buffer is its size estimate (>= the encoding), its padding left uninitialised: every
        # byte we write that is not padding (padding is 0 here) is rclpy's byte
        assert len(theirs) >= len(ours)
        diff = [i for i, b in enumerate(ours) if b != 0 and b != theirs[i]]
        assert not diff, f'{type_name}: bytes differ at {diff[:8]}\n{ours.hex()}\n{theirs.hex()}'


def test_dds_take_length_is_the_encoding_length():
    """What a raw DDS reader takes has no trailing padding (checked on this rmw: 45 bytes for an empty
    TrackingError, 5 for a Bool); the generated serialiser writes the same lengths."""
    from std_msgs.msg import Bool
    from wmm_msgs.msg import TrackingError
    assert len(cdr.serialize(TrackingError())) == 45
    assert len(cdr.serialize(Bool())) == 5


def test_nan_and_infinity_pass_through():
    from wmm_msgs.msg import TrackingError
    m = TrackingError()
    m.e1, m.e2, m.e3 = math.nan, math.inf, -math.inf
    back = deserialize_message(cdr.serialize(m), TrackingError)
    assert math.isnan(back.e1) and back.e2 == math.inf and back.e3 == -math.inf


def test_a_type_it_does_not_generate_falls_back_to_rclpy():
    from std_msgs.msg import ByteMultiArray          # byte[]: an octet sequence, not generated
    assert cdr.serializer(ByteMultiArray) is None
    m = ByteMultiArray(data=[b'a', b'\x00', b'\xff'])
    assert cdr.serialize(m) == serialize_message(m)


def test_a_value_struct_cannot_pack_is_a_type_error():
    """A value put past the setters' checks (object.__setattr__ on the slot) is a clear error (rclpy's
    serialiser aborts the process on it: not a fallback)."""
    from wmm_msgs.msg import TrackingError
    m = TrackingError()
    object.__setattr__(m, '_e1', 'not a number')
    with pytest.raises(TypeError, match='TrackingError: a field value cannot be serialised'):
        cdr.serialize(m)


def test_one_pack_covers_every_step_topic_and_leaves_message_sequences_to_the_runs():
    """Every type of a lockstep step is encoded by one Struct.pack; the markers and the diagnostics
    (sequences of messages) by the run-by-run encoder; both give the same bytes."""
    one = {t for t in TYPES if getattr(cdr.serializer(T.message_class(t)), 'source', '').startswith('def serialize_cdr')}
    assert {'wmm_msgs/msg/TrackingError', 'sensor_msgs/msg/JointState', 'nav_msgs/msg/Odometry',
            'rosgraph_msgs/msg/Clock', 'wmm_msgs/msg/WeldState', 'wmm_msgs/msg/CycleCommand'} <= one
    assert 'visualization_msgs/msg/MarkerArray' not in one and 'diagnostic_msgs/msg/DiagnosticArray' not in one
    rng = random.Random(3)
    for t in sorted(one):
        cls = T.message_class(t)
        for _ in range(20):
            m = random_message(rng, cls)
            assert cdr.serializer(cls)(m) == cdr.serializer(cls, one_pack=False)(m), t


def test_one_pack_shapes_are_bounded():
    """A string whose length keeps changing makes a new Struct per length: the cache is bounded."""
    from wmm_msgs.msg import WeldState
    f = cdr.serializer(WeldState)
    for n in range(cdr._SHAPES_MAX + 40):
        m = WeldState(reason='r' * n)
        assert deserialize_message(f(m), WeldState) == m
    structs = f.__globals__['_structs']
    assert 0 < len(structs) <= cdr._SHAPES_MAX
