"""platform_controller node: Theta + Theta' (arm feedback) + encoders -> wheel torques (Eq. 13/39/46).

Thin glue over :class:`wmm_control.estimation.PlatformMotionEstimator` (v_P, w_P from the wheel
encoders) and :class:`wmm_control.sliding_mode.PlatformController` (Fig. 8, lower block). Inputs:
JOINT_STATES, WHEEL_ENCODERS, TRACKING_ERROR (sensors; the tracking error is only checked: an invalid
touch sensor stops the platform too), ARM_JOINT_VELOCITY_CMD (the manipulator's Theta', feedback
stamped t_{k-1} in lockstep; its ``safe_stop`` stops the platform within one period, issue 14).
Outputs: BASE_WHEEL_TORQUE_CMD, PLATFORM_MOTION (wmm_msgs/PlatformMotion, feedback into the
manipulator controller, published every step, also in safe stop, with ``valid`` = the estimate comes
from a fresh, sane encoder reading and ``safe_stop`` = this controller's own fault), PLATFORM_ERROR.
"""
from __future__ import annotations

import sys

from sensor_msgs.msg import JointState
from wmm_msgs.msg import JointVelocityCommand, PlatformError, PlatformMotion, TrackingError, WheelEncoders, \
    WheelTorqueCommand

from wmm_control import topics
from wmm_control.estimation import PlatformMotionEstimator
from wmm_control.nodes.common import ERROR, NS, OK, WARN, ControllerNode, finite, joint_positions, run, \
    stamp_ns
from wmm_control.nodes.manipulator_controller import check_joint_sample, check_joints, check_tracking_error
from wmm_control.nodes.listeners import listened
from wmm_control.sliding_mode import PlatformController
from wmm_control.validity import invalid_sample_fault

MAX_JOINT_RATE_FB = 100.0   # [rad/s] plausibility of the fed-back arm command


def check_encoders(m) -> str | None:
    if not m.valid:                 # the base board reports a fault (wmm_control.validity)
        st = m.header.stamp
        return invalid_sample_fault(topics.WHEEL_ENCODERS, st.sec + st.nanosec / NS)
    if m.ticks_per_rev <= 0:
        return f'{topics.WHEEL_ENCODERS}: ticks_per_rev = {m.ticks_per_rev} (must be > 0)'
    return None


def make_estimator(profile) -> PlatformMotionEstimator:
    """The encoder estimator configured from the profile (model-based observer fed with set_torque)."""
    return PlatformMotionEstimator.from_profile(profile)


class PlatformControllerNode(ControllerNode):
    """Sliding-mode controller of the differential-drive platform (paper Eq. 34-47) as a ROS 2 node."""

    NODE_NAME = topics.PLATFORM_CONTROLLER
    SENSORS = ((topics.JOINT_STATES, JointState), (topics.WHEEL_ENCODERS, WheelEncoders),
               (topics.TRACKING_ERROR, TrackingError))
    FEEDBACK = (topics.ARM_JOINT_VELOCITY_CMD, JointVelocityCommand)

    def __init__(self, **kwargs):
        self._joint_index: dict = {}
        self._tau = WheelTorqueCommand()
        self._motion = PlatformMotion()
        self._motion.header.frame_id = topics.PLATFORM_FRAME
        self._err = PlatformError()
        self._last = None
        self._enc_stamp = None      # stamp of the newest encoder reading fed to the estimator
        self.v_p = self.w_p = 0.0
        super().__init__(self.NODE_NAME, **kwargs)
        q = topics.QOS_DEPTH
        self._tau_pub = self.create_publisher(WheelTorqueCommand, topics.local(topics.BASE_WHEEL_TORQUE_CMD), q)
        self._motion_pub = self.create_publisher(PlatformMotion, topics.local(topics.PLATFORM_MOTION), q)
        self._err_pub = self.create_publisher(PlatformError, topics.local(topics.PLATFORM_ERROR), q)

    def build(self, profile) -> None:
        self.controller = PlatformController(profile)
        self.estimator = make_estimator(profile)
        self._enc_stamp = None

    def reset_maths(self) -> None:
        self.controller.reset()

    def _restart(self, t=None) -> None:
        super()._restart(t)
        if hasattr(self, 'profile'):   # a new run: the encoder history belongs to the old one
            self.estimator = make_estimator(self.profile)
            self._enc_stamp = None
            self.v_p = self.w_p = 0.0

    def _estimate(self, enc) -> str | None:
        """Feed the estimator (every step with a new, sane reading, also in safe stop)."""
        if enc is None:
            return None
        f = check_encoders(enc)
        if f:
            return f
        s = stamp_ns(enc.header.stamp)
        if self._enc_stamp is None or s > self._enc_stamp:
            self._enc_stamp = s
            try:
                v, w = self.estimator.update(enc.right_ticks, enc.left_ticks, enc.ticks_per_rev, s / NS)
            except ValueError as exc:
                return f'platform motion estimator: {exc}'
            if not finite(v, w):
                return f'estimator returned non-finite (v_P, w_P) = ({v}, {w})'
            self.v_p, self.w_p = v, w
        return None

    def feedback_stop(self, fb):
        if fb.safe_stop:
            st = fb.header.stamp
            return (f'following {topics.MANIPULATOR_CONTROLLER}: {topics.ARM_JOINT_VELOCITY_CMD} stamped '
                    f'{st.sec + st.nanosec / NS:.3f} s has safe_stop (the arm is in safe stop): zero torques')
        return None

    def _fresh(self, enc, stamp) -> bool:
        """The encoder reading is the one of this step (synced) or younger than input_timeout_s (timer)."""
        return enc is not None and stamp_ns(stamp) - stamp_ns(enc.header.stamp) <= self.input_timeout_s * NS

    def control_step(self, stamp, msgs, fb, dt, fault):
        js, enc, te = msgs
        enc_fault = self._estimate(enc)
        if enc_fault:
            self.v_p = self.w_p = 0.0   # unknown motion: report rest (the torques are zero too)
        following = fault is not None and fault is self._follow
        # torque first: it is what the plant (the sim's lockstep) waits for; the motion feedback is
        # needed by the manipulator controller only at the next stamp
        if fault is None:
            fault = enc_fault or self._compute(js, te, fb, dt)
        if fault is None:
            c = self._last
            s = self.ramp.scale(dt)                         # 1 except while resuming from a stop
            tau_r, tau_l = s * c.tau_rw, s * c.tau_lw
            self._publish_torque(stamp, tau_r, tau_l, bool(c.saturated), False)
            self.estimator.set_torque(tau_r, tau_l)         # held until the next sample
        else:
            self._publish_torque(stamp, 0.0, 0.0, False, True)
            self.estimator.set_torque(0.0, 0.0)
        m = self._motion
        m.header.stamp = stamp
        m.v = self.v_p
        m.w = self.w_p
        m.valid = enc_fault is None and self._fresh(enc, stamp)
        m.safe_stop = fault is not None and not following   # its own fault, not the arm's it follows
        self._motion_pub.publish(m)
        if fault is not None:
            return ERROR, fault
        if listened(self._err_pub):        # E_mb is for monitoring and the sim's series only
            e = self._err
            e.header.stamp = stamp
            e.e4, e.e5, e.e6 = c.e4, c.e5, c.e6
            e.e4_dot, e.e5_dot, e.e6_dot = c.e4_dot, c.e5_dot, c.e6_dot
            e.s1, e.s2, e.psi = c.s1, c.s2, float(c.psi)
            self._err_pub.publish(e)
        if c.saturated:
            return WARN, 'wheel torque saturated'
        return OK, 'running'

    def _compute(self, js, te, fb, dt):
        f = check_tracking_error(te) or check_joint_sample(js)
        if f:
            return f
        th, f = joint_positions(js, self._joint_index)
        if f or (f := check_joints(th)):
            return f
        if fb is None:              # first step: the arm has not been commanded yet
            td = (0.0, 0.0, 0.0)
        else:
            v = fb.velocity
            td = (v[0], v[1], v[2])
            if not finite(*td) or max(abs(x) for x in td) > MAX_JOINT_RATE_FB:
                return f'{topics.ARM_JOINT_VELOCITY_CMD}: joint rates {td} non-finite or out of range'
        try:
            c = self.controller.step(th, td, self.v_p, self.w_p, dt)
        except ValueError as exc:
            return f'platform controller: {exc}'
        if not finite(c.tau_rw, c.tau_lw):
            return f'controller returned non-finite torques ({c.tau_rw}, {c.tau_lw})'
        self._last = c
        return None

    FEEDBACK_CONSUMER = topics.MANIPULATOR_CONTROLLER

    def output_links(self):
        # the sim's series readers of motion and error come with its torque reader (one participant's
        # endpoints are announced together); every discovered reader must be matched on each
        return [(self._tau_pub, self._consumers(driver=True)),
                (self._motion_pub, self._consumers(self.FEEDBACK_CONSUMER)),
                (self._err_pub, ())]

    def republish_last(self) -> None:
        self._tau_pub.publish(self._tau)
        self._motion_pub.publish(self._motion)
        if listened(self._err_pub) and self._err.header.stamp == self._tau.header.stamp:
            self._err_pub.publish(self._err)

    def publish_safe(self, stamp) -> None:
        self._publish_torque(stamp, 0.0, 0.0, False, True)
        self.estimator.set_torque(0.0, 0.0)
        m = self._motion
        m.header.stamp = stamp
        m.valid = False
        m.safe_stop = True
        self._motion_pub.publish(m)

    def idle_step(self, stamp, msgs) -> None:
        enc = msgs[1]
        enc_fault = self._estimate(enc)          # the estimate follows the wheels while idle, too
        self._publish_torque(stamp, 0.0, 0.0, False, False)
        self.estimator.set_torque(0.0, 0.0)
        m = self._motion
        m.header.stamp = stamp
        m.v, m.w = self.v_p, self.w_p
        m.valid = enc_fault is None and self._fresh(enc, stamp)
        m.safe_stop = False
        self._motion_pub.publish(m)

    def _publish_torque(self, stamp, right, left, saturated, safe_stop):
        m = self._tau
        m.header.stamp = stamp
        m.right_torque = right
        m.left_torque = left
        m.saturated = saturated
        m.safe_stop = safe_stop
        self._tau_pub.publish(m)

    def status_values(self):
        m = self._tau
        vals = [('tau_rw', f'{m.right_torque:.6g}'), ('tau_lw', f'{m.left_torque:.6g}'),
                ('v_P', f'{self.v_p:.6g}'), ('w_P', f'{self.w_p:.6g}'),
                ('saturated', str(m.saturated)), ('safe_stop', str(m.safe_stop))]
        c = self._last
        if c is not None:
            vals += [('e4', f'{c.e4:.6g}'), ('e5', f'{c.e5:.6g}'), ('e6', f'{c.e6:.6g}'),
                     ('s1', f'{c.s1:.6g}'), ('s2', f'{c.s2:.6g}'), ('psi', f'{float(c.psi):g}')]
        return vals


def main(argv=None) -> int:
    return run(PlatformControllerNode, argv)


if __name__ == '__main__':
    sys.exit(main())
