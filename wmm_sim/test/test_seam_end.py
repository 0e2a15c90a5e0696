"""The seam has an end (issue 13 item 5): every seam is finite and long enough for the default run,
the touch-sensor model reports running off the end as a real roller does (the roller arm swings out,
the slider and the sensor arm stay inside their ranges), and wmm_control.seam_end tells that apart
from a contact lost mid-seam."""
import importlib
import math
import sys

if getattr(sys.modules.get('wmm_sim'), '__file__', None) is None:   # see test_seams.py
    sys.modules.pop('wmm_sim', None)
    importlib.import_module('wmm_sim')

import pytest  # noqa: E402

from wmm_control.seam_end import CONTACT, LOST, SEAM_END, SeamEndDetector, classify_touch  # noqa: E402
from wmm_sim.scenario import Scenario  # noqa: E402
from wmm_sim.seams import SEAMS, V_R_DEFAULT, make_seam  # noqa: E402
from wmm_sim.sensors import SensorConfig, SensorSuite, touch_calibration, touch_contact  # noqa: E402

R_R = 0.004 / math.sin(math.radians(15.0))


def torch_pose_for(seam, s, e2=0.0, e3=0.0, r=R_R):
    """Torch pose whose sensor contact is R = seam(s) with (e1 = -r sin e3, e2, e3) (Eq. 48)."""
    x, y, phi_r = seam.reference_pose(s)
    e1 = -r * math.sin(e3)
    phi_e = phi_r - e3
    c, sn = math.cos(phi_e), math.sin(phi_e)
    return (x - (c * e1 - sn * e2), y - (sn * e1 + c * e2), phi_e)


def _suite(seam, mode):
    return SensorSuite(make_seam(seam), touch_calibration(R_R),
                       config=SensorConfig(mode=mode, adc_noise_counts=0.5 if mode != 'ideal' else 0.0))


def _detector(suite, expected_length=0.0):
    return SeamEndDetector.from_calibration(suite.touch_cal, expected_length=expected_length)


@pytest.mark.parametrize('name', sorted(SEAMS))
def test_every_seam_is_finite_and_longer_than_the_default_run(name):
    seam = make_seam(name)
    sc = Scenario()
    assert math.isfinite(seam.length)
    # the default run (60 s at 7.5 mm/s from s_start) plus margin stays on the wall
    assert seam.s_start + 2 * sc.duration_s * V_R_DEFAULT < seam.length


@pytest.mark.parametrize('mode', ['ideal', 'quantised'])
@pytest.mark.parametrize('name', sorted(SEAMS))
def test_running_off_the_end_is_the_seam_end_not_a_lost_contact(name, mode):
    """A torch on the seam walks to the end and past it: in contact up to the end, the first sample
    past it is classified as the seam's end (latched), within one step of the seam's length."""
    suite = _suite(name, mode)
    seam = suite.seam
    det = _detector(suite)
    step = 0.0005
    s = seam.length - 0.02
    first_end = None
    while s < seam.length + 0.01:
        e2 = 0.0015 * math.sin(40 * s)          # a torch tracking with a small error
        sample, c = suite.touch(torch_pose_for(seam, s, e2, math.radians(3.0)))
        st = det.update(sample.reading, distance=s)
        if s < seam.length - 1e-6:
            assert c.in_contact and sample.valid and st.status == CONTACT, (s, c.reason)
        elif s > seam.length + 1e-6:
            assert not c.in_contact and 'past the seam end' in c.reason
            assert not sample.valid and sample.e == (0.0, 0.0, 0.0)
            assert st.status == SEAM_END, st.reason
            if first_end is None:
                first_end = s
            # the roller arm at its + stop, slider and sensor arm still inside their ranges
            cal = suite.touch_cal
            r = sample.reading
            assert r.angle_rotary_2 > cal.contact_range[1]
            assert cal.linear_range[0] <= r.displacement <= cal.linear_range[1]
            assert cal.rotary_1_range[0] <= r.angle_rotary_1 <= cal.rotary_1_range[1]
        s += step
    assert first_end is not None and first_end - seam.length <= step + 1e-9


@pytest.mark.parametrize('mode', ['ideal', 'quantised'])
@pytest.mark.parametrize('e2, e3_deg', [(0.040, 0.0), (-0.030, 0.0), (0.0, 70.0), (0.0, -70.0)])
def test_contact_lost_mid_seam_is_lost_not_the_end(mode, e2, e3_deg):
    suite = _suite('s_curve', mode)
    det = _detector(suite)
    sample, c = suite.touch(torch_pose_for(suite.seam, 1.0, e2, math.radians(e3_deg)))
    assert not c.in_contact and not sample.valid
    st = det.update(sample.reading, distance=1.0)
    assert st.status == LOST and 'contact lost' in st.reason


def test_before_the_end_today_s_contact_is_unchanged():
    """Up to the end the model is what it was: the contact solution on the seam, roller arm at rest."""
    seam = make_seam('straight_arc_1m')
    for s in (seam.s_start, 0.5, seam.length - 1e-4):
        c = touch_contact(seam, torch_pose_for(seam, s, 0.002, 0.05), R_R)
        assert c.in_contact and c.angle_rotary_2 == 0.0 and c.s == pytest.approx(s, abs=1e-9)


def test_the_decision_is_latched_at_the_first_sample_out_of_contact():
    """Mid-seam the slider reaches its stop first; if the roller arm later looks like an end (the
    slider drifting back inside), the decision stays 'lost' until contact returns."""
    suite = _suite('s_curve', 'ideal')
    det = _detector(suite)
    cal = suite.touch_cal
    lost, _ = suite.touch(torch_pose_for(suite.seam, 1.0, 0.040, 0.0))
    assert det.update(lost.reading, 1.0).status == LOST
    end_like = lost.reading._replace(displacement=-R_R, angle_rotary_1=math.pi / 2)
    assert classify_touch(end_like, cal.rotary_1_range, cal.linear_range, cal.contact_range).status == SEAM_END
    assert det.update(end_like, 1.01).status == LOST
    back, _ = suite.touch(torch_pose_for(suite.seam, 1.02, 0.0, 0.0))
    assert det.update(back.reading, 1.02).status == CONTACT
    assert det.update(end_like, 1.03).status == SEAM_END


def test_an_end_signature_well_before_the_expected_length_is_a_lost_contact():
    suite = _suite('s_curve', 'ideal')
    cal = suite.touch_cal
    seam = suite.seam
    sample, _ = suite.touch(torch_pose_for(seam, seam.length + 0.002))
    args = (cal.rotary_1_range, cal.linear_range, cal.contact_range)
    assert classify_touch(sample.reading, *args, distance=seam.length, expected_length=seam.length).status \
        == SEAM_END
    st = classify_touch(sample.reading, *args, distance=0.5, expected_length=seam.length)
    assert st.status == LOST and 'before the seam' in st.reason
    # within the tolerance it is the end; without an expected length the signature decides
    assert classify_touch(sample.reading, *args, distance=seam.length - 0.01, expected_length=seam.length,
                          tolerance=0.02).status == SEAM_END
    assert classify_touch(sample.reading, *args, distance=0.5).status == SEAM_END


def test_non_finite_readings_are_lost():
    suite = _suite('s_curve', 'ideal')
    cal = suite.touch_cal
    sample, _ = suite.touch(torch_pose_for(suite.seam, suite.seam.length + 0.002))
    for field in ('displacement', 'angle_rotary_1', 'angle_rotary_2'):
        bad = sample.reading._replace(**{field: math.nan})
        assert classify_touch(bad, cal.rotary_1_range, cal.linear_range, cal.contact_range).status == LOST


def test_detector_refuses_bad_settings():
    with pytest.raises(ValueError, match='expected_length'):
        SeamEndDetector((0, 1), (0, 1), (0, 1), expected_length=-1.0)
    with pytest.raises(ValueError, match='tolerance'):
        SeamEndDetector((0, 1), (0, 1), (0, 1), tolerance=math.nan)


def test_monitor_defaults_match_the_drivers_default_calibrations():
    from wmm_control.weld_monitor import MonitorConfig
    from wmm_drivers import conversions as conv
    cfg, cal, jc = MonitorConfig(), conv.TouchSensorCalibration(), conv.JointSensorCalibration()
    assert cfg.rotary_1_range == pytest.approx(cal.rotary_1_range)
    assert cfg.linear_range == pytest.approx(cal.linear_range)
    assert cfg.contact_range == pytest.approx(cal.contact_range)
    assert cfg.joint_min == pytest.approx(jc.angle_min) and cfg.joint_max == pytest.approx(jc.angle_max)
