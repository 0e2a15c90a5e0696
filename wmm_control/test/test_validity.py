"""wmm_control.validity: the one convention for samples marked invalid (issue 14, board faults)."""
import math

from wmm_control import topics
from wmm_control.validity import SENSOR_DRIVER, invalid_joint_values, invalid_sample_fault, \
    joint_state_marked_invalid


def test_invalid_joint_values_are_the_marker():
    v = invalid_joint_values(3)
    assert len(v) == 3 and all(math.isnan(x) for x in v)
    assert joint_state_marked_invalid(v)


def test_a_bad_reading_or_an_empty_state_is_not_the_marker():
    assert not joint_state_marked_invalid([])                        # no positions: a malformed message
    assert not joint_state_marked_invalid([0.1, math.nan, 0.3])      # one NaN: a non-finite reading
    assert not joint_state_marked_invalid([0.1, 0.2, 0.3])
    assert not joint_state_marked_invalid([math.inf] * 3)


def test_the_fault_names_topic_stamp_and_driver():
    for topic, driver in SENSOR_DRIVER.items():
        msg = invalid_sample_fault(topic, 12.3456)
        assert topic in msg and driver in msg and '12.346 s' in msg and topics.DIAGNOSTICS in msg
    assert set(SENSOR_DRIVER) == {topics.TRACKING_ERROR, topics.JOINT_STATES, topics.WHEEL_ENCODERS}
