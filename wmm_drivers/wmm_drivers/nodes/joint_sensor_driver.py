"""joint_sensor_driver: arm board joint-encoder interface -> JOINT_STATES (th1..th3 and rates).

Rates come from a least-squares slope over the device timestamps (conversions.JointRateEstimator).
A sample with a joint outside its limits or a count outside the encoder range is NOT published (the
controllers then see a stale input and stop safely) and gives a WARN/ERROR diagnostic. A sample of a
board that reports a hardware fault IS published, marked invalid: every position and velocity NaN
(sensor_msgs/JointState has no validity field; wmm_control.validity), so the controllers stop at its stamp.
"""
from __future__ import annotations

from sensor_msgs.msg import JointState

from wmm_control import topics
from wmm_control.validity import invalid_joint_values
from wmm_drivers import conversions as C
from wmm_drivers import protocol as P
from wmm_drivers.nodes.driver_base import ERROR, OK, BoardDriver, run


class JointSensorDriver(BoardDriver):
    BOARD = P.BoardKind.ARM_JOINTS
    DEFAULT_PORT = '/dev/wmm_arm_joints'
    NODE_NAME = topics.JOINT_SENSOR_DRIVER

    def declare_driver_parameters(self):
        d = C.JointSensorCalibration()
        self._declare('calibration.counts_max', d.counts_max, 'largest encoder count', (1, 2 ** 31 - 1))
        self._declare('calibration.offset', list(d.offset), 'joint angles th1..th3 at count 0 [rad]')
        self._declare('calibration.gain', list(d.gain), 'joint encoder gains [rad/count]')
        self._declare('calibration.angle_min', list(d.angle_min), 'lower joint limits [rad]')
        self._declare('calibration.angle_max', list(d.angle_max), 'upper joint limits [rad]')
        self._declare('rate_window_s', d.rate_window_s, 'window of the joint rate estimate [s]', (0.001, 1.0))
        self.cal = d
        self.estimator = C.JointRateEstimator(d.rate_window_s)
        self.clock_unwrap = C.Unwrapper(32)
        self.published = 0
        self.rejected_samples = 0
        self.invalid_published = 0
        self.last_reason = ''

    def create_interfaces(self):
        self.pub = self.create_publisher(JointState, topics.local(topics.JOINT_STATES), topics.QOS_DEPTH)

    def configure_driver(self):
        self.cal = C.JointSensorCalibration(
            counts_max=self.p('calibration.counts_max'),
            offset=tuple(self.p('calibration.offset')), gain=tuple(self.p('calibration.gain')),
            angle_min=tuple(self.p('calibration.angle_min')), angle_max=tuple(self.p('calibration.angle_max')),
            rate_window_s=self.p('rate_window_s'))
        self.reset_stream_state()

    def reset_stream_state(self):
        self.estimator = C.JointRateEstimator(self.cal.rate_window_s)
        self.clock_unwrap = C.Unwrapper(32)
        self.last_reason = ''

    def handle_sample(self, msg: P.JointSample):
        if self.board_fault:                    # the board says its readings are not to be trusted
            self._publish(invalid_joint_values(3), invalid_joint_values(3))
            self.invalid_published += 1
            return
        reading = C.joint_angles_from_counts(msg.counts, self.cal)
        if not reading.in_range:
            self.rejected_samples += 1
            self.last_reason = reading.reason
            return
        self.last_reason = ''
        t = self.clock_unwrap.update(msg.device_time_us) * 1e-6
        rates = self.estimator.update(reading.angles, t)
        self._publish([float(a) for a in reading.angles], [float(r) for r in rates])

    def _publish(self, position, velocity):
        js = JointState()
        js.header.stamp = self.sample_stamp     # when the board took it (device clock)
        js.header.frame_id = topics.PLATFORM_FRAME
        js.name = list(topics.JOINT_NAMES)
        js.position = position
        js.velocity = velocity
        self.pub.publish(js)
        self.published += 1

    def driver_status(self):
        if self.last_reason:
            return ERROR, f'joint reading rejected (not published): {self.last_reason}'
        return OK, 'streaming'

    def driver_values(self):
        return [('samples_published', str(self.published)), ('samples_rejected', str(self.rejected_samples)),
                ('samples_invalid', str(self.invalid_published))]


def main(args=None):
    run(JointSensorDriver, args)


if __name__ == '__main__':
    main()
