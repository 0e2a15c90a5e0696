"""Sensors: touch-sensor geometry (Eq. 48), round trip through the drivers' conversions, lost contact,
joint sensors, encoders, delay, seeded noise."""
import importlib
import math
import sys

if getattr(sys.modules.get('wmm_sim'), '__file__', None) is None:   # see test_seams.py
    sys.modules.pop('wmm_sim', None)
    importlib.import_module('wmm_sim')

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from wmm_control.errors import tracking_error  # noqa: E402
from wmm_control.estimation import PlatformMotionEstimator  # noqa: E402
from wmm_control.params import GOOD_POSTURE, Geometry  # noqa: E402
from wmm_drivers import conversions as conv  # noqa: E402
from wmm_sim.seams import SEAMS, make_seam  # noqa: E402
from wmm_sim.sensors import (SensorConfig, SensorSuite, TouchSensorGeometry, eq48_round_trip,  # noqa: E402
                             touch_calibration, touch_contact)

R_R = 0.004 / math.sin(math.radians(15.0))       # Table 2: 15.45 mm


def torch_pose_for(seam, s, e2, e3, r=R_R):
    """Torch pose whose sensor contact is R = seam(s) with (e1 = -r sin e3, e2, e3) (Eq. 48)."""
    x, y, phi_r = seam.reference_pose(s)
    e1 = -r * math.sin(e3)
    phi_e = phi_r - e3
    c, sn = math.cos(phi_e), math.sin(phi_e)
    return (x - (c * e1 - sn * e2), y - (sn * e1 + c * e2), phi_e)


@pytest.mark.parametrize('name', sorted(SEAMS))
def test_contact_geometry_reproduces_eq18_and_eq48(name):
    seam = make_seam(name)
    rng = np.random.default_rng(1)
    for _ in range(30):
        s = rng.uniform(0.1, seam.length - 0.1)
        e2 = rng.uniform(-0.015, 0.015)
        e3 = math.radians(rng.uniform(-30.0, 30.0))
        pose = torch_pose_for(seam, s, e2, e3)
        c = touch_contact(seam, pose, R_R)
        assert c.in_contact, c.reason
        assert c.s == pytest.approx(s, abs=1e-9)
        assert (c.e1, c.e2, c.e3) == pytest.approx((-R_R * math.sin(e3), e2, e3), abs=1e-10)
        # Eq. 48 holds exactly for the geometry: e1 = -r_r sin e3, e2 = d_e + r_r cos e3
        assert c.e1 == pytest.approx(-R_R * math.sin(c.e3), abs=1e-12)
        assert c.e2 == pytest.approx(c.d_e + R_R * math.cos(c.e3), abs=1e-10)
        assert c.angle_rotary_1 == pytest.approx(math.pi / 2 + e3)
        # and E_T is Eq. 18 w.r.t. the contact point R
        assert (c.e1, c.e2, c.e3) == pytest.approx(tracking_error(c.ref_pose, pose), abs=1e-12)
        # the roller centre O3 = E + d_e y_E is r_r from the wall, on the platform side
        o3 = (pose[0] - c.d_e * math.sin(pose[2]), pose[1] + c.d_e * math.cos(pose[2]))
        pr = seam.project(*o3, c.s)
        assert pr.distance == pytest.approx(-R_R, abs=1e-10)
        # warm start gives the same answer
        c2 = touch_contact(seam, pose, R_R, s_guess=s + 0.003, d_guess=c.d_e + 0.002)
        assert (c2.s, c2.d_e) == pytest.approx((c.s, c.d_e), abs=1e-10)


def _suite(mode='quantised', noise=0.0, seed=0, seam='s_curve', delay=0.02):
    return SensorSuite(make_seam(seam), touch_calibration(R_R),
                       config=SensorConfig(mode=mode, adc_noise_counts=noise, seed=seed, delay_s=delay))


def test_round_trip_through_the_drivers_conversions_within_adc_resolution():
    suite = _suite()
    cal = suite.touch_cal
    seam = suite.seam
    rng = np.random.default_rng(2)
    for _ in range(200):
        s = rng.uniform(0.1, 2.5)
        e2 = rng.uniform(-0.02, 0.02)
        e3 = math.radians(rng.uniform(-45.0, 45.0))
        sample, c = suite.touch(torch_pose_for(seam, s, e2, e3))
        assert sample.valid, sample.reading.reason
        # the counts are what conversions.adc_from_touch makes of the true analogue values
        assert sample.adc == conv.adc_from_touch(c.angle_rotary_1, 0.0, c.d_e, cal)
        de3 = 0.5 * cal.rotary_1_gain + 1e-12           # half an LSB
        dd = 0.5 * cal.linear_gain + 1e-12
        e1m, e2m, e3m = sample.e
        assert abs(e3m - e3) <= de3
        assert abs(e1m - c.e1) <= R_R * de3 + 1e-12
        assert abs(e2m - e2) <= dd + R_R * de3 * abs(math.sin(e3)) + 1e-12
    # ideal mode: exact (the analogue values through Eq. 48)
    ideal = _suite('ideal')
    sample, c = ideal.touch(torch_pose_for(seam, 1.0, 0.004, -0.2))
    assert sample.e == pytest.approx((c.e1, c.e2, c.e3), abs=1e-13)
    assert eq48_round_trip(0.004, -0.2, R_R) == pytest.approx((-R_R * math.sin(-0.2), 0.004, -0.2))


@pytest.mark.parametrize('e2, e3_deg, expect', [
    (0.040, 0.0, 'slider at its stop'),       # wall out of reach (torch too far right)
    (-0.030, 0.0, 'slider at its stop'),      # wall behind the roller
    (0.0, 70.0, 'sensor arm at its stop'),    # beyond the rotary pot's travel
])
def test_lost_contact_is_flagged_and_gives_no_error_vector(e2, e3_deg, expect):
    for mode in ('ideal', 'quantised'):
        suite = _suite(mode)
        sample, c = suite.touch(torch_pose_for(suite.seam, 1.0, e2, math.radians(e3_deg)))
        assert not c.in_contact and expect in c.reason
        assert not sample.valid and not sample.reading.in_range
        assert sample.e == (0.0, 0.0, 0.0)
        if mode == 'quantised':       # the roller arm sits outside the drivers' contact window
            assert 'no contact' in sample.reading.reason
            lo, hi = suite.touch_cal.contact_range
            assert not lo <= sample.reading.angle_rotary_2 <= hi
    # contact comes back when the torch does
    sample, c = suite.touch(torch_pose_for(suite.seam, 1.0, 0.002, 0.0))
    assert sample.valid and c.in_contact


def test_adc_noise_is_seeded():
    pose = torch_pose_for(make_seam('s_curve'), 1.2, 0.003, 0.1)

    def counts(seed):
        suite = _suite(noise=2.0, seed=seed)
        return np.array([suite.touch(pose)[0].adc for _ in range(400)])
    a, b, c = counts(5), counts(5), counts(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert 1.5 < np.std(a[:, 0]) < 2.6          # ~2 counts (plus rounding)


def test_joint_sensors_resolution_and_limits():
    suite = _suite()
    cal = suite.joint_cal
    th = (0.81, 1.49, -0.77)
    js = suite.joints(th, (0.0, 0.0, 0.0), 0.0)
    assert js.in_range
    for a, b, g in zip(js.angles, th, cal.gain):
        assert abs(a - b) <= 0.5 * g + 1e-12
    js = suite.joints((0.8, 0.01, -0.8), (0.0, 0.0, 0.0), 0.01)     # th2 beyond its limit
    assert not js.in_range and 'joint_2' in js.reason
    # rates from the drivers' estimator follow a ramp
    suite = _suite()
    for k in range(20):
        t = 0.01 * k
        js = suite.joints((GOOD_POSTURE[0] + 0.1 * t, GOOD_POSTURE[1], GOOD_POSTURE[2]), (0.1, 0, 0), t)
    assert js.rates[0] == pytest.approx(0.1, abs=0.01)


def test_wheel_encoders_count_whole_ticks_and_feed_the_estimator():
    suite = _suite()
    cal = suite.enc_cal
    enc = suite.encoders((1.0, -0.5))
    assert enc.right_ticks == math.floor(1.0 / cal.rad_per_tick)
    assert enc.left_ticks == math.floor(-0.5 / cal.rad_per_tick)
    assert isinstance(enc.right_ticks, int)
    g = Geometry()
    est = PlatformMotionEstimator(g, window_s=0.2, bandwidth=0.0)   # plain window differencing
    w_wheel = 0.3                                  # rad/s: 7.5 mm/s on a 25 mm wheel
    for k in range(101):
        t = 0.01 * k
        e = suite.encoders((w_wheel * t, w_wheel * t))
        v, w = est.update(e.right_ticks, e.left_ticks, e.ticks_per_rev, t)
    assert v == pytest.approx(w_wheel * g.r, abs=g.r * cal.rad_per_tick / 0.2 + 1e-12)   # 1 tick / W
    assert w == pytest.approx(0.0, abs=1e-12)
    ideal = _suite('ideal').encoders((1.0, 0.0))
    assert ideal.right_ticks == pytest.approx(1.0 / cal.rad_per_tick)


def test_delayed_mode_returns_the_sample_from_delay_s_ago():
    suite = _suite('delayed', delay=0.03)
    seam = suite.seam
    frames = []
    for k in range(10):
        t = 0.01 * k
        pose = torch_pose_for(seam, 0.5 + 0.01 * k, 0.001 * k, 0.0)
        frames.append(suite.sample(t, pose, GOOD_POSTURE, (0.0, 0.0, 0.0), (0.0, 0.0)))
        assert suite.last_contact.s == pytest.approx(0.5 + 0.01 * k, abs=1e-9)     # truth is current
    assert [f.t for f in frames] == pytest.approx([0.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    assert frames[-1].touch.e[1] == pytest.approx(0.006, abs=1e-4)


def test_configuration_errors_list_valid_values():
    with pytest.raises(ValueError, match='valid: ideal, quantised, delayed'):
        SensorConfig(mode='perfect')
    with pytest.raises(ValueError, match='roller_radius'):
        touch_calibration(0.0)
    cal = touch_calibration(0.02318)
    assert cal.roller_radius == 0.02318
    geo = TouchSensorGeometry.from_calibration(cal)
    assert geo.d_min == pytest.approx(-0.02318 - 0.025) and geo.d_max == pytest.approx(-0.02318 + 0.025)
    with pytest.raises(ValueError, match='not finite'):
        touch_contact(make_seam('arc_0p5m'), (float('nan'), 0.0, 0.0), R_R)
