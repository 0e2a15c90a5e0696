"""sim node (executable ``sim``, node name ``wmm_sim``): the robot's hardware, simulated, on the topic contract.

Thin ROS glue over :class:`wmm_sim.sim_core.SimCore` (plant, sensors, the drivers' conversions). It
publishes only what the hardware would produce (``TOUCH_SENSOR_RAW``, ``TRACKING_ERROR``,
``JOINT_STATES``, ``WHEEL_ENCODERS``, ``ODOM``: the same values the drivers publish from the same board
readings), plus simulation-only ground truth (``SIM_GROUND_TRUTH``, ``SIM_TRUE_TRACKING_ERROR``,
``SIM_MARKERS`` at 2 Hz sim time), ``CLOCK`` and ``DIAGNOSTICS``; it subscribes to the two commands
``ARM_JOINT_VELOCITY_CMD`` and ``BASE_WHEEL_TORQUE_CMD``.

The welding power source (not HIL): ``WELD_COMMAND`` and ``ESTOP`` drive
:class:`wmm_sim.sim_core.WeldIO` (the weld driver's gate and conversions around the power-source
model of ``wmm_sim.power_source``), and ``WELD_STATE`` is published stamped t_k while subscribed. Both
are outside the lockstep step: their callbacks run on the executor between steps, the step waits for
neither, and a step with no weld-state subscriber builds nothing. Fault injection at run time:
parameter ``weld_inject`` = ``'no_ignition[:count]'`` | ``'arc_drop[:after_s]'``, or at a distance along
the weld ``'arc_drop@M'`` (given at start too: armed before the weld). With ``hil`` the
weld board is emulated by the ``board_emulators`` node and the real ``weld_driver`` does all this.

Modes (parameter ``mode``):
- ``lockstep`` (default; doc/ARCHITECTURE.md "Lockstep protocol"): publish /clock = t_k and the sensor
  set stamped t_k, wait for BOTH commands stamped t_k, integrate one control period, repeat. Event
  driven (the next step is published from the callback of the command that completes the set), so it
  runs as fast as the graph answers; it never skips a step (a wall-clock stall is reported on
  /diagnostics). Before t_0 it waits until the expected subscribers/publishers are matched
  (``expect_subscribers``/``expect_publishers``, 'topic=count'), so no message of the run is lost;
  a set that got no answer within ``resend_after_s`` is re-published once (the controllers compute a
  stamp once and ignore the repeat), so a set lost to discovery at start does not hang the run.
- ``realtime``: a steady-clock timer at the control rate; each tick integrates with the latest
  commands (zero-order hold; zero before the first) and publishes the next step; late ticks are
  caught up and counted as missed periods. Controllers run with ``trigger: timer``.
- ``hil: true``: the sim embeds the board emulators (``wmm_sim.emulators``, ptys under ``hil_dir``),
  feeds them the plant's state each period and applies what their servos/motors apply; the four
  drivers publish the sensor topics. Always real time.

At the end of the weld (t_N = duration) it publishes a final diagnostic, writes the series
(``series_path``, .npz with the ``wmm_sim.series`` signals) and the run statistics (``stats_path``,
JSON: steps, wall time, real-time factor, stalls, command latencies) and exits with code 0
(``exit_on_done: false`` keeps it up, idle). Exit code 2: a bad parameter; 1: the plant failed;
0 also on SIGINT/SIGTERM before the end, after writing what was simulated (a clean shutdown).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray
from std_msgs.msg import Bool
from wmm_msgs.msg import (CycleCommand, JointVelocityCommand, PlatformError, PlatformMotion, TouchSensorRaw, TrackingError, WeldCommand,
                          WeldState, WheelEncoders, WheelTorqueCommand)

from wmm_control import topics
from wmm_control.exit_deadline import teardown_deadline
from wmm_control.nodes.common import build_node, init_ros, running, shutdown_executor, shutdown_in_progress
from wmm_control.nodes.estop_inputs import EstopInputs
from wmm_control.nodes.direct_wait import DirectWait
from wmm_control.nodes.listeners import listened
from wmm_control.weld_cycle import PHASES
from wmm_sim.series import CYCLE_BOOL, CYCLE_SIGNALS
from wmm_drivers.arc_interlock import InterlockConfig
from wmm_sim.sim_core import NS, Command, SimCore, WeldIO, command_from_messages, save_series

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
MODES = ('lockstep', 'realtime')
EXECUTORS = ('events', 'single')
# 'events' is faster in lockstep (bench_graph) but rclpy 7.1.6's EventsExecutor occasionally stops
# delivering callbacks: the sim must never hang, so the default is the single-threaded one
DEFAULT_EXECUTOR = 'single'
# while running: how often (wall) the executor runs the timers and services between the direct waits of pump()
SPIN_EVERY_S = 0.02
MAX_CATCH_UP = 50          # real time: at most this many periods integrated in one late tick
STAYS_UP_STEPS = 2 ** 62     # the step count of a sim that stays up (no end: it steps until stopped)
HOLD_STEP = 1              # weld_cycle lockstep: hold from here (and once the supervisor's checks pass) until a goal executes

# what the standard sim graph has on the other side (wmm_sim.graph passes the exact counts)
DEFAULT_EXPECT_SUBSCRIBERS = (f'{topics.TRACKING_ERROR}=2', f'{topics.JOINT_STATES}=2',
                              f'{topics.WHEEL_ENCODERS}=1')
DEFAULT_EXPECT_PUBLISHERS = (f'{topics.ARM_JOINT_VELOCITY_CMD}=1', f'{topics.BASE_WHEEL_TORQUE_CMD}=1')


# the sim's weld board looks up who publishes its commands at most this often (wall) [s]
WELD_AUTHORITY_EVERY_S = 0.1

class ConfigError(Exception):
    """A parameter given at start is unusable (main prints it as one sentence, exit code 2)."""


def parse_expectations(items: Sequence[str], what: str) -> Dict[str, int]:
    """['/wmm/tracking_error=2', ...] -> {topic: count}; ConfigError naming a malformed item."""
    out: Dict[str, int] = {}
    for item in items:
        item = item.strip()
        if not item:
            continue
        topic, sep, count = item.rpartition('=')
        try:
            n = int(count)
        except ValueError:
            n = -1
        if not sep or not topic.startswith('/') or n < 0:
            raise ConfigError(f"{what} item {item!r} must be '/topic=count' (count >= 0)")
        out[topic] = n
    return out


def to_time(t_ns: int) -> Time:
    return Time(sec=t_ns // NS, nanosec=t_ns % NS)


def _percentiles(xs: List[float]) -> Dict[str, Optional[float]]:
    if not xs:
        return {'n': 0, 'p50_ms': None, 'p99_ms': None, 'max_ms': None}
    s = sorted(xs)
    pick = lambda q: s[min(len(s) - 1, int(round(q * (len(s) - 1))))] * 1e3  # noqa: E731
    return {'n': len(s), 'p50_ms': pick(0.5), 'p99_ms': pick(0.99), 'max_ms': s[-1] * 1e3}


class SimNode(Node):
    """The simulated WMM hardware (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(topics.SIM, **kwargs)
        self._declare()
        p = lambda name: self.get_parameter(name).value  # noqa: E731
        from wmm_sim.scenario import Scenario
        try:
            self.scenario = Scenario(seam=p('seam'), duration_s=float(p('duration_s')), profile=p('profile'),
                                     ic=p('ic'), control_rate_hz=float(p('control_rate_hz')),
                                     sensors=p('sensors'), disturbance=p('disturbance'), seed=int(p('seed')),
                                     physics_rate_hz=float(p('physics_rate_hz')))
        except ValueError as exc:
            raise ConfigError(f'bad scenario parameter: {exc}') from None
        self.mode = p('mode')
        if self.mode not in MODES:
            raise ConfigError(f'mode = {self.mode!r} is not valid; valid values: {", ".join(MODES)}')
        self.hil = bool(p('hil'))
        if self.hil:
            self.mode = 'realtime'     # the boards stream on their own clock: no lockstep through serial
        self.expect_subs = parse_expectations(p('expect_subscribers'), 'expect_subscribers')
        self.expect_pubs = parse_expectations(p('expect_publishers'), 'expect_publishers')
        self.series_path = p('series_path')
        self.stats_path = p('stats_path')
        self.exit_on_done = bool(p('exit_on_done'))
        self.stall_warn_s = float(p('stall_warn_s'))
        self.resend_after_s = float(p('resend_after_s'))
        self.resends = 0
        self.startup_settle_s = float(p('startup_settle_s'))
        self.core = SimCore(self.scenario, record=bool(self.series_path))
        self.weld_cycle = bool(p('weld_cycle'))
        # a robot that stays up (exit_on_done false, the weld supervisor gating the run): weld after weld,
        # standing still in between, until it is stopped; duration_s then bounds no run
        self.stays_up = self.weld_cycle and not self.exit_on_done
        if self.stays_up:
            self.core.n_steps = STAYS_UP_STEPS
        # lockstep with the supervisor: its answers are part of the step, and the weld board runs on sim time
        self.weld_in_step = self.weld_cycle and self.mode == 'lockstep' and not self.hil
        self._cycle_rows: Dict[str, List[float]] = {k: [] for k in CYCLE_SIGNALS}
        self._weld_cmd: Optional[WeldCommand] = None
        self._cycle_cmd: Optional[CycleCommand] = None
        self._goal_running = False     # a Weld goal is executing (the action's status)
        self._held: Optional[Command] = None   # lockstep: t_1's answers, held until a goal executes
        self._held_since: Optional[float] = None  # steady time the hold began
        self.held_wall_s = 0.0                 # wall time spent holding for a goal (in wall_time_s, not a stall)
        self._cycle_over = False
        self._cycle_seen = False
        self._cycle_now: Optional[CycleCommand] = None     # the cycle's state at t_k (series)
        self._weld_state_now: Optional[WeldState] = None   # hil: the emulated weld board's last state
        rate = self.scenario.control_rate_hz
        self.marker_every = max(1, int(round(rate / float(p('marker_rate_hz')))))
        self.done_future = Future()
        self.exit_code = 0
        self.boards = self._start_boards(p('hil_dir')) if self.hil else None

        q = topics.QOS_DEPTH
        def pub(cls, topic, depth):   # robot topics follow the node's namespace (topics.local)
            return self.create_publisher(cls, topics.local(topic), depth)
        self._clock_pub = pub(ClockMsg, topics.CLOCK, q)
        self._raw_pub = pub(TouchSensorRaw, topics.TOUCH_SENSOR_RAW, q)
        self._err_pub = pub(TrackingError, topics.TRACKING_ERROR, q)
        self._js_pub = pub(JointState, topics.JOINT_STATES, q)
        self._enc_pub = pub(WheelEncoders, topics.WHEEL_ENCODERS, q)
        self._odom_pub = pub(Odometry, topics.ODOM, q)
        self._truth_pub = pub(Odometry, topics.SIM_GROUND_TRUTH, q)
        self._true_err_pub = pub(TrackingError, topics.SIM_TRUE_TRACKING_ERROR, q)
        self._marker_pub = pub(MarkerArray, topics.SIM_MARKERS, q)
        self._diag_pub = pub(DiagnosticArray, topics.DIAGNOSTICS, q)
        self._publishers_all = [self._clock_pub, self._raw_pub, self._err_pub, self._js_pub, self._enc_pub,
                                self._odom_pub, self._truth_pub, self._true_err_pub, self._marker_pub,
                                self._diag_pub]
        def sub(cls, topic, callback, depth):
            return self.create_subscription(cls, topics.local(topic), callback, depth)
        self._step_subs = [sub(JointVelocityCommand, topics.ARM_JOINT_VELOCITY_CMD, self._on_arm, q),
                           sub(WheelTorqueCommand, topics.BASE_WHEEL_TORQUE_CMD, self._on_base, q)]
        # controller internals for the series only (never gate the lockstep)
        if self.series_path:
            self._step_subs.append(sub(PlatformError, topics.PLATFORM_ERROR, self._on_platform_error, 100))
        if self.series_path or not self.hil:    # the series, and the weld board's arc interlock
            self._step_subs.append(sub(PlatformMotion, topics.PLATFORM_MOTION, self._on_platform_motion, 100))
        self._step_wait = None
        # the weld board (not part of the lockstep step: executor callbacks, published while subscribed)
        self.weld: Optional[WeldIO] = None
        self._weld_pub = None
        self.board_faults = None        # weld-board faults along the seam (wmm_sim.board_faults)
        faults = [f.strip() for f in p('board_faults').split(',') if f.strip()]
        if faults and self.hil:
            raise ConfigError('board_faults: the weld board of --hil is the board_emulators node\'s '
                             '(inject its faults there); board_faults place them along the seam in the sim')
        if not self.hil:
            self.weld = WeldIO(interlock=InterlockConfig(command_timeout_s=float(p('weld_command_timeout_s')),
                                                         stream_timeout_s=float(p('arc_stream_timeout_s'))))
            self._weld_pubs_checked = -math.inf      # wall time of the last look at who commands the arc
            self._motion_now = None                  # lockstep: the latest PlatformMotion (v, valid, safe_stop)
            self._weld_fault_topics = set()
            if faults:
                from wmm_sim.board_faults import FaultSchedule
                try:
                    self.board_faults = FaultSchedule.from_texts(faults)
                except ValueError as exc:
                    raise ConfigError(str(exc)) from None
            self._weld_pub = pub(WeldState, topics.WELD_STATE, q)
            self._publishers_all.append(self._weld_pub)
            # in the loop's own wait set in every mode: the executor turn between pumps runs one callback
            # per SPIN_EVERY_S, so 100 Hz streams left to it fell behind and lost messages (keep-last):
            # in real time the weld board's commands went stale and the cycle's 'done' was missed
            self._step_subs.append(sub(WeldCommand, topics.WELD_COMMAND, self._on_weld_command, q))
            self._step_subs.append(sub(CycleCommand, topics.CYCLE, self._on_cycle, q))   # + the arc interlock
            self._estops = EstopInputs(self, self._on_estop)     # the robot's and the shop's: either
            # in the loop's wait set too: the arc drops at the press, not at the next executor turn
            self._step_subs += self._estops.subscriptions
            self._m_weld = WeldState()
        if self.weld_cycle and self.hil:
            self._step_subs.append(sub(CycleCommand, topics.CYCLE, self._on_cycle, q))
        if self.weld_cycle:
            from action_msgs.msg import GoalStatusArray
            from rclpy.qos import qos_profile_action_status_default
            self.create_subscription(GoalStatusArray, topics.local(topics.WELD_ACTION) + '/_action/status',
                                     self._on_goal_status, qos_profile_action_status_default)
            # lockstep: the supervisor answers every step (waited on directly); real time: the cycle's
            # state per step for the series and the end of the run (one 'done' message)
            if self.hil:               # the weld board is the emulator's: its state, as the weld driver reads it
                self._step_subs.append(sub(WeldState, topics.WELD_STATE,
                                           lambda m: setattr(self, '_weld_state_now', m), q))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        first = self.get_parameter('weld_inject')      # a fault given at start (e.g. 'arc_drop@0.15')
        if first.value:
            res = self._on_set_parameters([first])
            if not res.successful:
                raise ConfigError(f'weld_inject: {res.reason}')
        self._init_messages()

        # run state
        self.started = False
        self.finished = False
        self._arm: Optional[JointVelocityCommand] = None
        self._base: Optional[WheelTorqueCommand] = None
        self._wait_t: Optional[int] = None
        self._resent = False
        self._published_wall = 0.0
        self._wait_since = time.monotonic()
        self._stalled = False
        self.stalls = 0
        self.ignored_commands = 0
        self.missed_periods = 0
        self._round_trips: List[float] = []     # lockstep: sensor set published -> both commands in
        self._latencies: List[float] = []       # every command: last sensor publication -> arrival
        self._t_start_wall: Optional[float] = None
        self._t_end_wall: Optional[float] = None
        self._level, self._message = WARN, 'waiting for the graph'
        self._fatal = ''
        self._last_sample = None
        self._late_timer = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._steady = steady
        self._settle_since: Optional[float] = None
        self._last_wait_log = time.monotonic()
        self._start_timer = self.create_timer(0.02, self._try_start, clock=steady)
        self.create_timer(0.2, self._supervise, clock=steady)
        self._diag_ticks = 0
        steps = 'weld after weld until stopped' if self.stays_up else f'{self.core.n_steps} steps'
        self.get_logger().info(f'{self.mode} simulation of {self.scenario.name}, {steps}; '
                               f'waiting for subscribers {self.expect_subs} and publishers {self.expect_pubs}')

    # ------------------------------------------------------------------ parameters
    def _declare(self) -> None:
        from wmm_control.params import PROFILES
        from wmm_sim.plant import DISTURBANCE_KINDS
        from wmm_sim.scenario import CONTROL_RATE_RANGE, DURATION_RANGE, INITIAL_CONDITIONS
        from wmm_sim.seams import SEAMS
        from wmm_sim.sensors import SENSOR_MODES

        def d(name, default, text, rng=None, read_only=True):
            desc = ParameterDescriptor(description=text, read_only=read_only)
            if rng is not None and isinstance(default, float):
                desc.floating_point_range = [FloatingPointRange(from_value=rng[0], to_value=rng[1])]
            elif rng is not None and isinstance(default, int) and not isinstance(default, bool):
                desc.integer_range = [IntegerRange(from_value=rng[0], to_value=rng[1], step=1)]
            try:
                self.declare_parameter(name, default, desc)
            except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
                raise ConfigError(f'parameter {name}: {exc}') from None

        choices = lambda xs: ' | '.join(sorted(xs))  # noqa: E731
        d('seam', 'straight_arc_1m', 'seam (path library wmm_sim.seams): ' + choices(SEAMS))
        d('duration_s', 60.0, 'weld duration [s]', DURATION_RANGE)
        d('profile', 'production', 'robot/controller profile: ' + choices(PROFILES))
        d('ic', 'table2', 'initial condition: ' + choices(INITIAL_CONDITIONS))
        d('control_rate_hz', 100.0, 'control period = 1 / rate; sensors are published at this rate [Hz]',
          CONTROL_RATE_RANGE)
        d('physics_rate_hz', 1000.0, 'RK4 physics rate (a multiple of control_rate_hz) [Hz]', (1000.0, 20000.0))
        d('sensors', 'quantised', 'sensor model: ' + choices(SENSOR_MODES))
        d('disturbance', 'none', 'platform disturbance: ' + choices(DISTURBANCE_KINDS))
        d('seed', 0, 'seed of sensor noise and random disturbances', (0, 2 ** 31 - 1))
        d('mode', 'lockstep', 'lockstep (wait for both commands each step) | realtime (wall-clock pacing)')
        d('hil', False, 'drive emulated boards on ptys (wmm_sim.emulators) for the drivers instead of '
          'publishing the sensor topics; implies realtime')
        d('hil_dir', '/tmp/wmm-hil', 'directory of the emulated boards\' pty symlinks (touch, arm_joints, '
          'arm_motors, base)')
        d('expect_subscribers', list(DEFAULT_EXPECT_SUBSCRIBERS),
          "wait before t_0 until each 'topic=count' has that many subscribers")
        d('expect_publishers', list(DEFAULT_EXPECT_PUBLISHERS),
          "wait before t_0 until each 'topic=count' has that many publishers")
        d('startup_settle_s', 0.3, 'wall time to wait after the graph matched, before t_0 [s]', (0.0, 10.0))
        d('resend_after_s', 1.0, 'lockstep: re-publish the sensor set of t_k once after this wall time without '
          'both commands (a set lost to discovery at start; controllers ignore a repeat they computed) [s]',
          (0.05, 600.0))
        d('stall_warn_s', 2.0, 'lockstep: waiting this long for a command is reported as a stall [s]',
          (0.05, 600.0))
        d('marker_rate_hz', 2.0, 'rate of /wmm/sim/markers in sim time [Hz]', (0.1, 50.0))
        d('series_path', '', "write the run's series (.npz) here at the end ('' = do not record)")
        d('stats_path', '', "write the run statistics (JSON) here at the end ('' = none)")
        d('exit_on_done', True, 'exit (code 0) when the weld duration is reached (weld_cycle: when the cycle is '
          'done); false: stay up (weld_cycle: stepping on, standing still between welds, for weld after weld)')
        d('weld_command_timeout_s', 0.5, 'no /wmm/weld/command for this long (wall) -> arc and gas off, as the '
          "weld driver's command_timeout_s [s]", (0.02, 10.0))
        d('arc_stream_timeout_s', InterlockConfig.stream_timeout_s, "the weld board's arc interlock: no weld command, "
          "cycle or platform motion for this long while the arc burns drops it, as the weld driver's "
          'stream_timeout_s (sim time in lockstep, wall time in real time) [s]', (0.002, 1.0))
        d('weld_cycle', False, 'the weld supervisor is in the graph: lockstep steps also wait for its WeldCommand '
          'and CycleCommand stamped t_k (the weld board is then in the step, on sim time), the run holds at '
          't_1 until a Weld goal executes, and it ends when the cycle is done (or at duration_s)')
        d('board_faults', '', "weld-board faults along the seam (wmm_sim.board_faults), comma-separated: "
          "'voltage_drift@START_M:LENGTH_M[:VOLTS]', 'arc_loss@M' (m from where the arc was first established)")
        d('weld_inject', '', "power-source fault now: 'no_ignition[:count]' (the next strikes fail) | "
          "'arc_drop[:after_s]' (the burning arc goes out, or the next one after_s after ignition); at a "
          "distance: 'arc_drop@M' | 'no_ignition@M' (once the weld is M m along the seam from its first arc)",
          read_only=False)

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult
        from wmm_sim.power_source import parse_fault, parse_fault_at
        for prm in params:
            if prm.name == 'weld_inject' and prm.value:
                if self.weld is None:
                    return SetParametersResult(successful=False, reason='hil: inject weld faults into the '
                                               "board_emulators node ('weld:no_ignition')")
                try:
                    if '@' in prm.value:
                        fault, at = parse_fault_at(prm.value)
                    else:
                        fault, count, after = parse_fault(prm.value)
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                if '@' in prm.value:
                    self.weld.inject_at(fault, at)
                else:
                    self.weld.inject(fault, self.core.t_ns / NS, count=count, after=after)
                self.get_logger().warn(f'power-source fault injected: {prm.value}')
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ hil
    def _start_boards(self, hil_dir: str) -> dict:
        """The emulated boards (pty + symlink each) the drivers connect to; the sim is their physics."""
        from wmm_sim import emulators as E
        from wmm_sim.graph import hil_paths
        paths = hil_paths(hil_dir)
        Path(hil_dir).mkdir(parents=True, exist_ok=True)
        rate = min(2000.0, self.scenario.control_rate_hz)
        c = self.core
        try:
            boards = {
                'touch': E.TouchBoardEmulator(link_path=paths['touch'], cal=c.touch_cal, rate_hz=rate),
                'arm': E.ArmBoardEmulator(joints_path=paths['arm_joints'], motors_path=paths['arm_motors'],
                                          cal=c.sensors.joint_cal, rate_hz=rate, angles=tuple(c.plant.theta),
                                          max_rate=c.plant.config.max_joint_rate),
                'base': E.BaseBoardEmulator(link_path=paths['base'], cal=c.enc_cal, rate_hz=rate,
                                            max_torque=c.plant.config.max_wheel_torque),
            }
        except (OSError, ValueError) as exc:
            raise ConfigError(f'cannot create the emulated boards in {hil_dir}: {exc}') from None
        for b in boards.values():
            b.start()
        self.get_logger().info('emulated boards: ' + ', '.join(f'{k} {v}' for k, v in paths.items()))
        return boards

    def _feed_boards(self, s) -> None:
        """The boards read the plant at t_k (their ADC/encoders quantise as the real ones do). t_k is
        due on the steady clock at start + k T (the boards' clock); with the joint and wheel rates the
        boards sample the moving plant at their own instants (emulators: first-order hold)."""
        b = self.boards
        p = self.core.plant
        at = self._t_start_wall + s.k * self.core.period
        b['touch'].set_sensor_state(adc=tuple(int(x) for x in s.frame.touch.adc))
        b['arm'].set_sensor_state(tuple(p.theta), rates=tuple(p.theta_dot), at=at)
        (wr, wl), (sr, sl) = p.wheel_angles, p.wheel_speeds
        b['base'].set_sensor_state(right_angle=wr, left_angle=wl, right_speed=sr, left_speed=sl, at=at)

    def stop_boards(self) -> None:
        for b in (self.boards or {}).values():
            b.stop()

    # ------------------------------------------------------------------ messages (allocated once)
    def _init_messages(self) -> None:
        self._m_clock = ClockMsg()
        self._m_raw = TouchSensorRaw()
        self._m_raw.header.frame_id = topics.TORCH_FRAME
        self._m_raw.adc_max = int(self.core.touch_cal.adc_max)
        self._m_err = TrackingError()
        self._m_err.header.frame_id = topics.TORCH_FRAME
        self._m_js = JointState()
        self._m_js.header.frame_id = topics.PLATFORM_FRAME
        self._m_js.name = list(topics.JOINT_NAMES)
        self._m_enc = WheelEncoders()
        self._m_enc.header.frame_id = topics.PLATFORM_FRAME
        self._m_enc.ticks_per_rev = int(self.core.enc_cal.ticks_per_rev)
        self._m_enc.valid = True            # the sim's encoders never report a board fault
        self._m_odom = Odometry()
        self._m_odom.header.frame_id = topics.WORLD_FRAME
        self._m_odom.child_frame_id = topics.PLATFORM_FRAME
        self._m_truth = Odometry()
        self._m_truth.header.frame_id = topics.WORLD_FRAME
        self._m_truth.child_frame_id = topics.PLATFORM_FRAME
        self._m_true_err = TrackingError()
        self._m_true_err.header.frame_id = topics.TORCH_FRAME
        self._m_markers = self._make_markers()

    def _make_markers(self) -> MarkerArray:
        pts = self.core.seam.sample(n=400)
        seam = Marker(ns='seam', id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
        seam.points = [Point(x=float(r[0]), y=float(r[1]), z=0.0) for r in pts]
        seam.scale.x = 0.003
        seam.color.r, seam.color.g, seam.color.b, seam.color.a = 0.9, 0.9, 0.9, 1.0
        ref = Marker(ns='reference', id=1, type=Marker.SPHERE, action=Marker.ADD)
        ref.scale.x = ref.scale.y = ref.scale.z = 0.01
        ref.color.r, ref.color.a = 1.0, 1.0
        robot = Marker(ns='platform', id=2, type=Marker.CUBE, action=Marker.ADD)
        g = self.core.geometry
        robot.scale.x, robot.scale.y, robot.scale.z = 0.3, 2.0 * g.b, 0.1
        robot.color.b, robot.color.a = 1.0, 0.6
        torch = Marker(ns='torch', id=3, type=Marker.ARROW, action=Marker.ADD)
        torch.scale.x, torch.scale.y, torch.scale.z = 0.05, 0.006, 0.006
        torch.color.g, torch.color.a = 1.0, 1.0
        arr = MarkerArray(markers=[seam, ref, robot, torch])
        for m in arr.markers:
            m.header.frame_id = topics.WORLD_FRAME
            m.pose.orientation.w = 1.0
        return arr

    # ------------------------------------------------------------------ start-up
    def _missing(self) -> List[str]:
        out = []
        for topic, n in self.expect_subs.items():
            have = self.count_subscribers(self.resolve_topic_name(topics.local(topic)))   # + remaps (/clock)
            if have < n:
                out.append(f'{topic}: {have}/{n} subscribers')
        for topic, n in self.expect_pubs.items():
            have = self.count_publishers(self.resolve_topic_name(topics.local(topic)))
            if have < n:
                out.append(f'{topic}: {have}/{n} publishers')
        return out

    def _try_start(self) -> None:
        if self.started:
            return
        # both modes wait for the graph: in real time too, a weld whose first periods run before the
        # controllers (or, with --hil, the drivers) are up starts uncontrolled and depends on start-up
        # timing (measured: the arm was first commanded 0.19 s, the wheels 0.29 s after t_0)
        missing = self._missing()
        if self.boards is not None:    # every driver active = it has enabled its board port's stream
            missing += [f'board port {kind.name.lower()} not streaming (driver not active)'
                        for b in self.boards.values() for kind, port in b.ports.items() if not port.streaming]
        now = time.monotonic()
        if missing:
            self._settle_since = None
            msg = 'waiting for the graph: ' + ', '.join(missing)
            if msg != self._message:
                self._set_status(WARN, msg)
            if now - self._last_wait_log > 5.0:
                self._last_wait_log = now
                self.get_logger().warn(msg)
            return
        if self._settle_since is None:
            self._settle_since = now     # discovery is seen here first; give the peers' side a moment
        if now - self._settle_since < self.startup_settle_s:
            return
        self.started = True
        self._start_timer.cancel()
        self._t_start_wall = now
        self._set_status(OK, f'{self.mode}: running')
        self._publish_step()     # t_0; then pump() paces the steps (lockstep: answers; real time: wall clock)

    # ------------------------------------------------------------------ one step
    def _publish_step(self) -> None:
        """Sample t_k and publish the sensor set, /clock and ground truth stamped t_k.

        Order matters in lockstep: the controllers' inputs go out first so the controllers compute while
        the sim publishes the rest (2 cores overlap); topics with no subscriber are not built at all
        (nodes/listeners.py: each publish costs ~20 us + ~30 us per subscriber in rclpy).
        """
        s = self.core.sample()
        self._last_sample = s
        stamp = to_time(s.t_ns)
        fr = s.frame
        # the controllers' inputs: E_T by Eq. 48, joints (angles from the encoder counts, rates by the
        # joint driver's estimator), wheel encoders
        err = self._m_err
        err.header.stamp = stamp
        err.e1, err.e2, err.e3 = s.touch_e
        err.valid = bool(s.touch_valid)
        js = self._m_js
        js.header.stamp = stamp
        js.position = [float(a) for a in fr.joints.angles]
        js.velocity = [float(r) for r in fr.joints.rates]
        enc = self._m_enc
        enc.header.stamp = stamp
        enc.sequence = s.k & 0xFFFFFFFF
        enc.right_ticks, enc.left_ticks = s.ticks
        tw = s.odom_twist
        enc.right_speed, enc.left_speed = float(tw.right_speed), float(tw.left_speed)

        self._arm = self._base = None
        self._weld_cmd = self._cycle_cmd = None
        self._wait_t = s.t_ns
        self._resent = False
        self._wait_since = self._published_wall = time.monotonic()
        if self.boards is not None:
            self._feed_boards(s)          # the drivers publish the sensor topics
        else:
            self._err_pub.publish(err)
            self._js_pub.publish(js)
            self._enc_pub.publish(enc)
        m = self._m_clock
        m.clock = stamp
        self._clock_pub.publish(m)
        if self.boards is None:
            if listened(self._raw_pub):         # raw board counts + their calibrated values
                touch = fr.touch
                rd = touch.reading
                raw = self._m_raw
                raw.header.stamp = stamp
                raw.sequence = s.k & 0xFFFFFFFF
                raw.device_time_us = (s.t_ns // 1000) & 0xFFFFFFFF
                raw.adc_rotary_1, raw.adc_rotary_2, raw.adc_linear = (int(c) for c in touch.adc)
                fin = lambda x: x if math.isfinite(x) else 0.0  # noqa: E731
                raw.angle_rotary_1 = fin(rd.angle_rotary_1)
                raw.angle_rotary_2 = fin(rd.angle_rotary_2)
                raw.displacement_linear = fin(rd.displacement)
                raw.in_range = bool(rd.in_range)
                self._raw_pub.publish(raw)
            if listened(self._odom_pub):        # encoder odometry (the base driver's integrator)
                od = self._m_odom
                od.header.stamp = stamp
                pose = s.odom_pose
                od.pose.pose.position.x, od.pose.pose.position.y = float(pose.x), float(pose.y)
                od.pose.pose.orientation.z = math.sin(pose.phi / 2)
                od.pose.pose.orientation.w = math.cos(pose.phi / 2)
                od.twist.twist.linear.x, od.twist.twist.angular.z = float(tw.v), float(tw.w)
                self._odom_pub.publish(od)
        if listened(self._truth_pub):
            gt = self._m_truth
            gt.header.stamp = stamp
            X, Y, Phi = s.true_pose
            gt.pose.pose.position.x, gt.pose.pose.position.y = float(X), float(Y)
            gt.pose.pose.orientation.z = math.sin(Phi / 2)
            gt.pose.pose.orientation.w = math.cos(Phi / 2)
            gt.twist.twist.linear.x, gt.twist.twist.angular.z = float(s.true_twist[0]), float(s.true_twist[1])
            self._truth_pub.publish(gt)
        if listened(self._true_err_pub):
            te = self._m_true_err
            te.header.stamp = stamp
            te.e1, te.e2, te.e3 = (float(x) for x in s.true_e)
            te.valid = bool(s.in_contact)
            self._true_err_pub.publish(te)
        if s.k % self.marker_every == 0 and listened(self._marker_pub):
            self._publish_markers(s, stamp)
        if self.board_faults is not None:        # before the board is read at t_k
            self.board_faults.apply(self.weld.power, self.core.sensors.last_contact.s, s.t_ns / NS)
        if self._weld_pub is not None and listened(self._weld_pub):
            self._publish_weld(s, stamp)

    def _publish_markers(self, s, stamp) -> None:
        seam, ref, robot, torch = self._m_markers.markers
        for mk in self._m_markers.markers:
            mk.header.stamp = stamp
        ref.pose.position.x, ref.pose.position.y = float(s.ref_pose[0]), float(s.ref_pose[1])
        X, Y, Phi = s.true_pose
        robot.pose.position.x, robot.pose.position.y = float(X), float(Y)
        robot.pose.orientation.z, robot.pose.orientation.w = math.sin(Phi / 2), math.cos(Phi / 2)
        XE, YE, PhiE = s.torch_pose
        torch.pose.position.x, torch.pose.position.y = float(XE), float(YE)
        torch.pose.orientation.z, torch.pose.orientation.w = math.sin(PhiE / 2), math.cos(PhiE / 2)
        self._marker_pub.publish(self._m_markers)

    # ------------------------------------------------------------------ lockstep fast path
    @property
    def stepping(self) -> bool:
        """Running: the main loop calls :meth:`pump` instead of spinning the executor. Not while held at
        t_1 for a weld goal: the hold ends on the action's status, which the executor brings, and
        everything of a goal's start (the operator's /diagnostics, the goal request, the status) goes
        through executor turns; taken one callback per turn between steps they made the hold 0.4-0.9 s."""
        return self.started and not self.finished and self._held is None

    def pump(self) -> None:
        """One turn of the main loop while running. Lockstep: wait for the commands (their callbacks
        advance the plant). Real time: wait for commands until t_{k+1} is due on the wall clock
        (start + (k+1) T), then tick. Waiting here rather than on an rclpy timer keeps the executor's
        per-callback wait-set rebuild off every period (CPU and missed periods at 500 Hz)."""
        if self.mode == 'lockstep':
            self.pump_step(0.01)
            return
        wait = self._t_start_wall + (self.core.k + 1) * self.core.period - time.monotonic()
        if wait > 0:
            self.pump_step(min(wait, 0.01))
        else:
            self._on_rt_tick()

    def pump_step(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for the per-step subscriptions only and run their callbacks here
        (nodes/direct_wait.py: the executor's per-callback wait-set rebuild was most of a lockstep
        step's wall time); how many messages. main() spins the executor every SPIN_EVERY_S between
        pumps for the timers and services."""
        if self._step_wait is None:
            self._step_wait = DirectWait(self, self._step_subs)
        return self._step_wait.wait(timeout_s)

    def _advance(self, cmd: Command) -> None:
        """Apply ``cmd`` over one period; publish the next step or finish."""
        try:
            self._record_cycle()
            self.core.apply(cmd)
        except (ValueError, FloatingPointError, RuntimeError) as exc:
            self._fail(f'plant failed at t = {self.core.k * self.core.period:.3f} s: {exc}')
            return
        if self.core.input_faults and self._level != ERROR and self.core.last_input_fault:
            self._set_status(WARN, f'command fault (zero applied): {self.core.last_input_fault}')
        if self.core.done or self._cycle_over:
            self._finish()
        else:
            self._publish_step()

    # ------------------------------------------------------------------ commands
    def _on_arm(self, msg: JointVelocityCommand) -> None:
        self._on_command('_arm', msg)

    def _on_base(self, msg: WheelTorqueCommand) -> None:
        self._on_command('_base', msg)

    def _on_command(self, mine: str, msg) -> None:
        """Hold a controller's command; in lockstep only the one stamped t_k, and the set completes the step."""
        now = time.monotonic()
        self._latencies.append(now - self._published_wall)
        if self.mode != 'lockstep':
            setattr(self, mine, msg)
            if self.weld is not None:
                st = msg.header.stamp
                self.weld.controller('arm' if mine == '_arm' else 'platform', bool(msg.safe_stop), now,
                                     self.core.t_ns / NS, stamp_s=st.sec + st.nanosec * 1e-9)
            return
        self._take_answer(mine, msg, now)

    def _answered(self) -> bool:
        """Lockstep: every answer stamped t_k is in (both commands; with the weld cycle, the supervisor's too)."""
        return self._arm is not None and self._base is not None and (
            not self.weld_in_step or (self._weld_cmd is not None and self._cycle_cmd is not None))

    def _stamped_now(self, msg) -> bool:
        """Lockstep: ``msg`` answers the step we wait for (else counted and ignored)."""
        if self._wait_t is None or self.finished:
            return False
        st = msg.header.stamp
        if st.sec * NS + st.nanosec != self._wait_t:
            self.ignored_commands += 1
            return False
        return True

    def _lockstep_complete(self, now: float) -> None:
        self._round_trips.append(now - self._published_wall)
        if self._stalled:
            self._stalled = False
            self._set_status(OK, 'lockstep: running (stall over)')
        if self.weld_in_step:
            m = self._weld_cmd          # stamped t_k: drives the weld board over [t_k, t_k+1)
            t = self.core.t_ns / NS
            self._weld_authority(t)
            # the arc interlock's inputs of t_k, the cycle before the command (as the supervisor publishes).
            # The platform's motion stream is alive while its controller answers the steps (the step waits
            # for its torque command, not for the motion it publishes beside it, which may come a step or
            # two later over DDS): the latest motion's values, at t_k
            self.weld.cycle(self._cycle_cmd, t, t)
            self.weld.controller('arm', bool(self._arm.safe_stop), t, t, stamp_s=t)
            self.weld.controller('platform', bool(self._base.safe_stop), t, t, stamp_s=t)
            if self._motion_now is not None:
                self.weld.motion(*self._motion_now, t)
            self.weld.command(bool(m.gas_on), bool(m.arc_on), t, t, current_setpoint=m.current_setpoint,
                              voltage_setpoint=m.voltage_setpoint)
            self._note_cycle(self._cycle_cmd)
        cmd = command_from_messages(self._arm, self._base)
        if self.weld_cycle and not self._goal_running and not self._cycle_seen and self.core.k >= HOLD_STEP \
                and self._checks_pass():
            # nothing moves before a goal, and sim time stands still: the goal starts at the first step
            # whose checks pass (t_1 normally: the supervisor has seen both controllers answer t_0)
            # whenever the operator sends it. Holding before they pass would wait forever: a check that
            # fails on what was lost (a t_0 command) only passes on what later steps bring.
            if self._held is None:
                self._held_since = time.monotonic()
                self._set_status(OK, f'lockstep: holding at t = {self.core.t_ns / NS:.3f} s until a weld goal '
                                     f'executes ({topics.WELD_ACTION})')
                self.get_logger().info(self._message)
            self._held = cmd
            return
        self._advance(cmd)

    def _checks_pass(self) -> bool:
        """The supervisor's answer to t_k says a goal sent now would be accepted; else the sim steps on
        (idle: the controllers hold everything still) and says why."""
        c = self._cycle_cmd
        if c is None or not c.checks:
            return True
        msg = f'lockstep: stepping idle until the weld supervisor\'s checks pass ({c.checks})'
        if msg != self._message:
            self._set_status(WARN, msg)
            self.get_logger().warn(msg)
        return False

    def _on_goal_status(self, arr) -> None:
        from action_msgs.msg import GoalStatus
        running = any(st.status == GoalStatus.STATUS_EXECUTING for st in arr.status_list)
        if running and not self._goal_running:
            self._goal_running = True
            self._cycle_seen = True
            if self._held is not None:
                cmd, self._held = self._held, None
                self._wait_since = time.monotonic()
                if self._held_since is not None:
                    self.held_wall_s += self._wait_since - self._held_since
                    self._held_since = None
                self._set_status(OK, 'lockstep: running (weld goal executing)')
                self._advance(cmd)
        self._goal_running = running

    def _take_answer(self, attr: str, m, now: Optional[float] = None) -> None:
        """Lockstep: hold an answer stamped t_k (a controller's command, the supervisor's two); the
        complete set steps. ``now``: when it arrived (the round trip), default now."""
        if self._stamped_now(m):
            setattr(self, attr, m)
            if self._answered():
                self._lockstep_complete(time.monotonic() if now is None else now)

    def _on_cycle(self, m: CycleCommand) -> None:
        if self.weld_in_step:
            self._take_answer('_cycle_cmd', m)
            return
        if self.weld is not None:
            now = time.monotonic()
            self._weld_authority(now)
            self.weld.cycle(m, now, self.core.t_ns / NS)
        if self.weld_cycle:          # without it the cycle is an external input: the weld board's only
            self._note_cycle(m)

    def _note_cycle(self, m: CycleCommand) -> None:
        """The cycle's state at t_k for the series, and the end of the run once the cycle is done."""
        if self._cycle_over:
            return          # real time: the 'idle' after 'done' may come before the last tick records 'done'
        self._cycle_now = m
        if self.stays_up:
            # between welds ('done' of the last, then 'idle'): hold again (lockstep) once the goal is over
            if m.phase in ('done', 'idle') and self._cycle_seen:
                self._cycle_seen = False
                self.get_logger().info(f'weld cycle {m.cycle_id} {m.phase}: standing still until the next weld goal')
            elif m.cycle_id > 0 and m.phase not in ('idle', 'checks', 'done'):
                self._cycle_seen = True
            return
        if m.cycle_id > 0 and m.phase not in ('idle', 'checks'):
            self._cycle_seen = True
        if self._cycle_seen and m.phase == 'done':
            self._cycle_over = True

    def _weld_clock(self) -> float:
        """The weld board's command-timeout clock: sim time when its answers are in the step (deterministic),
        else the wall clock (the weld driver's)."""
        return self.core.t_ns / NS if self.weld_in_step else time.monotonic()

    def _on_weld_command(self, m: WeldCommand) -> None:
        if self.weld_in_step:
            self._take_answer('_weld_cmd', m)
            return
        now, t = time.monotonic(), self.core.t_ns / NS
        self._weld_authority(now)
        st = m.header.stamp
        stamp = st.sec + st.nanosec * 1e-9
        # the weld driver's stamp rule on the sim's clock (sim time: what the supervisor stamps with)
        self.weld.command(bool(m.gas_on), bool(m.arc_on), now, t, stamp_s=stamp if stamp > 0 else None,
                          age_s=t - stamp, current_setpoint=m.current_setpoint, voltage_setpoint=m.voltage_setpoint)

    def _weld_authority(self, wall: float) -> None:
        """The weld driver's publisher rule: only the supervisor of this namespace, as the single publisher
        of the weld command and the cycle; a second one is a fault (outputs off, on /diagnostics). Looked
        up at most every WELD_AUTHORITY_EVERY_S of wall time (a lockstep step is ~0.3 ms, a graph query
        tens of microseconds)."""
        now = time.monotonic()
        if now - self._weld_pubs_checked < WELD_AUTHORITY_EVERY_S:
            return
        self._weld_pubs_checked = now
        from wmm_drivers.nodes.motor_command import full_node_name, publisher_refusal, topic_publishers
        expected = full_node_name(self.get_namespace(), topics.WELD_SUPERVISOR)
        il = self.weld.interlock
        for topic in (topics.WELD_COMMAND, topics.CYCLE):
            pubs = topic_publishers(self, topics.local(topic))
            why = publisher_refusal(pubs, expected, topic, 'switch the arc and the gas')
            if why and len(pubs) > 1:
                if not il.fault:
                    self.get_logger().error(f'weld outputs off: {why}')
                    self._set_status(ERROR, f'weld outputs off: {why}')
                self._weld_fault_topics.add(topic)
                il.authority_fault(why, wall)
            elif topic in self._weld_fault_topics:
                self._weld_fault_topics.discard(topic)
                if not self._weld_fault_topics:
                    il.clear_fault()
                    self.get_logger().warn('a single weld supervisor again: weld outputs off until re-armed')

    def _on_estop(self, m: Bool, source: str) -> None:
        self.weld.estop(self._estops.pressed, self._weld_clock(), self.core.t_ns / NS)

    def _publish_weld(self, s, stamp) -> None:
        """WeldState of t_k: the power source read as the weld board would, converted as weld_driver does."""
        self.weld.seam_position(self.core.sensors.last_contact.s, s.t_ns / NS)   # faults armed at a distance
        r = self.weld.sample(self._weld_clock(), s.t_ns / NS)
        m = self._m_weld
        m.header.stamp = stamp
        m.sequence = s.k & 0xFFFFFFFF
        m.device_time_us = (s.t_ns // 1000) & 0xFFFFFFFF
        m.gas_on, m.arc_on, m.arc_established, m.gas_flow = r.gas_on, r.arc_on, r.arc_established, r.gas_flow
        m.current, m.voltage = float(r.current), float(r.voltage)
        m.valid, m.board_fault, m.watchdog = r.valid, r.board_fault, r.watchdog
        m.command_blocked = self.weld.blocked
        m.reason = self.weld.reason if m.command_blocked else r.reason
        self._weld_pub.publish(m)

    def _on_platform_error(self, m: PlatformError) -> None:
        st = m.header.stamp
        self.core.add_platform_error(st.sec * NS + st.nanosec, m.e4_dot, m.e5_dot, m.e6_dot, m.s1, m.s2, m.psi)

    def _on_platform_motion(self, m: PlatformMotion) -> None:
        st = m.header.stamp
        t_ns = st.sec * NS + st.nanosec
        if self.series_path:
            self.core.add_platform_motion(t_ns, m.v, m.w)
        if self.weld is not None:
            if self.weld_in_step:      # applied with the step (below): the step does not wait for it
                self._motion_now = (float(m.v), bool(m.valid), bool(m.safe_stop))
            else:
                self.weld.motion(float(m.v), bool(m.valid), bool(m.safe_stop), time.monotonic())

    # ------------------------------------------------------------------ real time
    def _record_cycle(self) -> None:
        """The row of t_k of the cycle signals (:data:`CYCLE_SIGNALS`), beside the series row apply() records."""
        if not (self.weld_cycle and self.core.record):
            return
        c = self._cycle_now
        r = self.weld.sample(self._weld_clock(), self.core.t_ns / NS) if self.weld is not None else self._weld_state_now
        rows = self._cycle_rows
        rows['v_r'].append(float(c.v_r) if c is not None else 0.0)
        rows['cycle_enable'].append(bool(c.enable) if c is not None else False)
        rows['phase_index'].append(float(PHASES.index(c.phase)) if c is not None and c.phase in PHASES else -1.0)
        rows['gas_on'].append(bool(r.gas_on) if r is not None else False)
        rows['arc_on'].append(bool(r.arc_on) if r is not None else False)
        rows['arc_established'].append(bool(r.arc_established) if r is not None else False)

    def _held_command(self) -> Command:
        """Real time: the latest command of each controller (zero-order hold; zero before the first)."""
        if self.boards is not None:        # what the boards' servos and motors apply now
            return Command(theta_dot=tuple(self.boards['arm'].last_command()),
                           tau=tuple(self.boards['base'].last_command()))
        arm, base = self._arm, self._base
        cmd = Command()
        if arm is not None:
            v = arm.velocity
            cmd.theta_dot = (float(v[0]), float(v[1]), float(v[2]))
            cmd.arm_saturated, cmd.near_singular = bool(arm.saturated), bool(arm.near_singular)
            cmd.arm_safe_stop = bool(arm.safe_stop)
        if base is not None:
            cmd.tau = (float(base.right_torque), float(base.left_torque))
            cmd.wheel_saturated, cmd.base_safe_stop = bool(base.saturated), bool(base.safe_stop)
        return cmd

    def _on_rt_tick(self) -> None:
        if self.finished:
            return
        if self.weld is not None and self._step_wait is not None:
            # what came while this process was not running first: the weld board's interlock judges its
            # streams' ages, and a late tick must not take our own stall for the supervisor's silence
            self.pump_step(0.0)
        # sim time follows the wall clock: t_k is due at start + k T; a late tick catches up (bounded)
        due = int((time.monotonic() - self._t_start_wall) / self.core.period)
        steps = min(max(1, due - self.core.k), MAX_CATCH_UP)
        self.missed_periods += steps - 1
        for i in range(steps):
            try:
                self._record_cycle()
                self.core.apply(self._held_command())
            except (ValueError, FloatingPointError, RuntimeError) as exc:
                self._fail(f'plant failed at t = {self.core.k * self.core.period:.3f} s: {exc}')
                return
            if self.core.done or self._cycle_over:
                self._finish()
                return
            if i < steps - 1:
                self.core.sample()         # a caught-up step: sampled (for the series), not published
        arm, base = self._arm, self._base
        self._publish_step()
        self._arm, self._base = arm, base  # keep holding them

    # ------------------------------------------------------------------ supervision / end
    def _resend(self) -> None:
        """Publish the controllers' inputs of t_k again (the message objects still hold t_k)."""
        self._resent = True
        self.resends += 1
        self.get_logger().warn(f'no answer for t = {self._wait_t / NS:.3f} s after {self.resend_after_s:g} s: '
                               're-publishing its sensor set')
        self._clock_pub.publish(self._m_clock)
        self._err_pub.publish(self._m_err)
        self._js_pub.publish(self._m_js)
        self._enc_pub.publish(self._m_enc)

    def _supervise(self) -> None:
        if self.started and not self.finished and self.mode == 'lockstep' and self._held is None:
            waited = time.monotonic() - self._wait_since   # (holding for a goal is no stall)
            if waited > self.resend_after_s and not self._resent and self.boards is None:
                self._resend()
            if waited > self.stall_warn_s:
                answers = [(topics.ARM_JOINT_VELOCITY_CMD, self._arm), (topics.BASE_WHEEL_TORQUE_CMD, self._base)]
                if self.weld_in_step:
                    answers += [(topics.WELD_COMMAND, self._weld_cmd), (topics.CYCLE, self._cycle_cmd)]
                missing = [t for t, m in answers if m is None]
                if not self._stalled:
                    self._stalled = True
                    self.stalls += 1
                    self.get_logger().warn(f'lockstep stalled: waiting for {", ".join(missing)} stamped '
                                           f'{self._wait_t / NS:.3f} s')
                self._set_status(WARN, f'lockstep stalled {waited:.1f} s (wall) waiting for '
                                 f'{", ".join(missing)} stamped {self._wait_t / NS:.3f} s')
        self._diag_ticks += 1
        if self._diag_ticks % 5 == 0:
            self._publish_status()

    def stats(self) -> dict:
        end = self._t_end_wall or time.monotonic()
        wall = (end - self._t_start_wall) if self._t_start_wall is not None else 0.0
        steps = self.core.k
        sim_t = max(0, min(steps, self.core.n_steps)) * self.core.period
        held = self.held_wall_s + ((end - self._held_since) if self._held_since is not None else 0.0)
        return {
            'mode': self.mode, 'scenario': self.scenario.to_dict(), 'steps': steps,
            'n_steps': self.core.n_steps, 'completed': self.core.done or self._cycle_over, 'sim_time_s': sim_t,
            'wall_time_s': wall, 'real_time_factor': (sim_t / wall) if wall > 0 else None,
            # the wait for the operator's goal (lockstep weld cycle) is in wall_time_s; without it:
            'held_wall_s': held,
            'stepping_real_time_factor': (sim_t / (wall - held)) if wall > held else None,
            'stalls': self.stalls, 'resends': self.resends, 'missed_periods': self.missed_periods,
            'ignored_commands': self.ignored_commands, 'command_faults': self.core.input_faults,
            'lockstep_round_trip': _percentiles(self._round_trips),
            'command_latency': _percentiles(self._latencies), 'fatal': self._fatal,
        }

    def _write_outputs(self) -> None:
        try:
            if self.series_path:
                Path(self.series_path).parent.mkdir(parents=True, exist_ok=True)
                series = self.core.series()
                if self.weld_cycle:
                    n = len(series['t'])
                    series.update({k: np.asarray(v[:n], dtype=bool if k in CYCLE_BOOL else float)
                                   for k, v in self._cycle_rows.items()})
                save_series(self.series_path, series)
            if self.stats_path:
                Path(self.stats_path).parent.mkdir(parents=True, exist_ok=True)
                Path(self.stats_path).write_text(json.dumps(self.stats(), indent=2))
        except (OSError, ValueError) as exc:
            self.get_logger().error(f'could not write the run outputs: {exc}')
            self.exit_code = self.exit_code or 1

    def _finish(self) -> None:
        self.finished = True
        self._t_end_wall = time.monotonic()
        st = self.stats()
        rtf = st['real_time_factor']
        self._set_status(OK, f'weld complete: {min(self.core.k, self.core.n_steps + 1)} steps, t = {st["sim_time_s"]:.3f} s, '
                         f'real-time factor {rtf:.2f}' if rtf else 'weld complete')
        self.get_logger().info(self._message)
        # the last step's PLATFORM_ERROR may still be on its way (it is published after the torque)
        self._late_deadline = time.monotonic() + 1.0
        self._late_timer = self.create_timer(0.01, self._await_late, clock=self._steady)
        self._await_late()

    def _await_late(self) -> None:
        if self._late_timer is None:
            return
        if self.core.missing_late() and time.monotonic() < self._late_deadline:
            return
        self._late_timer.cancel()
        self._late_timer = None
        self._write_outputs()
        if self.exit_on_done and not self.done_future.done():
            self.done_future.set_result(self.exit_code)

    def _fail(self, reason: str) -> None:
        self.finished = True
        self._fatal = reason
        self._t_end_wall = time.monotonic()
        self.exit_code = 1
        self._set_status(ERROR, reason)
        self.get_logger().error(reason)
        self._write_outputs()
        if not self.done_future.done():
            self.done_future.set_result(1)

    def _set_status(self, level, message: str) -> None:
        if (level, message) == (self._level, self._message):
            return                       # unchanged: the 1 Hz report repeats it
        self._level, self._message = level, message
        self._publish_status()

    def _publish_status(self) -> None:
        core = self.core
        vals = [('mode', self.mode), ('step', str(core.k)), ('n_steps', str(core.n_steps)),
                ('sim_time_s', f'{min(core.k, core.n_steps) * core.period:.3f}'),
                ('duration_s', f'{self.scenario.duration_s:g}'),
                ('stalls', str(self.stalls)), ('missed_periods', str(self.missed_periods)),
                ('command_faults', str(core.input_faults)), ('scenario', self.scenario.name)]
        if self._t_start_wall is not None:
            wall = (self._t_end_wall or time.monotonic()) - self._t_start_wall
            if wall > 0:
                vals.append(('real_time_factor', f'{min(core.k, core.n_steps) * core.period / wall:.3f}'))
        last = self._last_sample
        if last is not None:       # the true E_T (the progress line of make sim)
            vals += [('e1_mm', f'{last.true_e[0] * 1e3:.4f}'), ('e2_mm', f'{last.true_e[1] * 1e3:.4f}'),
                     ('e3_deg', f'{math.degrees(last.true_e[2]):.4f}'), ('in_contact', str(last.in_contact))]
        if self.weld is not None:   # the simulated weld board (1 Hz: what the power source does now)
            ps = self.weld.power.state(core.t_ns / NS)
            vals += [('weld_gas_on', str(ps.gas_on)), ('weld_arc_on', str(ps.arc_on)),
                     ('weld_arc_established', str(ps.arc_established)), ('weld_arc_lost', str(ps.arc_lost)),
                     ('weld_held_off', self.weld.reason or '-')]
        st = DiagnosticStatus(level=self._level, name=topics.diagnostic_name(self), message=self._message, hardware_id='wmm_sim',
                              values=[KeyValue(key=k, value=v) for k, v in vals])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = to_time(core.t_ns if not core.done else
                                   int(round(core.n_steps * NS / self.scenario.control_rate_hz)))
        self._diag_pub.publish(arr)

    def interrupted(self) -> int:
        """Shut down before the end (SIGINT/SIGTERM): keep what was simulated; exit code 0 (a requested,
        clean shutdown, which ``ros2 launch`` reports as finished cleanly; issue 16)."""
        if self.finished:
            return self.exit_code
        of = '' if self.stays_up else f'/{self.core.n_steps}'
        print(f'sim: interrupted at step {self.core.k}{of}', file=sys.stderr, flush=True)
        if self.started:
            self._t_end_wall = time.monotonic()
            self._write_outputs()
        return 0

    def flush(self, timeout_s: float = 2.0) -> None:
        """Wait (bounded) until every subscriber acknowledged what was published (final diagnostic, bag)."""
        from rclpy.duration import Duration
        end = time.monotonic() + timeout_s
        for pub in self._publishers_all:
            left = end - time.monotonic()
            if left <= 0:
                break
            try:
                pub.wait_for_all_acked(Duration(seconds=left))
            except Exception:  # not supported by the RMW: nothing more to do
                break


def _make_executor(name: str):
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def main(argv: Optional[Sequence[str]] = None) -> int:
    from rclpy.executors import ExternalShutdownException
    from rclpy.utilities import remove_ros_args
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog='sim', description='WMM simulation node (lockstep or real time)')
    parser.add_argument('--executor', choices=EXECUTORS, default=DEFAULT_EXECUTOR,
                        help=f'rclpy executor (default {DEFAULT_EXECUTOR})')
    opts = parser.parse_args(remove_ros_args(argv)[1:])
    init_ros(argv)
    node = executor = None
    code = 0
    try:
        node = build_node(SimNode)
        executor = _make_executor(opts.executor)
        executor.add_node(node)
        # spin_once loop (not spin_until_future_complete: rclpy 7.1.6's EventsExecutor starves timers there)
        done = node.done_future
        last_spin = 0.0
        while running() and not done.done():
            try:
                if node.stepping:
                    node.pump()
                    now = time.monotonic()
                    if now - last_spin < SPIN_EVERY_S:
                        continue
                    last_spin = now
                    executor.spin_once(timeout_sec=0.0)
                    continue
                executor.spin_once(timeout_sec=0.1)
            except RuntimeError:
                # rclpy 7.1.6's EventsExecutor under SIGINT: the requested shutdown, not a crash
                if not shutdown_in_progress():
                    raise
        if done.done():
            code = node.exit_code
            node.flush()
        else:
            code = node.interrupted()
    except ConfigError as exc:
        print(f'sim: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = node.interrupted() if node is not None else 0
    finally:
        if node is not None:
            node.stop_boards()
        teardown_deadline(code)       # results written: a DDS teardown that livelocks must not keep us
        shutdown_executor(executor)
        if node is not None:
            try:
                node.destroy_node()
            except Exception:  # already torn down by the shutdown
                pass
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
