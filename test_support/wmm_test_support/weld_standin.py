"""What the weld driver's arc interlock reads, played by the test: a supervisor and the controllers.

:class:`SupervisorStandIn` is a node named ``weld_supervisor`` (the driver's expected publisher) in
the test process that streams ``/wmm/cycle`` and ``/wmm/weld/command`` from a thread at ``rate_hz``,
each stamped with the ROS clock, the cycle before the command (as the supervisor publishes them); the
probe node streams both controllers' commands (``safe_stop`` flags) and the platform's motion beside
them. :meth:`want` sets gas and arc and starts the supervisor's streams (the phase follows: arc -> ``phase_with_arc``, gas only ->
``pre_flow``, neither -> ``idle``); :meth:`silence` stops the cycle and the command at once, as a
SIGKILL of the supervisor would (``controllers=True``: the controllers' streams too).
"""
from __future__ import annotations

import threading
import time

from wmm_control import topics


class SupervisorStandIn:
    def __init__(self, probe, ns: str = '', rate_hz: float = 100.0, name: str = topics.WELD_SUPERVISOR):
        from wmm_msgs.msg import CycleCommand, JointVelocityCommand, PlatformMotion, WeldCommand, WheelTorqueCommand
        import rclpy
        self.probe = probe
        self.node = rclpy.create_node(name, namespace=ns or '/', context=probe.node.context)
        q = topics.QOS_DEPTH
        rel = topics.local
        self._cycle_pub = self.node.create_publisher(CycleCommand, rel(topics.CYCLE), q)
        self._weld_pub = self.node.create_publisher(WeldCommand, rel(topics.WELD_COMMAND), q)
        pn = probe.node
        prefix = ns.rstrip('/')
        self._arm_pub = pn.create_publisher(JointVelocityCommand, prefix + topics.ARM_JOINT_VELOCITY_CMD, q)
        self._base_pub = pn.create_publisher(WheelTorqueCommand, prefix + topics.BASE_WHEEL_TORQUE_CMD, q)
        self._motion_pub = pn.create_publisher(PlatformMotion, prefix + topics.PLATFORM_MOTION, q)
        self._m = dict(cycle=CycleCommand(), weld=WeldCommand(), arm=JointVelocityCommand(),
                       base=WheelTorqueCommand(), motion=PlatformMotion())
        self.gas = self.arc = False
        self.phase_with_arc = 'travel'
        self.cycle_id = 1
        self.v = 0.0075                 # the platform's measured speed [m/s]
        self.motion_valid = True
        self.safe_stop = {'arm': False, 'platform': False}
        self.stamp_offset_s = 0.0       # < 0: stamps from the past (a replay)
        self.stamp_fn = None            # () -> builtin_interfaces/Time: stamps on another clock (a sim's t_k)
        self.post_flow_s = 0.0
        self.setpoints = (0.0, 0.0)     # (current, voltage) with every command (0: the power source's own)
        self.max_standstill_s = 0.0
        self.period = 1.0 / rate_hz
        self._talking = False           # the supervisor's streams start with the first want()
        self._controllers = True
        self.published = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='supervisor-stand-in', daemon=True)
        self._thread.start()

    @property
    def phase(self) -> str:
        return self.phase_with_arc if self.arc else 'pre_flow' if self.gas else 'idle'

    def want(self, gas: bool, arc: bool) -> None:
        with self._lock:
            self.gas, self.arc = gas, arc
            self._talking = True

    def silence(self, controllers: bool = False) -> None:
        """The supervisor's two streams stop (``controllers=True``: the controllers' too)."""
        with self._lock:
            self._talking = False
            self._controllers = not controllers

    def resume(self) -> None:
        with self._lock:
            self._talking = self._controllers = True

    def _run(self) -> None:
        nxt = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                self._publish()
            nxt += self.period
            delay = nxt - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                nxt = time.monotonic()

    def _publish(self) -> None:
        m = self._m
        from rclpy.duration import Duration
        if self.stamp_fn is not None:
            stamp = self.stamp_fn()
            if stamp is None:
                return
        else:
            stamp = (self.node.get_clock().now() + Duration(nanoseconds=int(self.stamp_offset_s * 1e9))).to_msg()
        if self._controllers:
            m['arm'].header.stamp = m['base'].header.stamp = m['motion'].header.stamp = stamp
            m['arm'].safe_stop, m['base'].safe_stop = self.safe_stop['arm'], self.safe_stop['platform']
            m['motion'].v, m['motion'].valid = self.v, self.motion_valid
            self._arm_pub.publish(m['arm'])
            self._base_pub.publish(m['base'])
            self._motion_pub.publish(m['motion'])
        if not self._talking:
            return
        c = m['cycle']
        c.header.stamp = stamp
        c.enable, c.cycle_id, c.phase = self.phase != 'idle', self.cycle_id, self.phase
        c.post_flow_s, c.max_standstill_s = self.post_flow_s, self.max_standstill_s
        w = m['weld']
        w.header.stamp = stamp
        w.gas_on, w.arc_on = self.gas, self.arc
        w.current_setpoint, w.voltage_setpoint = self.setpoints
        self._cycle_pub.publish(c)
        self._weld_pub.publish(w)
        self.published += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.node.destroy_node()
