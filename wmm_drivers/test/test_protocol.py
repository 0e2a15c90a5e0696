"""Wire protocol: round trips, CRC/COBS reference values, and a decoder that never raises (hypothesis)."""
import struct

import pytest
from hypothesis import given, settings, strategies as st

from wmm_drivers import protocol as P

# float32-representable values so the round trip is exact
SAMPLES = [
    P.HelloRequest(),
    P.Hello(int(P.BoardKind.BASE), P.PROTOCOL_VERSION, 1, 2, 3, 100, 200, 0xDEADBEEF),
    P.StreamControl(1),
    P.Heartbeat(123456, P.FLAG_WATCHDOG),
    P.ErrorReport(int(P.ErrorCode.WATCHDOG), 250),
    P.TouchSample(0xFFFFFFFF, 17, 0, 2048, 4095, 4095),
    P.JointSample(5, 99, (0, 8192, 16383), 0),
    P.JointVelocityCmd(7, (0.5, -0.25, 1.0)),
    P.ArmMotorStatus(1, 2, (0.125, 0.0, -2.0), 7, P.FLAG_SATURATED),
    P.BaseSample(3, 4, -2 ** 31, 2 ** 31 - 1, 0.5, -0.75, 0),
    P.WheelTorqueCmd(9, -1.5, 2.25),
    P.WeldSample(0xFFFFFFFE, 12345, P.WELD_GAS | P.WELD_ARC, P.WELD_ARC_ESTABLISHED | P.WELD_GAS_FLOW,
                 1440, 1200, 4095, 77, P.FLAG_FAULT),
    P.WeldOutputCmd(11, P.WELD_GAS),
    P.WeldOutputCmd(12, P.WELD_GAS | P.WELD_ARC, 160.0, 22.5),     # version 2: the setpoints
]


def test_every_message_type_has_a_round_trip_case():
    assert {type(m) for m in SAMPLES} == set(P.MESSAGE_TYPES.values())


@pytest.mark.parametrize('msg', SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(msg):
    frame = P.encode(msg)
    assert frame.endswith(b'\x00') and b'\x00' not in frame[:-1]
    dec = P.FrameDecoder()
    assert dec.feed(frame) == [msg]
    assert dec.rejected_total == 0 and dec.frames_ok == 1


def test_crc_reference_value():
    assert P.crc16(b'123456789') == 0x29B1          # CRC-16/CCITT-FALSE check value


@given(st.binary(max_size=700))
def test_cobs_round_trip(data):
    enc = P.cobs_encode(data)
    assert 0 not in enc
    assert P.cobs_decode(enc) == data


def test_byte_by_byte_feed_equals_bulk_feed():
    stream = b''.join(P.encode(m) for m in SAMPLES)
    dec = P.FrameDecoder()
    out = []
    for b in stream:
        out += dec.feed(bytes([b]))
    assert out == SAMPLES


def test_bad_crc_is_counted_and_next_frame_recovered():
    good = P.encode(SAMPLES[5])
    raw = P.cobs_decode(good[:-1])
    bad = P.cobs_encode(raw[:-2] + struct.pack('<H', P.crc16(raw[:-2]) ^ 1)) + b'\x00'
    dec = P.FrameDecoder()
    assert dec.feed(bad + good) == [SAMPLES[5]]
    assert dec.rejected == {'crc': 1}


def test_wrong_length_unknown_type_and_nan_are_rejected():
    def frame(body):
        return P.cobs_encode(body + struct.pack('<H', P.crc16(body))) + b'\x00'
    dec = P.FrameDecoder()
    out = dec.feed(frame(bytes([P.TouchSample.TYPE, 1, 2, 3])) + frame(bytes([0x7F, 1]))
                   + frame(bytes([P.WheelTorqueCmd.TYPE]) + struct.pack('<Iff', 1, float('nan'), 0.0))
                   + frame(b'\x10') + P.cobs_encode(b'\x10\x01') + b'\x00')
    assert out == []
    assert dec.rejected == {'length': 2, 'unknown_type': 1, 'non_finite': 1, 'short': 1}


def test_oversize_run_is_one_rejection():
    dec = P.FrameDecoder()
    assert dec.feed(b'\x01' * 500 + b'\x00' + P.encode(SAMPLES[0])) == [SAMPLES[0]]
    assert dec.rejected == {'oversize': 1}


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=2000))
def test_random_bytes_never_raise(data):
    dec = P.FrameDecoder()
    out = dec.feed(data)
    assert all(isinstance(m, P.Message) for m in out)
    frames = data.count(b'\x00')
    # every delimited non-empty chunk is either a frame or a counted rejection
    assert dec.frames_ok + dec.rejected_total <= frames + 1


def _chunks(data):
    return [c for c in data.split(b'\x00')]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(range(len(SAMPLES))), min_size=1, max_size=8), st.data())
def test_mutated_frames_counted_and_garbage_recovered(indices, data):
    """Mutate frames (flip / delete / insert bytes); garbage before; valid frames after must decode."""
    stream = bytearray(data.draw(st.binary(max_size=100)))           # leading garbage
    mutated = 0
    for i in indices:
        frame = bytearray(P.encode(SAMPLES[i]))
        kind = data.draw(st.sampled_from(['flip', 'delete', 'insert']))
        pos = data.draw(st.integers(0, len(frame) - 2))
        if kind == 'flip':
            frame[pos] ^= data.draw(st.integers(1, 255))
        elif kind == 'delete':
            del frame[pos]
        else:
            frame.insert(pos, data.draw(st.integers(1, 255)))
        stream += frame
        mutated += 1
    stream += b'\x00'                                                  # close any open garbage
    tail = list(SAMPLES)
    for m in tail:
        stream += P.encode(m)
    dec = P.FrameDecoder()
    out = dec.feed(bytes(stream))
    assert out[-len(tail):] == tail                                    # recovered after the garbage
    chunks = [c for c in bytes(stream).split(b'\x00') if c]
    # every non-empty delimited chunk is accounted for: decoded or counted as rejected
    assert dec.frames_ok + dec.rejected_total == len(chunks)
    # a mutated frame may rarely stay valid (e.g. insert into a float); it must still be a real message
    assert all(isinstance(m, P.Message) for m in out)


# ------------------------------------------------------------------------------------------ weld board
def _frame(body):
    return P.cobs_encode(body + struct.pack('<H', P.crc16(body))) + b'\x00'


def test_weld_board_kind_and_its_sample_and_command_types():
    assert P.BoardKind.WELD == 5 and 'weld' in P.BOARD_NAMES[P.BoardKind.WELD]
    assert P.SAMPLE_TYPE[P.BoardKind.WELD] is P.WeldSample
    assert P.COMMAND_TYPE[P.BoardKind.WELD] is P.WeldOutputCmd
    # the wire budget of doc/protocol.md: type + payload + CRC, COBS + delimiter
    assert len(P.encode(P.WeldSample(1, 2, 3, 1, 4095, 4095, 4095, 9, 0))) == 1 + 21 + 2 + 2
    assert P.WELD_OUTPUT_MASK == P.WELD_GAS | P.WELD_ARC == 0x03


def test_weld_frames_of_the_wrong_length_or_crc_are_rejected_and_the_stream_recovers():
    good = P.WeldOutputCmd(5, P.WELD_GAS | P.WELD_ARC)
    sample = P.WeldSample(1, 2, P.WELD_GAS, 0, 0, 2400, 4095, 4, 0)
    short_cmd = _frame(bytes([P.WeldOutputCmd.TYPE]) + struct.pack('<I', 5))              # outputs missing
    long_sample = _frame(bytes([P.WeldSample.TYPE]) + sample.pack() + b'\x01')
    raw = P.cobs_decode(P.encode(good)[:-1])
    bad_crc = P.cobs_encode(raw[:-2] + struct.pack('<H', P.crc16(raw[:-2]) ^ 0x8000)) + b'\x00'
    dec = P.FrameDecoder()
    out = dec.feed(short_cmd + long_sample + bad_crc + P.encode(good) + P.encode(sample))
    assert out == [good, sample]
    assert dec.rejected == {'length': 2, 'crc': 1}


def test_weld_frames_cut_anywhere_still_decode_once_whole():
    stream = P.encode(P.WeldOutputCmd(1, 0)) + P.encode(P.WeldSample(2, 3, 0, 0, 0, 0, 4095, 1, P.FLAG_WATCHDOG))
    for cut in range(1, len(stream)):
        dec = P.FrameDecoder()
        assert dec.feed(stream[:cut]) + dec.feed(stream[cut:]) == [P.WeldOutputCmd(1, 0),
                                                                  P.WeldSample(2, 3, 0, 0, 0, 0, 4095, 1, 1)]
        assert dec.rejected_total == 0
