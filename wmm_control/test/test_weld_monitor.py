"""weld_monitor.py: the supervisor's messages -> CycleInputs (freshness, contact, seam end, workspace,
controllers, weld board, measured distance)."""
import math
from types import SimpleNamespace

import pytest

from wmm_control.weld_cycle import check_reason, failing_checks
from wmm_control.weld_monitor import CycleMonitor, MonitorConfig

GOOD = (math.pi / 4, math.pi / 2, -math.pi / 4)


def reading(a1=math.pi / 2, a2=0.0, d=-0.01545, in_range=True):
    return SimpleNamespace(angle_rotary_1=a1, angle_rotary_2=a2, displacement=d, in_range=in_range)


def fed(t=1.0, **cfg):
    """A monitor that has heard everything healthy at t."""
    m = CycleMonitor(MonitorConfig(**cfg))
    m.tracking_error(t, 0.0, 0.0001, 0.001, True)
    m.touch_raw(t, reading())
    m.joint_states(t, GOOD)
    m.wheel_encoders(t)
    m.command('arm', t, False)
    m.command('platform', t, False)
    m.weld_state(t, True, False, False)
    m.motion(t, 0.0)
    return m


def test_all_healthy_passes_every_check():
    m = fed()
    assert check_reason(m.inputs(1.0)) == ''


def test_nothing_heard_fails_every_stream_check():
    inp = CycleMonitor().inputs(0.0)
    names = failing_checks(inp)
    assert 'sensors fresh (touch sensor, joint sensors, wheel encoders stale)' in names
    for n in ('touch sensor in contact', 'touch sensor in range', 'arm in workspace',
              'controllers alive (arm command, platform command, platform motion silent)', 'weld board ready'):
        assert n in names


def test_staleness_names_the_sensor():
    m = fed(t=1.0)
    m.tracking_error(1.25, 0, 0, 0, True)
    m.joint_states(1.25, GOOD)
    inp = m.inputs(1.25)
    assert not inp.sensors_fresh and inp.stale == 'wheel encoders'
    assert not inp.controllers_alive and not inp.weld_board_ok


def test_silent_controller_streams_are_named():
    m = fed(t=1.0)
    m.command('arm', 1.05, False)
    m.command('platform', 1.05, False)
    inp = m.inputs(1.15)      # the platform's motion 0.15 s old, the commands 0.10 s (the timeout)
    assert not inp.controllers_alive and inp.silent == 'platform motion'
    assert 'controllers alive (platform motion silent)' in failing_checks(inp)
    m.motion(1.15, 0.0)
    assert m.inputs(1.15).controllers_alive and m.inputs(1.15).silent == ''
    inp = m.inputs(1.3)
    assert inp.silent == 'arm command, platform command, platform motion'


def test_a_stale_zero_speed_is_not_a_robot_standing_still():
    """The measured speed v_P = 0 decides that the travel stopped (crater fill): a motion stream that
    went silent, or sends NaN, keeps its last value, so it must fail 'controllers alive' instead."""
    m = fed(t=1.0)
    for t in (1.05, 1.15):
        m.command('arm', t, False)
        m.command('platform', t, False)
        m.motion(t, math.nan)          # no measurement
    inp = m.inputs(1.15)
    assert inp.speed == 0.0 and not inp.controllers_alive and inp.silent == 'platform motion (no valid estimate)'
    m.motion(1.16, 0.5, valid=False)     # PlatformMotion.valid false: do not use v
    inp = m.inputs(1.16)
    assert inp.speed == 0.0 and inp.silent == 'platform motion (no valid estimate)'
    m.motion(1.17, 0.004)
    assert m.inputs(1.17).controllers_alive and m.inputs(1.17).speed == 0.004
    m.motion(1.18, 0.5, valid=False)     # one invalid estimate inside the timeout: still alive
    assert m.inputs(1.18).controllers_alive and m.inputs(1.18).speed == 0.004


def test_wheel_encoders_marked_invalid_fail_the_sensor_check_at_once():
    """A base board fault: its samples keep coming (fresh) but marked invalid -- not a usable sensor."""
    m = fed()
    m.wheel_encoders(1.0, valid=False)
    inp = m.inputs(1.0)
    assert not inp.sensors_fresh and inp.stale == 'wheel encoders marked invalid'
    assert 'sensors fresh (wheel encoders marked invalid stale)' in failing_checks(inp)
    m.wheel_encoders(1.01)
    assert m.inputs(1.01).sensors_fresh


def test_safe_stop_and_estop_and_board_fault():
    m = fed()
    m.command('platform', 1.0, True)
    m.estop(True)
    m.weld_state(1.0, True, True, True)
    inp = m.inputs(1.0)
    # the board's fault is the arc lost with the contactor closed: an arc fault, the board still works
    assert inp.controllers_safe_stop and inp.estop and inp.weld_board_ok and inp.arc_lost and not inp.arc_established
    assert 'weld board ready' in failing_checks(inp)
    m.weld_state(1.1, True, False, False)
    assert not m.inputs(1.1).arc_lost
    with pytest.raises(ValueError, match='unknown command stream'):
        m.command('torch', 1.0, False)


def test_arc_established_needs_a_fresh_valid_board():
    m = fed()
    m.weld_state(1.0, True, False, True)
    assert m.inputs(1.0).arc_established
    assert not m.inputs(1.5).arc_established          # the board went silent


@pytest.mark.parametrize('angles, words', [
    ((math.pi / 4, 0.01, 0.0), 'joint_2'),
    ((math.pi / 4, 0.1, 0.0), 'near singular'),
    ((math.nan, 1.0, 0.0), 'finite'),
])
def test_workspace(angles, words):
    m = fed()
    m.joint_states(1.0, angles)
    assert not m.inputs(1.0).arm_in_workspace and words in m.workspace_reason


def test_distance_integrates_the_measured_speed_and_resets():
    m = fed(t=0.0)
    for k in range(1, 101):
        m.motion(k * 0.01, 0.0075)
    assert m.distance == pytest.approx(0.0075 * 1.0 - 0.5 * 0.0075 * 0.01, rel=1e-9)
    assert m.inputs(1.0).speed == 0.0075
    m.reset()
    assert m.distance == 0.0


def test_the_reference_distance_wins_over_the_odometry():
    """On a curved seam the platform's odometry is not the torch's progress: the supervisor sets the
    reference's progress, which the inputs and the seam-end gate then use."""
    m = fed(t=0.0, seam_length=1.0)
    m.motion(1.0, 0.01)
    m.reference_distance = 0.5
    assert m.inputs(1.0).distance == 0.5 and m.odometry_distance == pytest.approx(0.005)
    m.tracking_error(1.0, 0, 0, 0, False)
    m.touch_raw(1.0, reading(a2=math.radians(25.0), in_range=False))   # an end signature at 0.5 of 1.0 m
    assert m.inputs(1.0).contact_lost and 'before the seam' in m.touch_reason
    m.reset()
    assert m.reference_distance is None and m.distance == 0.0


def test_seam_end_versus_lost_contact():
    m = fed(seam_length=0.0)
    # the end: roller arm swung out, slider and sensor arm inside their ranges
    m.tracking_error(1.0, 0, 0, 0, False)
    m.touch_raw(1.0, reading(a2=math.radians(25.0), in_range=False))
    inp = m.inputs(1.0)
    assert inp.seam_end_detected and not inp.touch_in_contact and not inp.contact_lost
    m.reset()
    # mid-seam: the slider at its stop
    m.touch_raw(1.0, reading(a2=math.radians(25.0), d=-0.01545 + 0.025, in_range=False))
    inp = m.inputs(1.0)
    assert not inp.seam_end_detected and inp.contact_lost and 'slider' in m.touch_reason


def test_without_raw_samples_tracking_error_valid_decides_contact():
    m = CycleMonitor()
    m.tracking_error(1.0, 0, 0, 0, True)
    assert m.inputs(1.0).touch_in_contact
    m.tracking_error(1.0, 0, 0, 0, False)
    assert not m.inputs(1.0).touch_in_contact and m.inputs(1.0).contact_lost


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match='sensor_timeout_s'):
        MonitorConfig(sensor_timeout_s=0.0)
    with pytest.raises(ValueError, match='seam_length'):
        MonitorConfig(seam_length=-1.0)


def test_the_weld_board_reason_says_why_it_is_lost():
    """An abort's reason says what the supervisor saw: silent (the state's age against the timeout),
    marked invalid; never heard of (a board fault is the arc lost: ``arc_lost``, not a lost board)."""
    m = fed(weld_state_timeout_s=0.3)
    assert m.inputs(1.2).weld_board_ok and m.inputs(1.2).weld_board == ''
    late = m.inputs(1.45)
    assert not late.weld_board_ok and late.weld_board == 'state 0.450 s old (timeout 0.3 s)'
    m.weld_state(1.5, False, False, False)
    assert m.inputs(1.5).weld_board == 'state marked invalid by its driver'
    m.weld_state(1.6, True, True, False)
    assert m.inputs(1.6).weld_board_ok and m.inputs(1.6).weld_board == '' and m.inputs(1.6).arc_lost
    m.weld_state(1.7, True, False, False)
    assert m.inputs(1.7).weld_board_ok and m.inputs(1.7).weld_board == ''
    assert CycleMonitor().inputs(0.0).weld_board == 'no state received'
