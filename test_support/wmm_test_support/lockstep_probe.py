"""Play the simulation's side of the lockstep protocol against the two controller nodes.

Used by the node tests and bench/bench_controllers.py (an rclpy node in the calling process): publish
one stamp's sensor set (TRACKING_ERROR, JOINT_STATES, WHEEL_ENCODERS), then wait for the controllers'
outputs stamped the same (ARM_JOINT_VELOCITY_CMD, BASE_WHEEL_TORQUE_CMD, PLATFORM_MOTION, ...).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Dict, Iterable, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from wmm_msgs.msg import CycleCommand, JointVelocityCommand, PlatformError, PlatformMotion, TrackingError, \
    WheelEncoders, WheelTorqueCommand

from wmm_control import topics

NS = 1_000_000_000
OUTPUTS = {
    topics.ARM_JOINT_VELOCITY_CMD: JointVelocityCommand,
    topics.BASE_WHEEL_TORQUE_CMD: WheelTorqueCommand,
    topics.PLATFORM_MOTION: PlatformMotion,
    topics.PLATFORM_ERROR: PlatformError,
}
COMMANDS = (topics.ARM_JOINT_VELOCITY_CMD, topics.BASE_WHEEL_TORQUE_CMD, topics.PLATFORM_MOTION)
SENSOR_TOPICS = (topics.TRACKING_ERROR, topics.JOINT_STATES, topics.WHEEL_ENCODERS)


@dataclass
class SensorSet:
    """One stamp's synthetic sensor readings (SI units)."""

    e: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    valid: bool = True
    theta: Tuple[float, float, float] = (0.7853981633974483, 1.5707963267948966, -0.7853981633974483)
    theta_rate: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    ticks: Tuple[int, int] = (0, 0)
    ticks_per_rev: int = 4096
    wheel_speed: Tuple[float, float] = (0.0, 0.0)
    enc_valid: bool = True          # WheelEncoders.valid (false: the base board reports a fault)


class LockstepProbe:
    """Publishers of the sensor topics + ESTOP, collectors of every controller output, keyed by stamp."""

    def __init__(self, node, executor=None):
        self.node = node
        self.executor = executor
        self.resend_s = 1.0      # step(): re-publish an unanswered sensor set after this long (wall)
        q = topics.QOS_DEPTH
        self.pub_error = node.create_publisher(TrackingError, topics.TRACKING_ERROR, q)
        self.pub_joints = node.create_publisher(JointState, topics.JOINT_STATES, q)
        self.pub_enc = node.create_publisher(WheelEncoders, topics.WHEEL_ENCODERS, q)
        self.pub_estop = node.create_publisher(Bool, topics.ESTOP, q)
        # the e-stop source QoS doc/ARCHITECTURE.md recommends: a late-joining controller gets the state
        self.pub_estop_latched = node.create_publisher(Bool, topics.ESTOP, QoSProfile(
            depth=topics.ESTOP_LATCHED_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.pub_cycle = node.create_publisher(CycleCommand, topics.CYCLE, q)
        self.by_stamp: Dict[str, Dict[int, object]] = {t: {} for t in OUTPUTS}
        self.counts: Dict[str, Dict[int, int]] = {t: {} for t in OUTPUTS}   # messages per stamp
        self.diagnostics: list = []
        for topic, cls in OUTPUTS.items():
            node.create_subscription(cls, topic, self._store(self.by_stamp[topic], self.counts[topic]), q)
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append, 100)
        self._te, self._js, self._enc = TrackingError(), JointState(), WheelEncoders()
        self._js.name = list(topics.JOINT_NAMES)

    @staticmethod
    def _store(bucket, counts):
        def cb(msg):
            st = msg.header.stamp
            t = st.sec * NS + st.nanosec
            bucket[t] = msg
            counts[t] = counts.get(t, 0) + 1
        return cb

    # ------------------------------------------------------------------ spinning
    def spin_once(self, timeout: float = 0.01) -> None:
        if self.executor is not None:
            self.executor.spin_once(timeout_sec=timeout)
        else:
            import rclpy
            rclpy.spin_once(self.node, timeout_sec=timeout)

    def spin_until(self, predicate, timeout: float, what: str = 'condition', report=None) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                extra = ('\n' + report()) if report else ''
                raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}{extra}')
            self.spin_once(0.01)

    def wait_connected(self, timeout: float = 30.0, report=None, platform: bool = True,
                       manipulator: bool = True) -> None:
        """Until our publishers matched the controllers' subscriptions and our subscriptions their outputs.

        (The controllers' mutual feedback link is not visible from here: a warm-up step that needs it,
        see :meth:`warm_up`, proves it.)
        """
        both = int(platform) + int(manipulator)
        want = [(self.pub_error, both), (self.pub_joints, both), (self.pub_estop, both),
                (self.pub_enc, int(platform))]
        outs = ([topics.ARM_JOINT_VELOCITY_CMD] if manipulator else []) + (
            [topics.BASE_WHEEL_TORQUE_CMD, topics.PLATFORM_MOTION, topics.PLATFORM_ERROR] if platform else [])
        subs = [s for s in self.node.subscriptions if s.topic_name in outs]

        def ok():
            return (all(p.get_subscription_count() >= c for p, c in want)
                    and all(s.get_publisher_count() >= 1 for s in subs))
        self.spin_until(ok, timeout, 'the controllers to connect', report)

    def warm_up(self, t0_ns: int, sensors: 'SensorSet', steps: int = 3, dt_ns: int = 10_000_000,
                timeout: float = 30.0, report=None) -> None:
        """Step until both controllers answer with real (not safe-stop) commands: the loop is closed.

        Use stamps above the real run's: the real run then starts with a restart of both nodes.
        """
        t = t0_ns
        good = 0
        deadline = time.monotonic() + timeout
        while good < steps:
            out = self.step(t, sensors, timeout=max(0.1, deadline - time.monotonic()), report=report)
            ok = (not out[topics.ARM_JOINT_VELOCITY_CMD].safe_stop
                  and not out[topics.BASE_WHEEL_TORQUE_CMD].safe_stop)
            good = good + 1 if ok else 0
            t += dt_ns
            if time.monotonic() > deadline:
                raise TimeoutError('warm-up: the controllers keep answering with safe_stop'
                                   + (('\n' + report()) if report else ''))

    # ------------------------------------------------------------------ publishing
    def publish(self, t_ns: int, s: SensorSet, skip: Iterable[str] = ()) -> None:
        """Publish the sensor set ``s`` stamped ``t_ns`` (except the topics in ``skip``)."""
        skip = set(skip)
        sec, nsec = divmod(t_ns, NS)
        if topics.TRACKING_ERROR not in skip:
            m = self._te
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            m.e1, m.e2, m.e3 = s.e
            m.valid = s.valid
            self.pub_error.publish(m)
        if topics.JOINT_STATES not in skip:
            m = self._js
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            m.position = list(s.theta)
            m.velocity = list(s.theta_rate)
            self.pub_joints.publish(m)
        if topics.WHEEL_ENCODERS not in skip:
            m = self._enc
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            m.right_ticks, m.left_ticks = int(s.ticks[0]), int(s.ticks[1])
            m.ticks_per_rev = s.ticks_per_rev
            m.right_speed, m.left_speed = s.wheel_speed
            m.valid = s.enc_valid
            self.pub_enc.publish(m)

    def estop(self, on: bool = True, latched: bool = False) -> None:
        """Publish /wmm/estop (``latched``: from the transient-local publisher, kept for late joiners)."""
        (self.pub_estop_latched if latched else self.pub_estop).publish(Bool(data=on))

    def cycle(self, t_ns: int, enable: bool, cycle_id: int = 1, v_r: float = 0.0075, phase: str = 'weld') -> None:
        """Publish a CycleCommand stamped ``t_ns`` (the controllers use it at the next stamp)."""
        m = CycleCommand(enable=enable, cycle_id=cycle_id, v_r=v_r, phase=phase)
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, NS)
        self.pub_cycle.publish(m)

    # ------------------------------------------------------------------ collecting
    def has(self, t_ns: int, outputs: Iterable[str] = COMMANDS) -> bool:
        return all(t_ns in self.by_stamp[o] for o in outputs)

    def wait(self, t_ns: int, outputs: Iterable[str] = COMMANDS, timeout: float = 10.0, report=None) -> dict:
        outputs = tuple(outputs)
        self.spin_until(lambda: self.has(t_ns, outputs), timeout,
                        f'outputs {outputs} stamped {t_ns / NS:.6f} s', report)
        return {o: self.by_stamp[o][t_ns] for o in outputs}

    def step(self, t_ns: int, s: SensorSet, outputs: Iterable[str] = COMMANDS, timeout: float = 10.0,
             report=None) -> dict:
        """Publish one sensor set and wait for the outputs stamped the same.

        The set is re-published every ``resend_s`` while unanswered, as the sim does: a set lost to
        discovery (a reader not yet matched to our writer) must not stall the test; the controllers
        compute a stamp once and ignore repeats.
        """
        outputs = tuple(outputs)
        deadline = time.monotonic() + timeout
        while True:
            self.publish(t_ns, s)
            try:
                return self.wait(t_ns, outputs, min(self.resend_s, max(0.0, deadline - time.monotonic())),
                                 report)
            except TimeoutError:
                if time.monotonic() >= deadline:
                    raise

    def latest_status(self, node_name: str):
        """The newest DiagnosticStatus of ``node_name`` received so far (or None)."""
        for arr in reversed(self.diagnostics):
            for st in arr.status:
                if st.name == node_name:
                    return st
        return None

    def wait_status(self, node_name: str, predicate, since: int = 0, timeout: float = 10.0, report=None):
        """Until a DiagnosticStatus of ``node_name`` satisfying ``predicate`` is among the diagnostics
        received from index ``since`` on (``len(probe.diagnostics)`` before the action)."""
        start = since
        found = []

        def ok():
            for arr in self.diagnostics[start:]:
                for st in arr.status:
                    if st.name == node_name and predicate(st):
                        found.append(st)
                        return True
            return False
        self.spin_until(ok, timeout, f'a diagnostic status of {node_name}', report)
        return found[0]
