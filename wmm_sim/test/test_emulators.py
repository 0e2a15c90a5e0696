"""Board emulators (ROS-free): protocol on a pty, streaming, firmware watchdog, faults, vanish, baud."""
import math
import os
import time

import pytest

from wmm_test_support.graph_probe import wait_until
from wmm_drivers import conversions as C
from wmm_drivers import protocol as P
from wmm_drivers.serial_link import BoardLink, LinkError
from wmm_sim import emulators as E


class Host:
    """A link plus everything it received."""

    def __init__(self, path, board, baud=115200):
        self.got = []
        self.lost = []
        self.link = BoardLink(path, baud, board, hello_timeout=1.0, backoff_min=0.05, backoff_max=0.2,
                              on_message=self.got.append, on_lost=self.lost.append)

    def of(self, cls):
        return [m for m in self.got if isinstance(m, cls)]

    def wait(self, pred, what, timeout=10.0):
        wait_until(pred, timeout, None, what)


@pytest.fixture
def hosts():
    made = []

    def make(*a, **kw):
        h = Host(*a, **kw)
        made.append(h)
        return h
    yield make
    for h in made:
        h.link.close()


@pytest.fixture
def arm(tmp_path):
    emu = E.ArmBoardEmulator(str(tmp_path / 'j'), str(tmp_path / 'm'), watchdog_s=0.15).start()
    yield emu
    emu.stop()


def test_hello_on_every_interface_and_stream_only_when_enabled(tmp_path, hosts, arm):
    base = E.BaseBoardEmulator(str(tmp_path / 'b'), serial_number=42).start()
    touch = E.TouchBoardEmulator(str(tmp_path / 't')).start()
    try:
        for path, kind, wd in ((tmp_path / 'j', P.BoardKind.ARM_JOINTS, 0), (tmp_path / 'm', P.BoardKind.ARM_MOTORS, 150),
                               (tmp_path / 'b', P.BoardKind.BASE, 200), (tmp_path / 't', P.BoardKind.TOUCH, 0)):
            h = hosts(str(path), kind)
            hello = h.link.connect()
            assert hello.board == kind and hello.protocol_version == P.PROTOCOL_VERSION
            assert hello.watchdog_ms == wd
            h.link.start()
            sample = P.SAMPLE_TYPE[kind]
            h.link.send(P.Heartbeat(0, 0))
            time.sleep(0.1)       # silence is the expectation here: nothing to wait for
            assert not h.of(sample)
            h.link.set_streaming(True)
            h.wait(lambda: len(h.of(sample)) >= 3, f'{kind.name} samples')
            seqs = [m.sequence for m in h.of(sample)]
            assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
        assert base.serial_number == 42
    finally:
        base.stop()
        touch.stop()


def test_sensor_state_is_what_the_board_sends(tmp_path, hosts, arm):
    touch = E.TouchBoardEmulator(str(tmp_path / 't')).start()
    base = E.BaseBoardEmulator(str(tmp_path / 'b')).start()
    try:
        ht, hj, hb = hosts(str(tmp_path / 't'), P.BoardKind.TOUCH), hosts(str(tmp_path / 'j'), P.BoardKind.ARM_JOINTS), \
            hosts(str(tmp_path / 'b'), P.BoardKind.BASE)
        touch.set_sensor_state(adc=(100, 2000, 3000))
        arm.set_sensor_state((0.5, 1.0, -0.5))
        base.set_sensor_state(right_angle=2 * math.pi * 10, left_angle=-0.5)
        for h in (ht, hj, hb):
            h.link.connect()
            h.link.start()
            h.link.set_streaming(True)
        ht.wait(lambda: ht.of(P.TouchSample), 'touch')
        hj.wait(lambda: hj.of(P.JointSample), 'joints')
        hb.wait(lambda: hb.of(P.BaseSample), 'base')
        s = ht.of(P.TouchSample)[-1]
        assert (s.adc_rotary_1, s.adc_rotary_2, s.adc_linear, s.adc_max) == (100, 2000, 3000, 4095)
        r = C.joint_angles_from_counts(hj.of(P.JointSample)[-1].counts, arm.cal)
        assert r.angles == pytest.approx((0.5, 1.0, -0.5), abs=arm.cal.gain[0])
        b = hb.of(P.BaseSample)[-1]
        assert (b.right_ticks, b.left_ticks) == (40960, C.angle_to_ticks(-0.5, base.cal))
    finally:
        touch.stop()
        base.stop()


def test_encoder_counter_wraps_like_an_i32(tmp_path, hosts):
    base = E.BaseBoardEmulator(str(tmp_path / 'b')).start()
    try:
        cal = base.cal
        base.set_sensor_state(right_angle=(2 ** 31 + 5) * cal.rad_per_tick, left_angle=0.0)
        h = hosts(str(tmp_path / 'b'), P.BoardKind.BASE)
        h.link.connect()
        h.link.start()
        h.link.set_streaming(True)
        h.wait(lambda: h.of(P.BaseSample), 'base')
        assert h.of(P.BaseSample)[-1].right_ticks == -2 ** 31 + 5
    finally:
        base.stop()


def test_motor_watchdog_zeroes_outputs(hosts, arm, tmp_path):
    h = hosts(str(tmp_path / 'm'), P.BoardKind.ARM_MOTORS)
    h.link.connect()
    h.link.start()
    h.link.set_streaming(True)
    assert arm.watchdog_tripped and arm.last_command() == (0.0, 0.0, 0.0)   # zero until commanded
    h.link.send(P.JointVelocityCmd(1, (0.25, -0.5, 0.125)))
    wait_until(lambda: arm.last_command() == (0.25, -0.5, 0.125), 5, None, 'command applied')
    h.wait(lambda: any(m.applied == (0.25, -0.5, 0.125) for m in h.of(P.ArmMotorStatus)), 'status')
    # no further command: the board zeroes its outputs by itself and says so
    wait_until(lambda: arm.last_command() == (0.0, 0.0, 0.0), 5, None, 'watchdog zero')
    assert arm.watchdog_trips == 1
    h.wait(lambda: any(m.code == P.ErrorCode.WATCHDOG for m in h.of(P.ErrorReport)), 'watchdog report')
    h.wait(lambda: h.of(P.ArmMotorStatus)[-1].flags & P.FLAG_WATCHDOG, 'watchdog flag')
    assert h.of(P.ArmMotorStatus)[-1].applied == (0.0, 0.0, 0.0)


def test_board_rejects_bad_frames_and_unsupported_commands(hosts, tmp_path):
    touch = E.TouchBoardEmulator(str(tmp_path / 't')).start()
    try:
        h = hosts(str(tmp_path / 't'), P.BoardKind.TOUCH)
        h.link.connect()
        h.link.start()
        h.link.send(P.WheelTorqueCmd(1, 1.0, 1.0))          # the touch board has no motors
        h.wait(lambda: any(m.code == P.ErrorCode.UNSUPPORTED for m in h.of(P.ErrorReport)), 'unsupported')
        h.link._ser.write(b'\x05\x01\x02\x03\x04\x00')     # a frame with a wrong CRC
        h.wait(lambda: any(m.code == P.ErrorCode.BAD_FRAME for m in h.of(P.ErrorReport)), 'bad frame')
        assert touch.rejected().get('crc') == 1
    finally:
        touch.stop()


def test_nan_command_is_rejected_and_does_not_feed_the_watchdog(hosts, arm, tmp_path):
    import struct
    h = hosts(str(tmp_path / 'm'), P.BoardKind.ARM_MOTORS)
    h.link.connect()
    h.link.start()
    body = bytes([P.JointVelocityCmd.TYPE]) + struct.pack('<Ifff', 1, float('nan'), 0.0, 0.0)
    h.link._ser.write(P.cobs_encode(body + struct.pack('<H', P.crc16(body))) + b'\x00')
    wait_until(lambda: arm.rejected().get('non_finite') == 1, 5, None, 'NaN rejected')
    assert arm.commands_received == 0 and arm.last_command() == (0.0, 0.0, 0.0)


@pytest.mark.parametrize('fault', ['bad_crc', 'truncated', 'garbage'])
def test_wire_faults_reach_the_host_decoder_and_stream_recovers(hosts, tmp_path, fault):
    touch = E.TouchBoardEmulator(str(tmp_path / 't'), seed=1).start()
    try:
        h = hosts(str(tmp_path / 't'), P.BoardKind.TOUCH)
        h.link.connect()
        h.link.start()
        h.link.set_streaming(True)
        h.wait(lambda: len(h.of(P.TouchSample)) >= 2, 'samples')
        touch.inject(fault, count=4)
        h.wait(lambda: h.link.decoder.rejected_total >= (1 if fault == 'garbage' else 4), f'{fault} counted')
        if fault == 'bad_crc':
            assert h.link.decoder.rejected['crc'] == 4
        n = len(h.of(P.TouchSample))
        h.wait(lambda: len(h.of(P.TouchSample)) >= n + 5, 'samples after the fault')
        assert all(m.adc_max == 4095 for m in h.of(P.TouchSample))
    finally:
        touch.stop()


def test_stall_pauses_the_stream(hosts, tmp_path):
    touch = E.TouchBoardEmulator(str(tmp_path / 't')).start()
    try:
        h = hosts(str(tmp_path / 't'), P.BoardKind.TOUCH)
        h.link.connect()
        h.link.start()
        h.link.set_streaming(True)
        h.wait(lambda: len(h.of(P.TouchSample)) >= 2, 'samples')
        touch.inject('stall', duration=0.5)
        n = len(h.of(P.TouchSample))
        h.wait(lambda: len(h.of(P.TouchSample)) > n + 3, 'samples after the stall')
        seqs = [m.sequence for m in h.of(P.TouchSample)]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))   # a stall loses no sequence number
    finally:
        touch.stop()


def test_vanish_closes_the_port_and_it_comes_back(hosts, tmp_path):
    path = str(tmp_path / 'b')
    base = E.BaseBoardEmulator(path).start()
    try:
        h = hosts(path, P.BoardKind.BASE)
        h.link.connect()
        h.link.start()
        h.link.set_streaming(True)
        h.link.send(P.WheelTorqueCmd(1, 0.5, 0.5))
        wait_until(lambda: base.last_command() == (0.5, 0.5), 5, None, 'applied')
        base.inject('vanish', duration=0.8)
        assert not os.path.exists(path) and base.last_command() == (0.0, 0.0)
        h.wait(lambda: h.lost, 'host saw the loss')
        wait_until(lambda: os.path.exists(path), 5, None, 'port back')
        h.wait(lambda: h.link.reconnects == 1 and h.link.connected, 'host reconnected')
        n = len(h.of(P.BaseSample))
        h.wait(lambda: len(h.of(P.BaseSample)) > n + 3, 'stream re-enabled after reconnect')
        assert base.last_command() == (0.0, 0.0)   # nothing commanded since the power cycle
    finally:
        base.stop()


def test_wrong_baud_gives_garbled_bytes_and_one_clear_sentence(tmp_path):
    touch = E.TouchBoardEmulator(str(tmp_path / 't')).start()
    try:
        # the 1 Hz heartbeat comes back garbled within the timeout
        link = BoardLink(str(tmp_path / 't'), 9600, P.BoardKind.TOUCH, hello_timeout=1.5)
        with pytest.raises(LinkError) as exc:
            link.connect()
        msg = str(exc.value)
        assert msg.count('. ') == 0 and msg.endswith('.')
        assert 'check the baud rate' in msg and '9600' in msg
    finally:
        touch.stop()


def test_fault_names_are_checked():
    with E.TouchBoardEmulator(None) as touch:
        assert touch.path.startswith('/dev/pts/')
        with pytest.raises(ValueError, match='unknown fault'):
            touch.inject('meteor')


def test_boards_sample_the_moving_plant_at_their_own_instants():
    """A fed state + its rates: a sample taken h seconds later reads state + rates h (first-order
    hold, at most MAX_EXTRAPOLATION_S), not the state frozen at the physics step."""
    from wmm_sim.emulators import MAX_EXTRAPOLATION_S
    now = [100.0]
    clock = lambda: now[0]  # noqa: E731
    arm = E.ArmBoardEmulator(clock=clock)
    base = E.BaseBoardEmulator(clock=clock)
    try:
        cal = arm.cal
        th, rates = (0.7, 1.5, -0.8), (0.2, -0.1, 0.05)
        arm.set_sensor_state(th, rates=rates, at=100.0)
        now[0] = 100.008
        sample = arm._make_sample(P.BoardKind.ARM_JOINTS, 0, 0)
        assert sample.counts == C.counts_from_joint_angles([a + w * 0.008 for a, w in zip(th, rates)], cal)
        now[0] = 101.0                                    # the sim stalled: no runaway extrapolation
        far = arm._make_sample(P.BoardKind.ARM_JOINTS, 1, 0)
        assert far.counts == C.counts_from_joint_angles(
            [a + w * MAX_EXTRAPOLATION_S for a, w in zip(th, rates)], cal)
        arm.set_sensor_state(th)                          # no rates: the plain state
        assert arm._make_sample(P.BoardKind.ARM_JOINTS, 2, 0).counts == C.counts_from_joint_angles(th, cal)

        base.set_sensor_state(right_angle=3.0, left_angle=2.0, right_speed=0.3, left_speed=0.25, at=101.0)
        now[0] = 101.006
        assert base.ticks() == (C.angle_to_ticks(3.0 + 0.3 * 0.006, base.cal),
                                C.angle_to_ticks(2.0 + 0.25 * 0.006, base.cal))
    finally:
        arm.stop()
        base.stop()


# ------------------------------------------------------------------------------------------ weld board
@pytest.fixture
def weld(tmp_path):
    from wmm_sim.power_source import PowerSourceConfig
    emu = E.WeldBoardEmulator(str(tmp_path / 'w'), watchdog_s=0.15,
                              power=PowerSourceConfig(ignition_delay_s=0.05, current_a=150.0, voltage_v=21.0,
                                                      open_circuit_voltage_v=50.0, current_noise_a=0.0,
                                                      voltage_noise_v=0.0)).start()
    yield emu
    emu.stop()


def _weld_host(hosts, tmp_path):
    h = hosts(str(tmp_path / 'w'), P.BoardKind.WELD)
    hello = h.link.connect()
    h.link.start()
    h.link.set_streaming(True)
    return h, hello


def _readings(h):
    cal = C.WeldCalibration()
    return [C.weld_reading_from_sample(m.outputs, m.inputs, m.current_adc, m.voltage_adc, m.adc_max, m.flags, cal)
            for m in h.of(P.WeldSample)]


def _hold(h, outputs, pred, what, seq=[0]):
    """Keep commanding ``outputs`` (as the driver's refresh does) until ``pred()``."""
    def ok():
        seq[0] += 1
        h.link.send(P.WeldOutputCmd(seq[0], outputs))
        return pred()
    wait_until(ok, 10, None, what)


def test_weld_board_ignites_after_the_delay_and_reads_back_current_and_voltage(hosts, weld, tmp_path):
    h, hello = _weld_host(hosts, tmp_path)
    assert hello.board == P.BoardKind.WELD and hello.watchdog_ms == 150
    assert weld.outputs() == (False, False)                        # relays open at power-up
    _hold(h, P.WELD_GAS, lambda: any(r.gas_flow for r in _readings(h)), 'gas flow')
    assert not any(r.arc_on for r in _readings(h))
    _hold(h, P.WELD_GAS | P.WELD_ARC, lambda: any(r.arc_established for r in _readings(h)), 'arc established')
    rs = _readings(h)
    striking = [r for r in rs if r.arc_on and not r.arc_established]
    burning = [r for r in rs if r.arc_established]
    assert striking, 'the arc is established only after the ignition delay'
    assert all(r.current == 0.0 and r.voltage == pytest.approx(50.0, abs=0.02) for r in striking)  # open circuit
    assert burning[-1].current == pytest.approx(150.0, abs=0.07) and burning[-1].voltage == pytest.approx(21.0, abs=0.01)
    assert all(r.valid and not r.board_fault for r in rs)
    assert h.of(P.WeldSample)[-1].last_cmd_sequence > 0
    # protocol version 2: the command's setpoints set the power source's operating point
    n = len(_readings(h))

    def at_setpoints():
        h.link.send(P.WeldOutputCmd(1000 + len(_readings(h)), P.WELD_GAS | P.WELD_ARC, 180.0, 24.5))
        return len(_readings(h)) > n + 3 and _readings(h)[-1].current > 170
    wait_until(at_setpoints, 10, None, 'the read-back at the new setpoints')
    last = _readings(h)[-1]
    assert last.current == pytest.approx(180.0, abs=0.07) and last.voltage == pytest.approx(24.5, abs=0.01)


def test_weld_board_watchdog_drops_arc_and_gas_when_the_host_goes_silent(hosts, weld, tmp_path):
    h, _ = _weld_host(hosts, tmp_path)
    _hold(h, P.WELD_GAS | P.WELD_ARC, lambda: weld.state().arc_established, 'arc burning')
    trips = weld.watchdog_trips
    # the host stops commanding (heartbeats alone do not feed the watchdog)
    h.link.send(P.Heartbeat(1, 0))
    wait_until(lambda: weld.outputs() == (False, False), 5, None, 'both relays open by the board itself')
    assert weld.watchdog_trips == trips + 1
    st = weld.state()
    assert not st.arc_on and not st.gas_on and st.current == 0.0
    h.wait(lambda: any(m.code == P.ErrorCode.WATCHDOG for m in h.of(P.ErrorReport)), 'watchdog report')
    h.wait(lambda: _readings(h)[-1].watchdog and not _readings(h)[-1].arc_on and not _readings(h)[-1].gas_on,
           'a sample with flags.WATCHDOG and both outputs off')


def test_weld_board_no_ignition_fault(hosts, weld, tmp_path):
    h, _ = _weld_host(hosts, tmp_path)
    weld.inject('no_ignition', count=1)
    _hold(h, P.WELD_GAS | P.WELD_ARC, lambda: len([r for r in _readings(h) if r.arc_on]) > 30,
          'contactor closed for many samples')      # 30 samples at 100 Hz >> the 50 ms ignition delay
    on = [r for r in _readings(h) if r.arc_on]
    assert not any(r.arc_established for r in on) and all(r.current == 0.0 for r in on)
    assert not any(r.board_fault for r in on)        # never burned: nothing lost
    _hold(h, P.WELD_GAS, lambda: not weld.outputs()[1], 'contactor open')
    _hold(h, P.WELD_GAS | P.WELD_ARC, lambda: weld.state().arc_established, 'the next strike ignites')


def test_weld_board_arc_drop_fault_reports_arc_lost_and_does_not_restrike(hosts, weld, tmp_path):
    h, _ = _weld_host(hosts, tmp_path)
    _hold(h, P.WELD_GAS | P.WELD_ARC, lambda: weld.state().arc_established, 'arc burning')
    weld.inject('arc_drop')
    _hold(h, P.WELD_GAS | P.WELD_ARC, lambda: any(m.code == P.ErrorCode.ARC_LOST for m in h.of(P.ErrorReport)),
          'ARC_LOST report')
    _hold(h, P.WELD_GAS | P.WELD_ARC, lambda: _readings(h)[-1].board_fault, 'flags.FAULT')
    last = _readings(h)[-1]
    assert last.arc_on and not last.arc_established and last.current == 0.0
    assert len([m for m in h.of(P.ErrorReport) if m.code == P.ErrorCode.ARC_LOST]) == 1
    _hold(h, P.WELD_GAS, lambda: not _readings(h)[-1].board_fault, 'fault clears with the contactor open')


def test_weld_board_vanishes_with_its_relays_open_and_comes_back_off(hosts, weld, tmp_path):
    h, _ = _weld_host(hosts, tmp_path)
    _hold(h, P.WELD_GAS | P.WELD_ARC, lambda: weld.state().arc_established, 'arc burning')
    weld.inject('vanish', duration=0.8)
    assert weld.outputs() == (False, False) and not weld.state().arc_on     # at once, with the port
    assert not os.path.exists(str(tmp_path / 'w'))
    h.wait(lambda: h.lost, 'host saw the loss')
    h.wait(lambda: h.link.reconnects == 1 and h.link.connected, 'host reconnected')
    n = len(h.of(P.WeldSample))
    h.wait(lambda: len(h.of(P.WeldSample)) > n + 3, 'stream after reconnect')
    assert weld.outputs() == (False, False)                 # nothing commanded since


def test_weld_board_refuses_unknown_output_bits(hosts, weld, tmp_path):
    h, _ = _weld_host(hosts, tmp_path)
    _hold(h, P.WELD_GAS, lambda: weld.outputs() == (True, False), 'gas on')
    h.link.send(P.WeldOutputCmd(99, P.WELD_GAS | P.WELD_ARC | 0x80))
    h.wait(lambda: any(m.code == P.ErrorCode.BAD_VALUE for m in h.of(P.ErrorReport)), 'BAD_VALUE')
    assert weld.outputs() == (False, False) and weld.bad_values == 1
    n = len(h.of(P.WeldSample))
    h.wait(lambda: len(h.of(P.WeldSample)) > n + 2, 'samples after the refusal')
    last = h.of(P.WeldSample)[-1]
    assert last.outputs == 0 and last.last_cmd_sequence != 99      # refused: not applied, not counted


def test_weld_faults_are_weld_board_only():
    with E.TouchBoardEmulator(None) as touch:
        with pytest.raises(ValueError, match='unknown fault'):
            touch.inject('no_ignition')
    with E.WeldBoardEmulator(None) as weld:
        with pytest.raises(ValueError, match='unknown fault'):
            weld.inject('meteor')
