"""Conversions: Eq. 48 round trip through the ADC within its resolution, range flags, odometry, rates."""
import math

import pytest
from hypothesis import given, settings, strategies as st

from wmm_control.errors import tracking_error_from_sensor
from wmm_drivers import conversions as C

CAL = C.TouchSensorCalibration()


@settings(max_examples=300, deadline=None)
@given(st.floats(-0.015, 0.015), st.floats(math.radians(-45), math.radians(45)))
def test_eq48_round_trip_within_adc_resolution(e2, e3):
    a1, d = C.touch_from_tracking_error(e3, e2, CAL.roller_radius)
    adc = C.adc_from_touch(a1, 0.0, d, CAL)
    reading = C.touch_sensor_from_adc(*adc, CAL)
    assert reading.in_range, reading.reason
    e1m, e2m, e3m = C.tracking_error_from_reading(reading, CAL)
    # half a count of each pot, propagated through Eq. 48
    da1, dd = 0.5 * CAL.rotary_1_gain, 0.5 * CAL.linear_gain
    r = CAL.roller_radius
    assert abs(e3m - e3) <= da1 + 1e-12
    assert abs(e1m - (-r * math.sin(e3))) <= r * da1 + 1e-12
    assert abs(e2m - e2) <= dd + r * da1 + 1e-12


def test_table2_initial_condition():
    """Table 2: e1 = 4 mm, e2 = 6 mm, e3 = -15 deg fixes r_r = -e1/sin e3 = 15.45 mm (ERRATA)."""
    e3 = math.radians(-15)
    r = -0.004 / math.sin(e3)
    cal = C.TouchSensorCalibration(roller_radius=r)
    a1, d = C.touch_from_tracking_error(e3, 0.006, r)
    e = C.tracking_error_from_reading(C.touch_sensor_from_adc(*C.adc_from_touch(a1, 0.0, d, cal), cal), cal)
    da1, dd = 0.5 * cal.rotary_1_gain, 0.5 * cal.linear_gain      # half a count of each pot
    tol = (r * da1 + 1e-12, dd + r * da1 + 1e-12, da1 + 1e-12)
    for got, want, t in zip(e, (0.004, 0.006, e3), tol):
        assert abs(got - want) <= t
    for got, want, t in zip(e, tracking_error_from_sensor(a1, d, r), tol):
        assert abs(got - want) <= t


@pytest.mark.parametrize('adc, why', [
    ((2048, 2048, 0), 'rail'), ((4095, 2048, 2048), 'rail'), ((2048, 4095, 2048), 'rail'),
    ((2048, 50, 2048), 'no contact'), ((2048, 4000, 2048), 'no contact'),
    ((100, 2048, 2048), 'rotary pot 1 angle'), ((2048, 2048, 50), 'linear pot d_e'),
    ((5000, 2048, 2048), 'outside 0..4095'), ((-1, 2048, 2048), 'outside'),
    ((float('nan'), 2048, 2048), 'not a number'), (('x', 2048, 2048), 'not a number'),
])
def test_out_of_range_flagged_and_never_an_error(adc, why):
    reading = C.touch_sensor_from_adc(*adc, CAL)
    assert not reading.in_range and why in reading.reason
    assert C.tracking_error_from_reading(reading, CAL) == (0.0, 0.0, 0.0)


def test_invalid_calibration_is_refused_with_the_field_name():
    with pytest.raises(ValueError, match='roller_radius'):
        C.TouchSensorCalibration(roller_radius=-1.0)
    with pytest.raises(ValueError, match='contact_range'):
        C.TouchSensorCalibration(contact_range=(0.3, -0.3))
    with pytest.raises(ValueError, match='ticks_per_rev'):
        C.EncoderCalibration(ticks_per_rev=0)


def test_unwrapper_across_wrap():
    u = C.Unwrapper(32)
    seq = [2 ** 31 - 5, 2 ** 31 - 1, -2 ** 31 + 3, -2 ** 31 + 10]
    vals = [u.update(x) for x in seq]
    assert [b - a for a, b in zip(vals, vals[1:])] == [4, 4, 7]


def test_odometry_straight_and_arc():
    cal = C.EncoderCalibration()
    odo = C.OdometryIntegrator(cal)
    w, dt = 0.3, 0.01                       # 7.5 mm/s on r = 25 mm
    for k in range(501):
        ticks = C.angle_to_ticks(w * k * dt, cal)
        pose, tw = odo.update(ticks, ticks, k * dt)
    assert pose.x == pytest.approx(0.0375, abs=cal.rad_per_tick * cal.wheel_radius)
    assert pose.y == pytest.approx(0.0) and pose.phi == pytest.approx(0.0)
    one_tick_v = cal.rad_per_tick * cal.wheel_radius / cal.speed_window_s   # speed resolution
    assert abs(tw.v - 0.0075) <= one_tick_v and tw.w == pytest.approx(0.0, abs=1e-9)
    # pure rotation on the spot: Phi = r (phi_r - phi_l) / (2 b)
    odo = C.OdometryIntegrator(cal)
    for k in range(101):
        t = C.angle_to_ticks(1.0 * k * dt, cal)
        pose, tw = odo.update(t, -t, k * dt)
    expected = cal.wheel_radius * 2 * 1.0 / (2 * cal.half_track)
    assert pose.phi == pytest.approx(expected, rel=0.01)
    assert math.hypot(pose.x, pose.y) < 1e-9
    one_tick_w = cal.rad_per_tick * cal.wheel_radius / cal.half_track / cal.speed_window_s
    assert abs(tw.w - cal.wheel_radius * 2.0 / (2 * cal.half_track)) <= one_tick_w


def test_odometry_ignores_repeated_timestamps():
    odo = C.OdometryIntegrator(C.EncoderCalibration())
    odo.update(0, 0, 0.0)
    p1, _ = odo.update(100, 100, 0.01)
    p2, _ = odo.update(200, 200, 0.01)
    assert p1 == p2


def test_joint_angles_round_trip_and_limits():
    cal = C.JointSensorCalibration()
    th = (math.pi / 4, math.pi / 2, -math.pi / 4)
    r = C.joint_angles_from_counts(C.counts_from_joint_angles(th, cal), cal)
    assert r.in_range and r.angles == pytest.approx(th, abs=cal.gain[0] / 2 + 1e-12)
    bad = C.joint_angles_from_counts((0, 0, 0), cal)
    assert not bad.in_range and 'joint_2' in bad.reason
    assert not C.joint_angles_from_counts((1, 2), cal).in_range


def test_joint_rate_estimator_on_quantised_ramp():
    cal = C.JointSensorCalibration()
    est = C.JointRateEstimator(0.05)
    rate = (0.02, -0.05, 0.1)
    for k in range(100):
        t = k * 0.01
        th = [a + w * t for a, w in zip((0.7, 1.5, -0.7), rate)]
        angles = C.joint_angles_from_counts(C.counts_from_joint_angles(th, cal), cal).angles
        out = est.update(angles, t)
    q = cal.gain[0]                          # one count over the window bounds the slope error
    for got, want in zip(out, rate):
        assert abs(got - want) < 2 * q / 0.05


# ------------------------------------------------------------------------------------------ weld board
WCAL = C.WeldCalibration()


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 500.0), st.floats(0.0, 80.0))
def test_weld_read_back_round_trip_within_one_count(current, voltage):
    ci, vi = C.adc_from_weld(current, voltage, WCAL)
    r = C.weld_reading_from_sample(0x03, 0x01, ci, vi, WCAL.adc_max, 0, WCAL)
    assert r.valid and r.gas_on and r.arc_on and r.arc_established and not r.gas_flow
    assert r.current == pytest.approx(current, abs=WCAL.current_gain / 2 + 1e-9)
    assert r.voltage == pytest.approx(voltage, abs=WCAL.voltage_gain / 2 + 1e-9)


def test_weld_read_back_out_of_range_is_invalid_with_zeros_and_flags_are_decoded():
    r = C.weld_reading_from_sample(0, 0, 100, 100, 1023, 0x04 | 0x01, WCAL)
    assert not r.valid and (r.current, r.voltage) == (0.0, 0.0) and 'full scale' in r.reason
    assert r.board_fault and r.watchdog and not (r.gas_on or r.arc_on)
    r = C.weld_reading_from_sample(0, 0, 5000, 0, WCAL.adc_max, 0, WCAL)
    assert not r.valid and 'out of range' in r.reason
    assert C.adc_from_weld(1e6, -5.0, WCAL) == (WCAL.adc_max, 0)       # clamped like an ADC


@pytest.mark.parametrize('field, value', [('current_gain', 0.0), ('voltage_gain', float('nan')),
                                          ('current_offset', float('inf')), ('adc_max', 0)])
def test_invalid_weld_calibration_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        C.WeldCalibration(**{field: value})


def test_weld_gate_follows_commands_and_drops_both_on_stale():
    g = C.WeldCommandGate(timeout_s=0.5)
    assert g.outputs(0.0) == (False, False, 'no weld command yet')
    g.command(True, False, 1.0)
    assert g.outputs(1.1) == (True, False, '')
    g.command(True, True, 1.2)
    assert g.outputs(1.3) == (True, True, '')
    out = g.outputs(1.71)                                    # 0.51 s without a command
    assert (out.gas_on, out.arc_on) == (False, False) and 'no weld command' in out.reason
    assert g.stale_events == 1
    g.command(True, True, 2.0)                               # the stream resumes with the arc on: no re-strike
    out = g.outputs(2.0)
    assert (out.gas_on, out.arc_on) == (False, False) and 're-arms' in out.reason
    g.command(True, False, 2.1)                              # re-armed by arc_on = false
    assert g.outputs(2.1) == (True, False, '')
    g.command(True, True, 2.2)
    assert g.outputs(2.2) == (True, True, '')


def test_weld_gate_estop_drops_both_and_needs_a_re_arm():
    g = C.WeldCommandGate(timeout_s=0.5)
    g.command(True, False, 0.0)
    g.command(True, True, 0.1)
    g.set_estop(True)
    assert g.outputs(0.1) == (False, False, 'e-stop active')
    g.command(True, False, 0.2)                              # no re-arm while the e-stop is active
    assert g.outputs(0.2) == (False, False, 'e-stop active')
    g.set_estop(False)
    g.command(True, True, 0.3)
    out = g.outputs(0.3)
    assert (out.gas_on, out.arc_on) == (False, False) and 'e-stop' in out.reason
    g.command(False, False, 0.4)
    assert g.outputs(0.4) == (False, False, '')
    g.command(True, True, 0.5)
    assert g.outputs(0.5) == (True, True, '')


def test_weld_gate_first_command_with_the_arc_on_does_not_strike():
    g = C.WeldCommandGate(timeout_s=0.5)
    g.command(True, True, 0.0)
    out = g.outputs(0.0)
    assert (out.gas_on, out.arc_on) == (False, False) and 'started with arc_on = true' in out.reason
    g.latch('deactivated')
    g.command(False, False, 0.1)
    assert g.outputs(0.1) == (False, False, '')


def test_weld_setpoints_are_sent_only_when_finite_and_in_range():
    from wmm_drivers.conversions import weld_setpoints
    assert weld_setpoints(160.0, 22.0) == (160.0, 22.0)
    assert weld_setpoints(float('nan'), 22.0) == (0.0, 22.0)        # 0: the power source keeps its own
    assert weld_setpoints(-5.0, float('inf')) == (0.0, 0.0)
    assert weld_setpoints(2000.0, 70.0) == (0.0, 0.0)               # above 1500 A / 60 V
    assert weld_setpoints(True, 22) == (0.0, 22.0)                  # not a number
