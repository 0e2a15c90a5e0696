"""Validity of the controllers' sensor samples (issue 14): one definition for the drivers and the controllers.

A board that reports a hardware fault (``FLAG_FAULT``, ``ErrorReport`` SENSOR_FAULT / OVERCURRENT) keeps
streaming; its driver keeps PUBLISHING every sample, marked invalid, instead of dropping it, so that in
lockstep the sensor set of that stamp t_k is still complete and the controllers' step at t_k happens
and stops the machine (a dropped sample stops it only after ``input_timeout_s``, ~10 periods):

- ``wmm_msgs/TrackingError``: ``valid = false``, e = 0 (touch_sensor_driver);
- ``wmm_msgs/WheelEncoders``: ``valid = false``, ticks held at the last valid count, speeds NaN
  (base_driver);
- ``sensor_msgs/JointState`` has no validity field: every position and velocity is NaN (the joint
  names stay) -- :func:`invalid_joint_values` / :func:`joint_state_marked_invalid`. NaN, not a flag
  elsewhere, so that a consumer ignoring the convention cannot take it for a position.

The controllers turn a marked sample into an own fault (zero command, ``safe_stop``, latched like the
other own faults) whose reason names the topic and the driver that marked it: :func:`invalid_sample_fault`.
ROS-free.
"""
from __future__ import annotations

import math
from typing import List, Sequence

from wmm_control import topics

#: the robot's publisher of each sensor topic the controllers read (the sim marks nothing invalid)
SENSOR_DRIVER = {
    topics.TRACKING_ERROR: topics.TOUCH_SENSOR_DRIVER,
    topics.JOINT_STATES: topics.JOINT_SENSOR_DRIVER,
    topics.WHEEL_ENCODERS: topics.BASE_DRIVER,
}


def invalid_joint_values(n: int) -> List[float]:
    """Positions (or velocities) of a JointState sample marked invalid: ``n`` NaNs."""
    return [math.nan] * int(n)


def joint_state_marked_invalid(position: Sequence[float]) -> bool:
    """True if a JointState's positions say 'invalid sample': there are some and every one is NaN.

    (One NaN among finite positions is a bad reading, not the marker: the controllers refuse it as a
    non-finite theta.)"""
    if len(position) == 0:
        return False
    for p in position:
        if not math.isnan(p):
            return False
    return True


def invalid_sample_fault(topic: str, stamp_s: float) -> str:
    """The controllers' fault reason for a sample marked invalid: the topic, its stamp and its driver."""
    driver = SENSOR_DRIVER.get(topic, 'its publisher')
    return (f'{topic} stamped {stamp_s:.3f} s is marked invalid by {driver} (board fault: see the '
            f'{driver} status on {topics.DIAGNOSTICS})')
