"""manipulator_controller node: E_T (touch sensor) + Theta (joints) + (v_P, w_P) -> Theta' (Eq. 26).

Thin glue over :class:`wmm_control.manipulator_controller.ManipulatorController` (Fig. 8, upper
block): inputs TRACKING_ERROR and JOINT_STATES (sensors), PLATFORM_MOTION (feedback from the
platform controller, stamped t_{k-1} in lockstep: wmm_msgs/PlatformMotion; ``valid = false`` or
``safe_stop`` stops the arm within one period, issue 14); output ARM_JOINT_VELOCITY_CMD, which is also
the joint-rate feedback of the platform controller. Triggering, parameters, safety: nodes/common.py.
"""
from __future__ import annotations

import math
import sys

from sensor_msgs.msg import JointState
from wmm_msgs.msg import JointVelocityCommand, PlatformMotion, TrackingError

from wmm_control import topics
from wmm_control.joint_limits import limit_rates, soft_limits
from wmm_control.manipulator_controller import ManipulatorController
from wmm_control.nodes.common import ERROR, NS, OK, WARN, ControllerNode, finite, joint_positions, run
from wmm_control.validity import SENSOR_DRIVER, invalid_sample_fault, joint_state_marked_invalid

# Plausibility bounds of the inputs (beyond them the value is a fault, not a tracking error).
MAX_E12 = 0.2            # [m]  |e1|, |e2|: the touch sensor's reach is a few cm
MAX_E3 = math.pi / 2     # [rad]
MAX_JOINT = 2 * math.pi  # [rad]
MAX_V_P = 2.0            # [m/s]
MAX_W_P = 10.0           # [rad/s]


def check_tracking_error(m) -> str | None:
    if not m.valid:
        return (f'{topics.TRACKING_ERROR}: valid = false (sensor out of range / lost contact, or a board fault: '
                f'see the {SENSOR_DRIVER[topics.TRACKING_ERROR]} status on {topics.DIAGNOSTICS})')
    e1, e2, e3 = m.e1, m.e2, m.e3
    if not finite(e1, e2, e3):
        return f'{topics.TRACKING_ERROR}: non-finite e = ({e1}, {e2}, {e3})'
    if abs(e1) > MAX_E12 or abs(e2) > MAX_E12 or abs(e3) > MAX_E3:
        return (f'{topics.TRACKING_ERROR}: e = ({e1:.4g} m, {e2:.4g} m, {e3:.4g} rad) out of range '
                f'(|e1|,|e2| <= {MAX_E12} m, |e3| <= {MAX_E3:.4g} rad)')
    return None


def check_joint_sample(js) -> str | None:
    """A JointState its driver marked invalid (board fault: every position NaN, wmm_control.validity)."""
    if joint_state_marked_invalid(js.position):
        st = js.header.stamp
        return invalid_sample_fault(topics.JOINT_STATES, st.sec + st.nanosec / NS)
    return None


def check_joints(th) -> str | None:
    if not finite(*th):
        return f'{topics.JOINT_STATES}: non-finite theta = {th}'
    if abs(th[0]) > MAX_JOINT or abs(th[1]) > MAX_JOINT or abs(th[2]) > MAX_JOINT:
        return f'{topics.JOINT_STATES}: theta = {th} out of range (|th| <= 2 pi)'
    return None


def check_motion(v, w) -> str | None:
    if not finite(v, w):
        return f'{topics.PLATFORM_MOTION}: non-finite (v_P, w_P) = ({v}, {w})'
    if abs(v) > MAX_V_P or abs(w) > MAX_W_P:
        return f'{topics.PLATFORM_MOTION}: (v_P, w_P) = ({v:.4g}, {w:.4g}) out of range'
    return None


class ManipulatorControllerNode(ControllerNode):
    """Kinematic controller of the 3-link arm (paper Eq. 24-26) as a ROS 2 node."""

    NODE_NAME = topics.MANIPULATOR_CONTROLLER
    SENSORS = ((topics.TRACKING_ERROR, TrackingError), (topics.JOINT_STATES, JointState))
    FEEDBACK = (topics.PLATFORM_MOTION, PlatformMotion)

    def __init__(self, **kwargs):
        self._joint_index: dict = {}
        self._cmd = JointVelocityCommand()
        self._last = None
        super().__init__(self.NODE_NAME, **kwargs)
        self._pub = self.create_publisher(JointVelocityCommand, topics.local(topics.ARM_JOINT_VELOCITY_CMD), topics.QOS_DEPTH)

    def build(self, profile) -> None:
        self.controller = ManipulatorController(profile)
        self._soft_lo, self._soft_hi = soft_limits(profile)

    def reset_maths(self) -> None:
        self.controller.reset()

    def feedback_stop(self, fb):
        if fb.safe_stop or not fb.valid:
            st = fb.header.stamp
            what = 'safe_stop (the platform is in safe stop)' if fb.safe_stop else \
                'valid = false (stale or faulted platform motion estimate)'
            return (f'following {topics.PLATFORM_CONTROLLER}: {topics.PLATFORM_MOTION} stamped '
                    f'{st.sec + st.nanosec / NS:.3f} s has {what}: zero joint rates')
        return None

    def control_step(self, stamp, msgs, fb, dt, fault):
        if fault is None:
            fault = self._compute(msgs, fb, dt)
            if fault is None:
                c = self._last
                rates = self.ramp.apply(c.theta_dot, dt)   # = theta_dot except while resuming from a stop
                rates, blocked = limit_rates(self._theta, rates, self._soft_lo, self._soft_hi, dt)
                self._publish(stamp, rates, bool(c.saturated), bool(c.near_singular), False)
                if blocked:
                    return WARN, 'at a joint soft limit: motion toward it cut for ' + ', '.join(
                        f'{topics.JOINT_NAMES[i]} (th = {self._theta[i]:.4g} rad, soft limit '
                        f'[{self._soft_lo[i]:.4g}, {self._soft_hi[i]:.4g}])' for i in blocked)
                if c.saturated or c.near_singular:
                    return WARN, 'saturated' if c.saturated else 'near singular: damped least squares'
                return OK, 'running'
        self._publish(stamp, (0.0, 0.0, 0.0), False, False, True)
        return ERROR, fault

    def _compute(self, msgs, fb, dt):
        te, js = msgs
        f = check_tracking_error(te) or check_joint_sample(js)
        if f:
            return f
        th, f = joint_positions(js, self._joint_index)
        if f or (f := check_joints(th)):
            return f
        self._theta = th
        cyc = self.cycle               # require_cycle: the weld cycle's (ramped) reference speed
        if cyc is not None:
            try:
                self.controller.set_reference_speed(cyc.v_r)
            except ValueError as exc:
                return f'{topics.CYCLE}: {exc}'
        if fb is None:                 # first step: no feedback yet, the platform is at rest
            v_p = w_p = 0.0
        else:
            v_p, w_p = fb.v, fb.w
            if f := check_motion(v_p, w_p):
                return f
        try:
            c = self.controller.step((te.e1, te.e2, te.e3), th, v_p, w_p, dt)
        except ValueError as exc:      # the maths refuses an input: a fault, never a crash
            return f'manipulator controller: {exc}'
        td = c.theta_dot
        if not finite(td[0], td[1], td[2]):
            return f'controller returned non-finite theta_dot {tuple(td)}'
        self._last = c
        return None

    FEEDBACK_CONSUMER = topics.PLATFORM_CONTROLLER

    def output_links(self):
        return [(self._pub, self._consumers(self.FEEDBACK_CONSUMER, driver=True))]

    def republish_last(self) -> None:
        self._pub.publish(self._cmd)

    def publish_safe(self, stamp) -> None:
        self._publish(stamp, (0.0, 0.0, 0.0), False, False, True)

    def idle_step(self, stamp, msgs) -> None:
        self._publish(stamp, (0.0, 0.0, 0.0), False, False, False)

    def _publish(self, stamp, rates, saturated, near_singular, safe_stop):
        m = self._cmd
        m.header.stamp = stamp
        v = m.velocity
        v[0], v[1], v[2] = rates[0], rates[1], rates[2]
        m.saturated = saturated
        m.near_singular = near_singular
        m.safe_stop = safe_stop
        self._pub.publish(m)

    def status_values(self):
        m = self._cmd
        return [('theta_dot', ' '.join(f'{x:.6g}' for x in m.velocity)), ('saturated', str(m.saturated)),
                ('near_singular', str(m.near_singular)), ('safe_stop', str(m.safe_stop))]


def main(argv=None) -> int:
    return run(ManipulatorControllerNode, argv)


if __name__ == '__main__':
    sys.exit(main())
