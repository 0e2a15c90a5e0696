"""base_driver: base board -> WHEEL_ENCODERS and ODOM (Eq. 2-7); BASE_WHEEL_TORQUE_CMD -> wheel motors.

Ticks are unwrapped from the board's i32 counters, signed forward-positive, and integrated by
conversions.OdometryIntegrator on the device clock. Torque commands go through
MotorCommandForwarder (stamp, safe_stop, single expected publisher, e-stop, limits; zero on
timeout/fault/deactivate/port loss).

The published ticks (``WheelEncoders.*_ticks``) never jump: when the stream restarts (board reset,
reconnect, re-activation) the first new sample is given the last published count and the board's
counter is followed from there (an offset), so the estimators see no step. Wheel motion while no
sample came (the reset or the unplugged cable) is not counted -- the odometry loses that much, it never
sees a spike; the reset is counted in the diagnostics (``board_resets``, ``device_clock_resets``).

A sample of a board that reports a hardware fault is published on WHEEL_ENCODERS with ``valid = false``
(ticks held at the last published count, speeds NaN; no ODOM), so the platform controller stops at
its stamp (wmm_control.validity); every good reading has ``valid = true``.
"""
from __future__ import annotations

import math

from nav_msgs.msg import Odometry
from wmm_msgs.msg import WheelEncoders, WheelTorqueCommand

from wmm_control import topics
from wmm_drivers import conversions as C
from wmm_drivers import protocol as P
from wmm_drivers.nodes.driver_base import WARN, BoardDriver, run
from wmm_drivers.nodes.motor_command import MotorCommandForwarder


class BaseDriver(BoardDriver):
    BOARD = P.BoardKind.BASE
    DEFAULT_PORT = '/dev/wmm_base'
    NODE_NAME = topics.BASE_DRIVER
    RESET_NOTE = '; published wheel ticks continue from the last count (no jump)'

    def declare_driver_parameters(self):
        d = C.EncoderCalibration()
        self._declare('calibration.ticks_per_rev', d.ticks_per_rev, 'encoder counts per wheel revolution',
                      (1, 2 ** 31 - 1))
        self._declare('calibration.wheel_radius', d.wheel_radius, 'wheel radius r [m]', (0.001, 1.0))
        self._declare('calibration.half_track', d.half_track, 'half the wheel track b [m]', (0.001, 2.0))
        self._declare('calibration.right_sign', d.right_sign, '+1/-1: right wheel forward counts up', (-1, 1))
        self._declare('calibration.left_sign', d.left_sign, '+1/-1: left wheel forward counts up', (-1, 1))
        self._declare('speed_window_s', d.speed_window_s, 'window of the wheel speed estimate [s]', (0.001, 1.0))
        self._declare('max_wheel_torque', 5.0, 'commands above this |tau| [N m] are refused (read-only)',
                      (0.0, 100.0), read_only=True)
        self._last_ticks = None             # last published (right, left): continuity across restarts
        self._tick_offset = (0, 0)
        self._rebase = False
        self.cal = d
        self.odom = C.OdometryIntegrator(d)
        self.unwrap_r, self.unwrap_l, self.unwrap_t = C.Unwrapper(32), C.Unwrapper(32), C.Unwrapper(32)
        self.board_flags = 0
        self.published = 0
        self.invalid_published = 0

    def create_interfaces(self):
        self.enc_pub = self.create_publisher(WheelEncoders, topics.local(topics.WHEEL_ENCODERS), topics.QOS_DEPTH)
        self.odom_pub = self.create_publisher(Odometry, topics.local(topics.ODOM), topics.QOS_DEPTH)
        self.cmd = MotorCommandForwarder(self, self._send_cmd, 2, 'max_wheel_torque', topics.BASE_WHEEL_TORQUE_CMD,
                                         topics.PLATFORM_CONTROLLER)
        self.create_subscription(WheelTorqueCommand, topics.local(topics.BASE_WHEEL_TORQUE_CMD), self._on_cmd, topics.QOS_DEPTH)

    def _send_cmd(self, seq, vals):
        return self.link is not None and self.link.send(P.WheelTorqueCmd(seq, vals[0], vals[1]))

    def _on_cmd(self, msg: WheelTorqueCommand):
        self.cmd.forward([msg.right_torque, msg.left_torque], msg.header.stamp, msg.safe_stop)

    def send_zero(self):
        self.cmd.zero()

    def configure_driver(self):
        if self.p('calibration.right_sign') == 0 or self.p('calibration.left_sign') == 0:
            raise ValueError('calibration.right_sign and calibration.left_sign must be +1 or -1')
        self.cal = C.EncoderCalibration(
            ticks_per_rev=self.p('calibration.ticks_per_rev'), wheel_radius=self.p('calibration.wheel_radius'),
            half_track=self.p('calibration.half_track'), right_sign=self.p('calibration.right_sign'),
            left_sign=self.p('calibration.left_sign'), speed_window_s=self.p('speed_window_s'))
        self.reset_stream_state()

    def reset_stream_state(self):
        # keep the pose across a reconnect; the tick baseline restarts with the new stream
        pose = self.odom.pose
        self.odom = C.OdometryIntegrator(self.cal, pose)
        self.unwrap_r, self.unwrap_l, self.unwrap_t = C.Unwrapper(32), C.Unwrapper(32), C.Unwrapper(32)
        self._rebase = self._last_ticks is not None

    def handle_sample(self, msg: P.BaseSample):
        self.board_flags = msg.flags
        if self.board_fault:               # not a reading: marked invalid, the counters are not followed
            r, l = self._last_ticks if self._last_ticks is not None else (0, 0)
            self.enc_pub.publish(self._encoders(msg.sequence, r, l, math.nan, math.nan, False))
            self.invalid_published += 1
            return
        r = self.unwrap_r.update(msg.right_ticks) * self.cal.right_sign
        l = self.unwrap_l.update(msg.left_ticks) * self.cal.left_sign
        if self._rebase:                   # a restarted stream continues from the last published count
            self._tick_offset = (self._last_ticks[0] - r, self._last_ticks[1] - l)
            self._rebase = False
        r, l = r + self._tick_offset[0], l + self._tick_offset[1]
        t = self.unwrap_t.update(msg.device_time_us) * 1e-6
        pose, tw = self.odom.update(r, l, t)
        if not all(math.isfinite(x) for x in (*pose, tw.v, tw.w)):
            return
        stamp = self.sample_stamp          # when the board took it (device clock)
        enc = self._encoders(msg.sequence, int(r), int(l), tw.right_speed, tw.left_speed, True)
        od = Odometry()
        od.header.stamp = stamp
        od.header.frame_id = topics.WORLD_FRAME
        od.child_frame_id = topics.PLATFORM_FRAME
        od.pose.pose.position.x, od.pose.pose.position.y = pose.x, pose.y
        od.pose.pose.orientation.z = math.sin(pose.phi / 2)
        od.pose.pose.orientation.w = math.cos(pose.phi / 2)
        od.twist.twist.linear.x, od.twist.twist.angular.z = tw.v, tw.w
        self._last_ticks = (int(r), int(l))
        self.enc_pub.publish(enc)
        self.odom_pub.publish(od)
        self.published += 1

    def _encoders(self, sequence, right, left, right_speed, left_speed, valid) -> WheelEncoders:
        enc = WheelEncoders()
        enc.header.stamp = self.sample_stamp    # when the board took it (device clock)
        enc.header.frame_id = topics.PLATFORM_FRAME
        enc.sequence = sequence
        enc.right_ticks, enc.left_ticks = right, left
        enc.ticks_per_rev = self.cal.ticks_per_rev
        enc.right_speed, enc.left_speed = right_speed, left_speed
        enc.valid = valid
        return enc

    def driver_status(self):
        if self.board_flags & P.FLAG_WATCHDOG and not self.cmd.zeroed_for_timeout:
            return WARN, 'board motor watchdog tripped: outputs zero'
        return self.cmd.status()

    def driver_values(self):
        return [('samples_published', str(self.published)), ('samples_invalid', str(self.invalid_published)),
                ('board_watchdog', str(bool(self.board_flags & P.FLAG_WATCHDOG)))] + self.cmd.values()


def main(args=None):
    run(BaseDriver, args)


if __name__ == '__main__':
    main()
