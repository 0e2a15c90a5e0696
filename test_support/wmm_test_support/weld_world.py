"""A scripted world for the weld supervisor's graph tests (the supervisor's and the operator client's).

:class:`World` publishes every input of the supervisor at 50 Hz from a probe node (wall stamps): joint
states in the workspace, wheel encoders, both controllers' commands, the platform's motion following
the commanded v_R, the touch sensor in contact, a weld board (``board``) whose arc establishes when
commanded and reads back the command's setpoints; it records /wmm/cycle and /wmm/weld/command.
``ns`` puts the robot's topics under a namespace (``/robot1/wmm/...``; /diagnostics stays graph-wide, like ``topics.local``).
"""
import math

from wmm_control import topics

FAST = """schedules:
  fast:
    pre_flow_s: 0.1
    acquire_dwell_s: 0.1
    acceleration: 0.01
    crater_fill_s: 0.1
    post_flow_s: 0.1
    arc_establish_timeout_s: 2.0
"""
GOOD = (math.pi / 4, math.pi / 2, -math.pi / 4)


class World:
    """Publishes every input of the supervisor at 50 Hz (wall stamps) and records its outputs."""

    def __init__(self, probe, ns: str = ''):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool
        from wmm_msgs.msg import (CycleCommand, JointVelocityCommand, PlatformMotion, TouchSensorRaw,
                                  TrackingError, WeldCommand, WeldState, WheelEncoders, WheelTorqueCommand)
        n = probe.node
        self.ns = ns.rstrip('/')
        N = self.name
        self.node = n
        self.types = dict(PlatformMotion=PlatformMotion, JointState=JointState, TrackingError=TrackingError,
                          TouchSensorRaw=TouchSensorRaw, WheelEncoders=WheelEncoders, WeldState=WeldState,
                          JointVelocityCommand=JointVelocityCommand, WheelTorqueCommand=WheelTorqueCommand)
        q = topics.QOS_DEPTH
        P = n.create_publisher
        self.pubs = {
            topics.TRACKING_ERROR: P(TrackingError, N(topics.TRACKING_ERROR), q),
            topics.TOUCH_SENSOR_RAW: P(TouchSensorRaw, N(topics.TOUCH_SENSOR_RAW), q),
            topics.JOINT_STATES: P(JointState, N(topics.JOINT_STATES), q),
            topics.WHEEL_ENCODERS: P(WheelEncoders, N(topics.WHEEL_ENCODERS), q),
            topics.ARM_JOINT_VELOCITY_CMD: P(JointVelocityCommand, N(topics.ARM_JOINT_VELOCITY_CMD), q),
            topics.BASE_WHEEL_TORQUE_CMD: P(WheelTorqueCommand, N(topics.BASE_WHEEL_TORQUE_CMD), q),
            topics.PLATFORM_MOTION: P(PlatformMotion, N(topics.PLATFORM_MOTION), q),
            topics.WELD_STATE: P(WeldState, N(topics.WELD_STATE), q),
        }
        self.estop_pub = n.create_publisher(Bool, N(topics.ESTOP), q)
        self.board = False
        self.touch = True
        self.v_r = 0.0
        self.arc_cmd = False
        self.setpoints = (0.0, 0.0)   # the last WeldCommand's (current, voltage): the arc's read-back
        self.cycles = []
        self.welds = []
        # fault injection: the board's arc ignites (ignite), the joint states stream (joints), the roller
        # is on the wall (contact: False = the slider at its end stop, E_T invalid: lost mid-seam)
        self.ignite = True
        self.joints = True
        self.contact = True
        self.motion = True        # the platform's PlatformMotion stream (False: it stops)
        self.paused = False       # True: nothing is published (a sim that stopped stepping)
        self.stamps = []          # every tick's stamp [s], in order
        self.on_phase = {}        # phase -> callable, called once when /wmm/cycle first shows it
        n.create_subscription(CycleCommand, N(topics.CYCLE), self._on_cycle, q)
        n.create_subscription(WeldCommand, N(topics.WELD_COMMAND), self._on_weld, q)
        n.create_timer(0.02, self.tick)

    def name(self, topic: str) -> str:
        """``topic`` in the robot's namespace (the graph-wide names unchanged)."""
        local = topics.local(topic)
        return local if local.startswith('/') else f'{self.ns}/{local}'

    def _on_cycle(self, m):
        self.cycles.append(m)
        hook = self.on_phase.pop(m.phase, None)
        if hook is not None:
            hook()
        self.v_r = m.v_r if m.enable else 0.0

    def _on_weld(self, m):
        self.welds.append(m)
        self.arc_cmd = m.arc_on
        self.setpoints = (m.current_setpoint, m.voltage_setpoint)

    def estop(self, active):
        from std_msgs.msg import Bool
        self.estop_pub.publish(Bool(data=active))

    def tick(self):
        if self.paused:
            return
        T = self.types
        stamp = self.node.get_clock().now().to_msg()
        self.stamps.append(stamp.sec + stamp.nanosec * 1e-9)
        js = T['JointState'](name=list(topics.JOINT_NAMES), position=list(GOOD), velocity=[0.0] * 3)
        js.header.stamp = stamp
        if self.joints:
            self.pubs[topics.JOINT_STATES].publish(js)
        for topic, msg in ((topics.WHEEL_ENCODERS, T['WheelEncoders'](valid=True)),
                           (topics.ARM_JOINT_VELOCITY_CMD, T['JointVelocityCommand']()),
                           (topics.BASE_WHEEL_TORQUE_CMD, T['WheelTorqueCommand']())):
            msg.header.stamp = stamp
            self.pubs[topic].publish(msg)
        pm = T['PlatformMotion'](v=float(self.v_r), w=0.0, valid=True)
        pm.header.stamp = stamp
        if self.motion:
            self.pubs[topics.PLATFORM_MOTION].publish(pm)
        if self.board:
            est = self.arc_cmd and self.ignite
            ws = T['WeldState'](valid=True, board_fault=False, arc_on=self.arc_cmd, arc_established=est,
                                current=self.setpoints[0] if est else 0.0, voltage=self.setpoints[1] if est else 0.0)
            ws.header.stamp = stamp
            self.pubs[topics.WELD_STATE].publish(ws)
        raw = T['TouchSensorRaw'](angle_rotary_1=math.pi / 2, angle_rotary_2=0.0,
                                  displacement_linear=-0.01545 if self.contact else 0.5, in_range=self.contact)
        raw.header.stamp = stamp
        self.pubs[topics.TOUCH_SENSOR_RAW].publish(raw)
        if self.touch:
            te = T['TrackingError'](e1=0.0, e2=0.0001, e3=0.001, valid=self.contact)
            te.header.stamp = stamp
            self.pubs[topics.TRACKING_ERROR].publish(te)    # last: the supervisor steps on it
