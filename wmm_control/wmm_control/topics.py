"""The WMM topic contract: the one place where every topic name, type, publisher and rate is written.

Nodes, the simulation, the drivers, the recorder, the launch files, the tests and the README's topic
table all read this module (ROS-free: types are strings like ``wmm_msgs/msg/TrackingError``; use
:func:`message_class` to import one). Paper Fig. 8 maps onto it as::

    touch sensor --E_T--> manipulator controller --Theta'--> arm
         |                    ^        |
         |          v_P, w_P  |        | Theta' (feedback, Fig. 8)
         v                    |        v
    joint sensors --Theta--> platform controller --tau--> wheels
    wheel encoders ---------------^
"""
from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from typing import Optional, Tuple

# --- names (use these constants, never string literals, in code) ---------------------------------
TOUCH_SENSOR_RAW = '/wmm/touch_sensor/raw'
TRACKING_ERROR = '/wmm/tracking_error'
JOINT_STATES = '/wmm/joint_states'
WHEEL_ENCODERS = '/wmm/wheel_encoders'
ODOM = '/wmm/odom'
ARM_JOINT_VELOCITY_CMD = '/wmm/arm/joint_velocity_cmd'
BASE_WHEEL_TORQUE_CMD = '/wmm/base/wheel_torque_cmd'
PLATFORM_MOTION = '/wmm/platform/motion'
PLATFORM_ERROR = '/wmm/platform_error'
ESTOP = '/wmm/estop'
SHOP_ESTOP = '/shop/estop'
WELD_COMMAND = '/wmm/weld/command'
WELD_STATE = '/wmm/weld/state'
CYCLE = '/wmm/cycle'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
SIM_GROUND_TRUTH = '/wmm/sim/ground_truth'
SIM_TRUE_TRACKING_ERROR = '/wmm/sim/tracking_error'
SIM_MARKERS = '/wmm/sim/markers'
# the weld cycle (issue 13; shared design). Their TOPICS rows come with the supervisor's place in the
# launch graphs (the e2e test checks every row's publisher in the sim graph).
CYCLE = '/wmm/cycle'
WELD_COMMAND = '/wmm/weld/command'
WELD_STATE = '/wmm/weld/state'
WELD_ACTION = '/wmm/weld'
WELD_RECORD = '/wmm/weld/record'

# --- namespaces (several robots in one ROS domain, each under its own namespace) -----------------
# The names above are the names in the root namespace (a robot started without a namespace), as in the
# README. Nodes create their endpoints with local(name): relative for the robot's own topics, so a
# node started in namespace /NAME uses /NAME/wmm/...; absolute for the topics every robot shares.
# /clock is global on one simulated robot per domain; a namespaced simulation remaps it into the
# robot's namespace (sim_clock_remap), so two simulated robots can step their own clocks in one domain.
GLOBAL_TOPICS = frozenset({DIAGNOSTICS, CLOCK, SHOP_ESTOP})


def local(name: str) -> str:
    """The name a node of a robot's graph uses for topic ``name`` (see GLOBAL_TOPICS)."""
    return name if name in GLOBAL_TOPICS or not name.startswith('/') else name[1:]


_NS_PART = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def normalize_namespace(namespace: str) -> str:
    """'' for the root namespace, else '/a/b' (no trailing slash); ValueError for an invalid name."""
    ns = (namespace or '').strip()
    if ns in ('', '/'):
        return ''
    ns = '/' + ns.strip('/')
    for part in ns[1:].split('/'):
        if not _NS_PART.fullmatch(part):
            raise ValueError(f'invalid namespace {namespace!r}: each part must be [A-Za-z_][A-Za-z0-9_]*')
    return ns


def resolve(name: str, namespace: str = '') -> str:
    """The absolute name of topic ``name`` for the robot in ``namespace`` (what `ros2 topic list` shows)."""
    ns = normalize_namespace(namespace)
    return name if name in GLOBAL_TOPICS or not ns else ns + name


def diagnostic_name(node) -> str:
    """A node's name in /diagnostics statuses (shared by every robot): the node name in the root
    namespace (as the README shows), '<ns>/<node>' in a robot namespace."""
    ns = node.get_namespace()
    return node.get_name() if ns in ('', '/') else ns.strip('/') + '/' + node.get_name()


def sim_clock_remap(namespace: str) -> dict:
    """Remaps of a simulated robot's nodes: /clock into the robot's namespace when it has one."""
    ns = normalize_namespace(namespace)
    return {CLOCK: ns + CLOCK} if ns else {}


# node names (the executables are named the same)
MANIPULATOR_CONTROLLER = 'manipulator_controller'
PLATFORM_CONTROLLER = 'platform_controller'
SIM = 'wmm_sim'
TOUCH_SENSOR_DRIVER = 'touch_sensor_driver'
JOINT_SENSOR_DRIVER = 'joint_sensor_driver'
BASE_DRIVER = 'base_driver'
ARM_DRIVER = 'arm_driver'
WELD_DRIVER = 'weld_driver'
WELD_SUPERVISOR = 'weld_supervisor'
RECORDER = 'wmm_recorder'
# the nodes that drive the robot's boards (its outputs): a bag player refuses to play a command topic
# while one of them is in the graph
ROBOT_DRIVERS = (TOUCH_SENSOR_DRIVER, JOINT_SENSOR_DRIVER, BASE_DRIVER, ARM_DRIVER, WELD_DRIVER)

# services: each controller serves its own reset (node-private, like ~/set_parameters). One shared
# name served by both would let a fresh client (ros2 service call) reach whichever server it discovered
# first and leave the other latched; `ros2 run wmm_control estop_reset` calls them all. The service
# clears the e-stop latch AND any latched fault (doc/ARCHITECTURE.md, "Safety contract"); it refuses
# (success = false, reason in the message) while the e-stop is still pressed.
ESTOP_RESET = '~/estop_reset'
ESTOP_RESET_NODES = (MANIPULATOR_CONTROLLER, PLATFORM_CONTROLLER)


def estop_reset_service(node_name: str, namespace: str = '') -> str:
    """The absolute name of ``node_name``'s e-stop reset service (std_srvs/srv/Trigger)."""
    return normalize_namespace(namespace) + '/' + node_name.strip('/') + ESTOP_RESET[1:]


# joint names in sensor_msgs/JointState, in this order (th1, th2, th3)
JOINT_NAMES = ('joint_1', 'joint_2', 'joint_3')

# frames
WORLD_FRAME = 'world'
PLATFORM_FRAME = 'base_link'
TORCH_FRAME = 'torch'

# QoS depth for every data topic: reliable, keep-last, volatile (what ros2 bag records as 'offered').
QOS_DEPTH = 10
# /wmm/estop is also read with a reliable, transient-local, keep-last-1 subscription (besides the
# volatile one every publisher matches): a controller started after the press gets the latched state
# from a transient-local publisher (the recommended e-stop source QoS).
ESTOP_LATCHED_DEPTH = 1
# /wmm/weld/record is latched (reliable, transient local, keep last 1): a late joiner gets the last record
WELD_RECORD_DEPTH = 1


@dataclass(frozen=True)
class Topic:
    """One row of the topic contract (and of the README's topic table).

    ``subscribers`` names the nodes of our graphs that subscribe (checked against the live graph by
    wmm_sim's end-to-end test); the recorder subscribes to every topic and is not listed. A rate
    "while subscribed" means the publisher skips the topic while it has no subscriber
    (nodes/listeners.py: each publish costs the lockstep tens of microseconds).

    ``command``: a message on it reaches an output of the robot (motors, arc and gas, the e-stop latch,
    the weld cycle's gating, the motion the arm controller obeys): the bag player leaves it out unless
    asked for, and never plays it while a driver of the robot is in the graph."""

    name: str
    type: str
    publisher: str
    subscribers: Tuple[str, ...]
    rate: str
    units: str
    description: str
    sim_only: bool = False
    command: bool = False


_SENSOR_PUB = 'touch_sensor_driver (robot) / wmm_sim (sim)'
TOPICS: Tuple[Topic, ...] = (
    Topic(TOUCH_SENSOR_RAW, 'wmm_msgs/msg/TouchSensorRaw', _SENSOR_PUB, ('diagnostic tools',),
          'sensor rate (sim: control rate, while subscribed)', 'ADC counts; rad, m',
          'Potentiometer readings of the touch sensor (Fig. 6/7) and their calibrated values'),
    Topic(TRACKING_ERROR, 'wmm_msgs/msg/TrackingError', _SENSOR_PUB,
          (MANIPULATOR_CONTROLLER, PLATFORM_CONTROLLER), 'sensor rate (sim: control rate)', 'm, m, rad',
          'E_T = [e1, e2, e3] from the potentiometers by Eq. 48'),
    Topic(JOINT_STATES, 'sensor_msgs/msg/JointState', 'joint_sensor_driver (robot) / wmm_sim (sim)',
          (MANIPULATOR_CONTROLLER, PLATFORM_CONTROLLER), 'sensor rate (sim: control rate)', 'rad, rad/s',
          'Arm joint angles th1..th3 (cumulative, Eq. 16) and estimated rates; all NaN: a sample marked '
          'invalid by its driver (board fault, wmm_control.validity)'),
    Topic(WHEEL_ENCODERS, 'wmm_msgs/msg/WheelEncoders', 'base_driver (robot) / wmm_sim (sim)',
          (PLATFORM_CONTROLLER,), 'sensor rate (sim: control rate)', 'counts, rad/s',
          'Accumulated wheel encoder counts and wheel speeds w_rw, w_lw; valid = false: a base board fault '
          '(ticks held, speeds NaN)'),
    Topic(ODOM, 'nav_msgs/msg/Odometry', 'base_driver (robot) / wmm_sim (sim)', ('operator tools (RViz)',),
          'sensor rate (sim: control rate, while subscribed)', 'm, rad, m/s, rad/s',
          'Platform pose (X_P, Y_P, Phi_P) and twist (v_P, w_P) integrated from the encoders (Eq. 2-7)'),
    Topic(ARM_JOINT_VELOCITY_CMD, 'wmm_msgs/msg/JointVelocityCommand', MANIPULATOR_CONTROLLER,
          ('arm_driver (robot) / wmm_sim (sim)', PLATFORM_CONTROLLER, WELD_SUPERVISOR, f'{WELD_DRIVER} (robot)'),
          'control rate', 'rad/s',
          'u_mp = Theta\' (Eq. 26); also the joint-rate feedback into the platform controller (Fig. 8)', command=True),
    Topic(BASE_WHEEL_TORQUE_CMD, 'wmm_msgs/msg/WheelTorqueCommand', PLATFORM_CONTROLLER,
          ('base_driver (robot) / wmm_sim (sim)', WELD_SUPERVISOR, f'{WELD_DRIVER} (robot)'), 'control rate', 'N m',
          'Wheel torques tau = [tau_rw, tau_lw] (Eq. 13 with the sliding-mode u_mb of Eq. 39/46)', command=True),
    Topic(PLATFORM_MOTION, 'wmm_msgs/msg/PlatformMotion', PLATFORM_CONTROLLER,
          (MANIPULATOR_CONTROLLER, WELD_SUPERVISOR, f'{WELD_DRIVER} (robot) / {SIM} (sim): the arc interlock'),
          'control rate', 'm/s, rad/s',
          'Platform motion estimate v_P, w_P with valid (fresh encoders) and safe_stop (platform fault): '
          'feedback into the manipulator controller, which stops while it is invalid or safe_stop', command=True),
    Topic(PLATFORM_ERROR, 'wmm_msgs/msg/PlatformError', PLATFORM_CONTROLLER, (SIM + ' (series)',),
          'control rate, while subscribed',
          'm, rad, m/s, rad/s', 'E_mb = [e4, e5, e6] (Eq. 32), rates, sliding surfaces s1, s2, psi'),
    Topic(ESTOP, 'std_msgs/msg/Bool', 'operator / safety PLC', (MANIPULATOR_CONTROLLER, PLATFORM_CONTROLLER, f'{ARM_DRIVER}, {BASE_DRIVER}, {WELD_DRIVER} (robot) / {SIM} (sim)'),
          'on event (heartbeat: periodic)', '-',
          'true latches zero commands until reset: ros2 run wmm_control estop_reset (calls each '
          'controller\'s ~/estop_reset service; refused while pressed). Publish transient-local so '
          'late joiners get the state; require_estop_heartbeat: silence = pressed; the motor drivers zero their '
          'boards while it is true, the weld driver (sim: the sim) drops arc and gas', command=True),
    Topic(SHOP_ESTOP, 'std_msgs/msg/Bool', 'shop safety PLC / operator station',
          (MANIPULATOR_CONTROLLER, PLATFORM_CONTROLLER, f'{WELD_DRIVER} (robot) / {SIM} (sim)'), 'on event', '-',
          'shop-wide e-stop (global: every robot of the domain, whatever its namespace); true latches like '
          'the robot\'s own e-stop', command=True),
    Topic(WELD_COMMAND, 'wmm_msgs/msg/WeldCommand', WELD_SUPERVISOR, (f'{WELD_DRIVER} (robot) / {SIM} (sim)',),
          'a stream, >= 10 Hz (control rate)', '-',
          'Gas valve and arc contactor wanted; taken only from the weld supervisor of the namespace, freshly '
          'stamped; the weld driver drops the arc when the cycle, the controllers or the platform say the robot '
          'stopped (arc interlock), both on e-stop, and keeps them off until a command with arc_on = false '
          're-arms it', command=True),
    Topic(WELD_STATE, 'wmm_msgs/msg/WeldState', f'{WELD_DRIVER} (robot) / {SIM} (sim)', (WELD_SUPERVISOR,),
          'board rate, 100 Hz (sim: control rate, while subscribed)', 'A, V',
          'The power source as the weld board reads it: relays, arc established, gas flow, current, voltage, '
          'board fault / watchdog, whether the driver holds the outputs off and why'),
    Topic(WELD_RECORD, 'wmm_msgs/msg/WeldRecordInfo', WELD_SUPERVISOR, ('operator tools (ros2 topic echo)',),
          'latched (transient local, depth 1): when a cycle opens its record and when it ends', 'kJ/mm, m/s',
          "The weld cycle's quality record (wmm_control.weld_record): file name and path in the supervisor's "
          'records_dir, verdict PASS / FLAGGED / INCOMPLETE, mean heat input, stretches flagged, the procedure'),
    Topic(CYCLE, 'wmm_msgs/msg/CycleCommand', WELD_SUPERVISOR, (MANIPULATOR_CONTROLLER, PLATFORM_CONTROLLER,
                                                                f'{WELD_DRIVER} (robot) / {SIM} (sim)'),
          'control rate', 'm/s', 'Weld-cycle gating: enable, cycle_id (a new one re-arms a latched '
          'controller), ramped v_r; read only with require_cycle = true. checks: idle, \'\' when a goal '
          'would be accepted, else the failing check (the lockstep sim holds sim time for a goal from there)',
          command=True),
    Topic(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', 'every node', ('operator tools (rqt_robot_monitor)',), '1 Hz and on change',
          '-', 'OK/WARN/ERROR per node with the reason'),
    Topic(CLOCK, 'rosgraph_msgs/msg/Clock', SIM, ('every node (use_sim_time)',), 'every control step',
          's', 'Simulation time (lockstep: advances only after the controllers answered)', sim_only=True),
    Topic(SIM_GROUND_TRUTH, 'nav_msgs/msg/Odometry', SIM, ('operator tools (RViz)',), 'control rate, while subscribed', 'm, rad',
          'True platform pose and twist (simulation only; controllers never read it)', sim_only=True),
    Topic(SIM_TRUE_TRACKING_ERROR, 'wmm_msgs/msg/TrackingError', SIM, ('operator tools',), 'control rate, while subscribed',
          'm, m, rad', 'True E_T from the poses by Eq. 18 (simulation only)', sim_only=True),
    Topic(SIM_MARKERS, 'visualization_msgs/msg/MarkerArray', SIM, ('operator tools (RViz)',), '2 Hz, while subscribed', 'm',
          'Seam, reference point R, platform and torch markers for RViz', sim_only=True),
)

TOPIC_BY_NAME = {t.name: t for t in TOPICS}
COMMAND_TOPICS = tuple(t.name for t in TOPICS if t.command)


def spec_topic(name: str) -> Optional[Topic]:
    """The row of the contract that topic ``name`` is: its own name, or a robot topic (or a simulated
    robot's /clock, :func:`sim_clock_remap`) under a robot namespace; None for a topic the contract does
    not know. A relative name is taken as absolute (it resolves under the node's namespace)."""
    name = name if name.startswith('/') else '/' + name
    if name in TOPIC_BY_NAME:
        return TOPIC_BY_NAME[name]
    for t in TOPICS:
        if (t.name in GLOBAL_TOPICS and t.name != CLOCK) or not name.endswith(t.name):
            continue
        ns = name[:-len(t.name)]
        try:
            if ns and normalize_namespace(ns) == ns:
                return t
        except ValueError:
            pass
    return None


def is_command_topic(name: str) -> bool:
    """Whether topic ``name`` (in any robot namespace) is a command topic of the contract."""
    t = spec_topic(name)
    return t is not None and t.command


def message_class(type_name: str):
    """Import the message class for ``pkg/msg/Name`` (needs the ROS message packages)."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def topic_table_markdown() -> str:
    """The README's topic table, generated from :data:`TOPICS` (a test keeps the README in sync)."""
    rows = ['| topic | scope | command | type | publisher | subscribers | rate | units | what |',
            '|---|---|---|---|---|---|---|---|---|']
    for t in TOPICS:
        subs = ', '.join(t.subscribers)
        scope = ('global (sim with a namespace: /NAME/clock)' if t.name == CLOCK
                 else 'global' if t.name in GLOBAL_TOPICS else 'robot')
        command = 'yes' if t.command else '-'
        rows.append(f'| `{t.name}` | {scope} | {command} | `{t.type}` | {t.publisher} | {subs} | {t.rate} | '
                    f'{t.units} | {t.description} |')
    return '\n'.join(rows)

