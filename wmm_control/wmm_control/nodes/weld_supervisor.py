"""weld_supervisor node: the Weld action /wmm/weld over the weld cycle (issue 13 item 2).

Thin glue over :class:`wmm_control.weld_cycle.WeldCycle` and :class:`wmm_control.weld_monitor.CycleMonitor`:

- every message it reads goes to the monitor (touch sensor, joints, encoders, e-stop, both
  controllers' commands with their ``safe_stop``, the platform's measured motion, the weld board);
- ``trigger: sample`` (robot): it steps once per touch-sensor sample, at that sample's stamp t_k;
  ``trigger: synced`` (lockstep sim): it steps t_k once the sim's sensor set and weld state of t_k and
  the controllers' answers to t_{k-1} are in, and its monitor sees exactly those
  (:mod:`wmm_control.step_sync`), so its outputs depend on the stamps only; either way it
  publishes ``CycleCommand`` (enable, cycle_id, v_r, phase, and the schedule's post flow and
  standstill limit for the weld driver's arc interlock) on /wmm/cycle, then ``WeldCommand`` (gas, arc)
  on /wmm/weld/command, stamped t_k; before and after a goal: enable false, gas and arc off;
- a steady-clock watchdog steps at the ROS time when the touch sensor goes silent during a goal, so
  a vanished sensor still aborts the cycle;
- one goal at a time: the goal callback REJECTS a second goal, an unknown schedule, a bad speed or a
  length above the schedule's ``max_length``, any failing check, and a goal on a graph that stands
  still: no sensor set for ``stalled_after_s`` of wall time (a stopped sim's frozen /clock makes every
  stamp look fresh; a lockstep sim holding for the goal is not stalled) (named in the log and on
  /diagnostics: a ROS 2 goal response carries
  no reason: its status carries ``last_rejection``, a ``rejections`` counter and the ``action`` it
  serves, which the operator client ``weld`` reads); cancel = the cycle's controlled stop; the result
  carries the outcome and the reason;
- every endpoint is created with ``topics.local(name)``: relative, so the whole robot (and the action,
  ``wmm/weld``) follows the node's namespace (``-r __ns:=/robot1`` serves ``/robot1/wmm/weld``);
  /diagnostics stays graph-wide.

The weld record (:mod:`wmm_control.weld_record`): every step of a goal's cycle is one
:class:`~wmm_control.weld_record.StepSample` of what the step published and read (phase, v_r, the weld
board's read-back, E_T); the record file in ``records_dir`` is rewritten atomically every
``record_write_period_s`` (wall) and at the end, so an aborted or killed cycle leaves what was welded;
``/wmm/weld/record`` (latched) announces it when it opens and when the cycle ends, and the action
result carries its verdict, mean heat input and name.

Parameters (typed, ranged, described): ``schedule_file`` ('' = the installed
config/weld_schedules.yaml), ``profile`` (whose v_R a goal's travel_speed 0 means), the stream
timeouts, ``seam_length`` (the expected seam length for the seam-end rule, 0 = unknown),
``feedback_rate_hz``.
"""
from __future__ import annotations

import math
import os
import sys
import time
from typing import Optional

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState
from wmm_msgs.action import Weld
from wmm_msgs.msg import (CycleCommand, JointVelocityCommand, PlatformMotion, TouchSensorRaw, TrackingError,
                          WeldCommand, WeldRecordInfo, WeldState, WheelEncoders, WheelTorqueCommand)

from wmm_control import params as wparams
from wmm_control import topics
from wmm_control import weld_schedule as ws
from wmm_control.nodes.common import (ERROR, OK, WARN, ConfigError, NS, descriptor_for, joint_positions, run,
                                      stamp_ns)
from wmm_control.nodes.estop_inputs import EstopInputs
from wmm_control.weld_cycle import ABORTED, CANCELLED, COMPLETED, OUTCOME_NAMES, GoalError, WeldCycle, \
    check_reason, feedback_fields, resolve_goal
from wmm_control.rate_gate import RateGate
from wmm_control.step_sync import SampleBatch, StepSync
from wmm_control.weld_monitor import CycleMonitor, MonitorConfig
from wmm_control import weld_record as wrec

# name -> (default, description, unit, (min, max) or None)
PARAMS = {
    'schedule_file': ('', 'weld schedule YAML (empty = the installed config/weld_schedules.yaml)', '', None),
    'profile': ('production', 'control profile whose v_R a goal with travel_speed 0 uses', '', None),
    'sensor_timeout_s': (0.1, 'a sensor stream older than this is stale', 's', (0.001, 60.0)),
    'command_timeout_s': (0.1, 'a controller whose command (or the platform whose valid motion) is older than '
                          'this is silent', 's', (0.001, 60.0)),
    'weld_state_timeout_s': (0.2, 'a weld board whose state is older than this is lost', 's', (0.001, 60.0)),
    'seam_length': (0.0, 'expected distance from the weld start to the seam end, for the seam-end rule '
                    '(0 = unknown: the sensor signature decides)', 'm', (0.0, 1000.0)),
    'feedback_rate_hz': (10.0, 'largest rate of the action feedback, in ROS time and in wall time (a lockstep '
                         'sim at 15x real time: 10 a wall second, not 150; phase changes always)', 'Hz',
                         (0.1, 1000.0)),
    'trigger': ('sample', "sample: step on each touch-sensor sample (robot, real time); synced: lockstep, "
                'step t_k on the sensors of t_k and the commands of t_{k-1} (wmm_control.step_sync)', '', None),
    'give_up_s': (0.5, 'synced: an input of t_k missing this long (wall) is given up on (lost)', 's',
                  (0.01, 60.0)),
    'stalled_after_s': (1.0, 'a goal is rejected when no sensor set has stepped the supervisor for this long '
                        '(wall): a robot clock or a sim that stands still would never run it (a lockstep sim '
                        'holding for the goal is not stalled)', 's', (0.05, 600.0)),
    'records_dir': ('', "directory of the weld records, one JSON file a cycle ('~' = the user's home; empty = "
                    'none written: the record is still announced and summarised in the result)', '', None),
    'record_write_period_s': (1.0, 'the running record is rewritten (atomically) this often (wall), and at '
                              'the end', 's', (0.05, 600.0)),
}
TRIGGERS = ('sample', 'synced')
# idle: a change of the goal checks is published at once (an operator waits for 'pass'), but a check
# flapping at the sensor rate must not flood /diagnostics: at most one such status per this (wall),
# except the first 'pass' since start-up or the last goal (one a goal: what the operator waits for; the
# lockstep sim's t_0 status says 'controllers alive' failing, and its t_1 'pass' waited out the limit)
STATUS_ON_CHANGE_MIN_S = 0.1
FLUSH_EVERY_S = 0.02   # the timer that sends a change held back by that limit: sent <= this after it
SPIN_EVERY_S = 0.02    # its own process: wall time between executor turns (action server, services, timers)
# synced: streams stamped t_k by the sim, and the answers to t_{k-1} (StepSync's now / prev)
NOW_STREAMS = ('tracking_error', 'touch_raw', 'joints', 'encoders', 'weld_state')
PREV_STREAMS = ('arm', 'platform', 'motion')


def _sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class _Reading:
    """TouchSensorRaw's calibrated values under the names seam_end reads."""

    __slots__ = ('angle_rotary_1', 'angle_rotary_2', 'displacement', 'in_range')

    def __init__(self, m):
        self.angle_rotary_1 = m.angle_rotary_1
        self.angle_rotary_2 = m.angle_rotary_2
        self.displacement = m.displacement_linear
        self.in_range = m.in_range


class WeldSupervisorNode(Node):
    NODE_NAME = topics.WELD_SUPERVISOR

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        for name, (default, desc, unit, rng) in PARAMS.items():
            spec = {'description': desc, 'unit': unit}
            if rng:
                spec.update(min=rng[0], max=rng[1])
            try:
                self.declare_parameter(name, default, descriptor_for(name, default, spec, read_only=True))
            except Exception as exc:   # rclpy's InvalidParameterValue/TypeException: one clear line
                raise ConfigError(f'parameter {name}: {str(exc).splitlines()[0]}') from None
        self.add_on_set_parameters_callback(self._refuse_changes)
        g = self.get_parameter
        for name, (_, _, _, rng) in PARAMS.items():
            v = g(name).value
            if rng and not (isinstance(v, float) and math.isfinite(v) and rng[0] <= v <= rng[1]):
                raise ConfigError(f'parameter {name} = {v!r} is out of range [{rng[0]:g}, {rng[1]:g}]')
        self.trigger = g('trigger').value
        if self.trigger not in TRIGGERS:
            raise ConfigError(f'parameter trigger = {self.trigger!r}: choose one of {", ".join(TRIGGERS)}')
        self.sync = StepSync(NOW_STREAMS, PREV_STREAMS, g('give_up_s').value) if self.trigger == 'synced' else None
        path = g('schedule_file').value or str(ws.default_path())
        try:
            self.schedules = ws.load_schedules(path)
        except ws.ScheduleError as exc:
            raise ConfigError(str(exc)) from None
        try:
            self.v_R = wparams.load_profile(g('profile').value).v_R
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self.monitor = CycleMonitor(MonitorConfig(
            sensor_timeout_s=g('sensor_timeout_s').value, command_timeout_s=g('command_timeout_s').value,
            weld_state_timeout_s=g('weld_state_timeout_s').value, seam_length=g('seam_length').value))
        self.sensor_timeout_s = g('sensor_timeout_s').value

        self.cycle: Optional[WeldCycle] = None
        self.cycle_id = 0
        self._goal_handle = None
        self._done: Optional[Future] = None
        self._cancel = False
        self._last_t: Optional[float] = None
        self._last_step_wall = time.monotonic()
        self._held_for_goal = False
        self._last_inputs = None
        self._batch: Optional[SampleBatch] = None   # sample trigger, own process: one drain's inputs
        self._last_out = None            # (CycleCommand, WeldCommand) of the last step, for a lost answer
        self._fb_gate = RateGate(1.0 / g('feedback_rate_hz').value)     # the action feedback's rate
        self._fb_backlog: list = []       # feedback of a started cycle before its execute task ran
        self._joint_index: dict = {}
        self.last_rejection = ''
        self.rejections = 0
        self._checks_now: Optional[str] = None        # idle: 'checks' of the latest step
        self._checks_changed = False                  # ... changed since the status said it
        self._status_wall = -math.inf                 # when it was published (steady)
        self._pass_said = False                       # a 'pass' published since start-up / the last goal
        self.last_outcome = ''
        self.last_reason = ''
        self.records_dir = os.path.expanduser(g('records_dir').value) if g('records_dir').value else ''
        self.record_write_period_s = g('record_write_period_s').value
        self.record: Optional[wrec.RecordBuilder] = None     # the running (or last) cycle's record
        self._record_file: Optional[wrec.RecordFile] = None
        self._record_written = -math.inf                     # steady time of the last write
        self._record_errors = 0
        self._record_error = ''
        # the step's read-back and E_T as values (a publisher may refill its message object)
        self._iv = (False, math.nan, math.nan)
        self._e = (math.nan, math.nan, math.nan)

        q = topics.QOS_DEPTH
        self._cycle_pub = self.create_publisher(CycleCommand, topics.local(topics.CYCLE), q)
        self._weld_pub = self.create_publisher(WeldCommand, topics.local(topics.WELD_COMMAND), q)
        # one message of each, refilled every step (a rosidl constructor costs ~8 us, a field set ~0.1):
        # publish serialises (DDS) or copies (the composed process's bus) at once
        self._m_cycle, self._m_weld = CycleCommand(), WeldCommand()
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.local(topics.DIAGNOSTICS), q)
        latched = QoSProfile(depth=topics.WELD_RECORD_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)
        self._record_pub = self.create_publisher(WeldRecordInfo, topics.local(topics.WELD_RECORD), latched)
        m = self.monitor
        inp = self._input

        self._input_subs = []

        def sub(cls, topic, stream, fn):
            self._input_subs.append(
                self.create_subscription(cls, topics.local(topic), lambda msg: inp(stream, msg, fn), q))
        sub(TrackingError, topics.TRACKING_ERROR, 'tracking_error', self._on_tracking_error)
        sub(TouchSensorRaw, topics.TOUCH_SENSOR_RAW, 'touch_raw',
            lambda msg: m.touch_raw(_sec(msg.header.stamp), _Reading(msg)))
        sub(JointState, topics.JOINT_STATES, 'joints', self._on_joints)
        sub(WheelEncoders, topics.WHEEL_ENCODERS, 'encoders',
            lambda msg: m.wheel_encoders(_sec(msg.header.stamp), msg.valid))
        sub(JointVelocityCommand, topics.ARM_JOINT_VELOCITY_CMD, 'arm',
            lambda msg: m.command('arm', _sec(msg.header.stamp), msg.safe_stop))
        sub(WheelTorqueCommand, topics.BASE_WHEEL_TORQUE_CMD, 'platform',
            lambda msg: m.command('platform', _sec(msg.header.stamp), msg.safe_stop))
        sub(PlatformMotion, topics.PLATFORM_MOTION, 'motion',
            lambda msg: m.motion(_sec(msg.header.stamp), msg.v, msg.valid))
        sub(WeldState, topics.WELD_STATE, 'weld_state', self._on_weld_state)
        # the robot's and the shop's e-stop (either; latched for a late joiner), never held back for a step
        self._estops = EstopInputs(self, lambda msg, source: m.estop(self._estops.pressed))
        self._input_subs += self._estops.subscriptions
        self.action_name = self.resolve_topic_name(topics.local(topics.WELD_ACTION))
        self._server = ActionServer(self, Weld, topics.local(topics.WELD_ACTION), execute_callback=self._execute,
                                    goal_callback=self._on_goal, cancel_callback=self._on_cancel)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # sample: a silent touch sensor still steps (and aborts); synced: sim time stands still while the
        # sim is silent, and StepSync gives up on a lost input of t_k (a watchdog step would race it)
        self.create_timer(0.05, self._watchdog if self.sync is None else self._drain, clock=steady)
        self.create_timer(1.0, self._publish_status, clock=steady)
        self.create_timer(FLUSH_EVERY_S, self._flush_status, clock=steady)
        self.get_logger().info(f'serving {self.action_name}; schedules {", ".join(self.schedules)} from {path}')

    # --- its own process ----------------------------------------------------------------------------
    def spin_with(self, executor) -> None:
        """main()'s loop: the input streams (eight at the sensor rate, and the e-stops) from one reused
        wait set, their callbacks run here; every SPIN_EVERY_S the ready timers, then one executor turn
        (the action server, services). Why: the executor rebuilds its wait set over every entity (the
        action server's too) for each callback; for 800 input messages a second that was most of the
        supervisor's CPU (bench_hil: 39 % of a core in the busiest 3 s of a --hil weld, which saturated
        the 2-core machine and let a sensor stream pause past its timeout)."""
        from wmm_control.nodes.direct_wait import call_ready_timers, executor_baseline
        from wmm_control.nodes.common import running, spin_until_stopped
        if executor_baseline():
            spin_until_stopped(executor)
            return
        wait = self.direct_inputs()
        last = 0.0
        while running():
            self.drain_inputs(wait, 0.01)
            now = time.monotonic()
            if now - last >= SPIN_EVERY_S:
                last = now
                call_ready_timers((self,))
                executor.spin_once(timeout_sec=0.0)

    def destroy_node(self):
        """rclpy's destroy_node leaves the node's waitables: without this the Weld action server stayed
        discoverable in a process that outlives the node (a test process: the next tests' clients sent
        their goals to it and waited)."""
        server = getattr(self, '_server', None)   # None: the constructor refused a parameter first
        if server is not None:
            server.destroy()
        if getattr(self, 'record', None) is not None and self.record.outcome is None:
            # shut down mid-cycle: what was welded is written (INCOMPLETE: the cycle has not finished)
            self._write_record()
        return super().destroy_node()

    def direct_inputs(self):
        """The input streams' DirectWait; from now on (sample trigger) each drain's messages are
        applied after it, in stamp order (SampleBatch)."""
        from wmm_control.nodes.direct_wait import DirectWait
        if self.sync is None:
            self._batch = SampleBatch()
        return DirectWait(self, self._input_subs)

    def drain_inputs(self, wait, timeout_s: float) -> None:
        """One wait on the input streams: every queued message taken, then applied (and stepped)."""
        wait.wait(timeout_s)
        self._apply_batch()

    # --- parameters ---------------------------------------------------------------------------------
    def _refuse_changes(self, parameters) -> SetParametersResult:
        names = [p.name for p in parameters if p.name in PARAMS]
        if names:
            return SetParametersResult(successful=False,
                                       reason=f'{", ".join(names)}: read-only (restart the supervisor)')
        return SetParametersResult(successful=True)

    # --- inputs -------------------------------------------------------------------------------------
    def _input(self, stream: str, msg, fn) -> None:
        """sample: to the monitor at once (tracking_error also steps), or in its own process queued for
        the end of the drain (``_apply_batch``). synced: queued until its step."""
        if self.sync is None:
            if self._batch is not None:    # a drain of the wait set: applied in stamp order after it
                self._batch.add(stamp_ns(msg.header.stamp), lambda: fn(msg), step=stream == 'tracking_error')
                return
            fn(msg)
            if stream == 'tracking_error':
                self._step(_sec(msg.header.stamp), msg.header.stamp)
            return
        t = stamp_ns(msg.header.stamp)
        if (stream == 'tracking_error' and t == self.sync.last_step and self._last_out is not None
                and time.monotonic() - self._last_step_wall > self.sync.give_up_s):
            # the sim re-sent a set we answered long ago: our answer was lost (sent before its reader
            # had matched). The same answer again; a step is never computed twice.
            for pub, m in zip((self._cycle_pub, self._weld_pub), self._last_out):
                pub.publish(m)
            return
        self.sync.add(stream, t, lambda: fn(msg))
        self._drain()

    def _apply_batch(self) -> None:
        """sample, own process: the inputs of one drain in stamp order, each touch sample's step after
        every input stamped by then (SampleBatch says why)."""
        if self._batch is None or not len(self._batch):
            return
        for t, apply, step in self._batch.drain():
            apply()
            if step:
                self._step(t / NS, Time(sec=t // NS, nanosec=t % NS))

    def _drain(self) -> None:
        """synced: step every stamp whose inputs are all in (or given up on), in order."""
        while True:
            t = self.sync.next_step(time.monotonic())
            if t is None:
                return
            for fn in self.sync.take(t):
                fn()
            self._step(t / NS, Time(sec=t // NS, nanosec=t % NS))

    def _on_joints(self, msg) -> None:
        th, err = joint_positions(msg, self._joint_index)
        self.monitor.joint_states(_sec(msg.header.stamp), th if th is not None else (math.nan,) * 3)

    def _on_tracking_error(self, msg) -> None:
        self.monitor.tracking_error(_sec(msg.header.stamp), msg.e1, msg.e2, msg.e3, msg.valid)
        self._e = (float(msg.e1), float(msg.e2), float(msg.e3))

    def _on_weld_state(self, msg) -> None:
        self.monitor.weld_state(_sec(msg.header.stamp), msg.valid, msg.board_fault, msg.arc_established)
        ok = bool(msg.valid)
        self._iv = (bool(msg.arc_established) and ok, float(msg.current) if ok else math.nan,
                    float(msg.voltage) if ok else math.nan)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds / NS

    def _watchdog(self) -> None:
        """The touch sensor went silent during a goal: step at the ROS time (the stale check aborts)."""
        if self.cycle is None or self.cycle.done or self.cycle.phase == 'idle':
            return
        if time.monotonic() - self._last_step_wall < self.sensor_timeout_s:
            return
        t = self._now()
        if self._last_t is not None and t <= self._last_t:
            return                       # a stalled sim clock: nothing can be stale in sim time
        self._step(t, self.get_clock().now().to_msg())

    # --- the step -----------------------------------------------------------------------------------
    def _step(self, t: float, stamp) -> None:
        if self._last_t is not None and t < self._last_t:
            return                       # an older sample: the cycle only moves forward
        self._last_t = t
        self._last_step_wall = time.monotonic()
        c = self.cycle
        enable, v_r, phase, gas, arc, checks = False, 0.0, 'idle', False, False, ''
        if c is not None and c.phase not in ('idle',) and not (c.done and self._done is None):
            self.monitor.reference_distance = c.s_ref      # the torch tracks the reference along the seam
            inputs = self.monitor.inputs(t, self._cancel)
            out = c.step(inputs) if not c.done else c.output
            self._last_inputs = inputs
            enable, v_r, phase, gas, arc = out.enable, out.v_r, out.phase, out.gas_on, out.arc_on
            self._record_step(t, stamp, out)
            self._feedback(t, inputs)
            self._checks_now, self._checks_changed = None, False   # a goal's status says its phase
            if out.done and self._done is not None and not self._done.done():
                self._finish()
        else:     # idle: what a goal's checks would say now (the lockstep sim holds only once they pass)
            checks = check_reason(self.monitor.inputs(t))
            if (checks or 'pass') != self._checks_now:
                self._checks_now, self._checks_changed = checks or 'pass', True
            self._flush_status()
        # synced: the lockstep sim holds sim time after an idle step whose checks pass, until a goal executes
        self._held_for_goal = self.sync is not None and not checks and phase == 'idle'
        cmd, wc = self._m_cycle, self._m_weld
        cmd.enable, cmd.cycle_id, cmd.v_r, cmd.phase, cmd.checks = enable, self.cycle_id, float(v_r), phase, checks
        if c is not None:          # the limits the weld driver's arc interlock applies to this cycle
            cmd.post_flow_s, cmd.max_standstill_s = c.schedule.post_flow_s, c.schedule.max_standstill_s
        cmd.header.stamp = stamp
        wc.gas_on, wc.arc_on = gas, arc
        if c is not None:          # the procedure's setpoints go with every command of its cycle
            wc.current_setpoint, wc.voltage_setpoint = c.schedule.current_setpoint, c.schedule.voltage_setpoint
        wc.header.stamp = stamp
        # the cycle first: the weld driver strikes only in an arc phase of the cycle it has seen
        self._cycle_pub.publish(cmd)
        self._weld_pub.publish(wc)
        self._last_out = (cmd, wc)

    def _feedback(self, t: float, inputs) -> None:
        phase = self.cycle.phase
        wall = time.monotonic()
        if not self._fb_gate.due(phase, t, wall):     # feedback_rate_hz in ROS and wall time (RateGate)
            return
        # only when a feedback is due: is_active takes the goal handle's lock and asks rcl (~3 us, every step)
        gh = self._goal_handle
        if gh is not None and not gh.is_active:
            return
        if phase != self._fb_gate.key:
            self.get_logger().info(f'cycle {self.cycle_id}: {phase}')
            self._set_dirty()
        self._fb_gate.mark(phase, t, wall)
        fb = Weld.Feedback(**feedback_fields(self.cycle, inputs))
        if gh is None:           # the cycle started at acceptance; the execute task has not run yet:
            self._fb_backlog.append(fb)     # _execute sends these first, so no phase is missing
            return
        gh.publish_feedback(fb)

    # --- the weld record ----------------------------------------------------------------------------
    def _open_record(self) -> None:
        """The accepted goal's record: its builder, its file (records_dir), announced as running."""
        from datetime import datetime, timezone
        c = self.cycle
        start = datetime.now(timezone.utc)
        name = wrec.record_name(self.get_namespace(), start, self.cycle_id)
        meta = {'name': name, 'robot': self.get_namespace().strip('/'), 'cycle_id': self.cycle_id,
                'date': start.isoformat(timespec='seconds'), 'goal_length_m': c.goal.length}
        self.record = wrec.RecordBuilder(wrec.Procedure.from_schedule(c.schedule), c.goal.travel_speed, meta)
        self._record_file = None
        if self.records_dir:
            try:
                self._record_file = wrec.RecordFile(self.records_dir, name)
            except OSError as exc:
                self._record_failed(exc)
        self._record_written = -math.inf
        self._announce(None)

    def _record_step(self, t: float, stamp, out) -> None:
        r = self.record
        if r is None or r.outcome is not None:
            return
        est, i, u = self._iv
        e1, e2, e3 = self._e
        r.add(wrec.StepSample(t, out.phase, float(out.v_r), est, i, u, e1, e2, e3))
        if time.monotonic() - self._record_written >= self.record_write_period_s:
            self._write_record()

    def _write_record(self) -> None:
        self._record_written = time.monotonic()
        f = self._record_file
        if f is None:
            return
        try:
            f.write(self.record.to_json())
        except OSError as exc:
            self._record_failed(exc)

    def _record_failed(self, exc) -> None:
        """A record that cannot be written is an ERROR on /diagnostics, never a stop of the weld."""
        self._record_errors += 1
        self._record_error = f'weld record not written ({self.records_dir}): {exc}'
        self.get_logger().error(self._record_error)
        self._record_file = None

    def _announce(self, stamp) -> None:
        import json
        r = self.record
        d = r.to_dict(with_rows=False)
        m = WeldRecordInfo()
        if stamp is not None:
            m.header.stamp = stamp
        m.cycle_id = int(r.meta['cycle_id'])
        m.name = r.meta['name']
        m.path = str(self._record_file.path) if self._record_file is not None else ''
        m.done = r.outcome is not None
        m.outcome, m.reason = r.outcome or '', r.reason
        m.verdict = d['verdict']
        m.heat_input_mean = r.mean_heat_input
        fl = d['flagged']
        m.flagged_quantity = [f['quantity'] for f in fl]
        m.flagged_start_m = [float(f['start_m']) for f in fl]
        m.flagged_end_m = [float(f['end_m']) for f in fl]
        m.flagged_worst = [float(f['worst']) for f in fl]
        m.travel_speed = r.travel_speed
        m.procedure = json.dumps(r.procedure.to_dict(), sort_keys=True)
        m.meta = json.dumps(r.meta, sort_keys=True)
        self._record_pub.publish(m)

    def _close_record(self, outcome: Optional[str], reason: str) -> None:
        r = self.record
        if r is None or r.outcome is not None:
            return
        r.finish(outcome, reason)
        self._write_record()
        self._announce(self._last_stamp())
        d = r.to_dict(with_rows=False)
        text = f'cycle {self.cycle_id}: weld record {r.meta["name"]}: {d["verdict"]} ({d["verdict_reason"]})'
        for f in d['flagged']:
            text += f'; {f["quantity"]} {f["start_m"]:.4f}-{f["end_m"]:.4f} m worst {f["worst"]:g}'
        self.get_logger().info(text)

    def _last_stamp(self):
        t = self._last_t if self._last_t is not None else self._now()
        ns = int(round(t * NS))
        return Time(sec=ns // NS, nanosec=ns % NS)

    def _finish(self) -> None:
        res = self.cycle.result()
        self.last_outcome = OUTCOME_NAMES.get(res.outcome, '?')
        self.last_reason = res.reason
        self._close_record(self.last_outcome if res.outcome is not None else None, res.reason)
        text = (f'cycle {self.cycle_id}: {self.last_outcome}: {res.reason} (welded {res.distance:.4f} m in '
                f'{res.duration:.2f} s, e2_rms {res.e2_rms * 1e3:.3f} mm)')
        if res.restart_strikes:
            text += f'; arc restarts {res.restarts} (strikes {res.restart_strikes}): ' + (', '.join(
                f'lost at {a:.4f} m, re-struck at {b:.4f} m' for a, b in res.restart_zones) or 'none re-struck')
        if res.outcome == ABORTED:      # (rclpy: one severity per call site)
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)
        self._done.set_result(res)
        self._publish_status()

    # --- the action ---------------------------------------------------------------------------------
    def _reject(self, reason: str) -> GoalResponse:
        self.last_rejection = reason
        self.rejections += 1
        self.get_logger().warning(f'weld goal rejected: {reason}')
        self._publish_status()
        return GoalResponse.REJECT

    def _on_goal(self, request) -> GoalResponse:
        if self.cycle is not None and not self.cycle.done:
            return self._reject(f'a weld is running (cycle {self.cycle_id}, phase {self.cycle.phase})')
        try:
            schedule = ws.select(self.schedules, request.schedule)
            goal = resolve_goal(request.travel_speed, request.length, schedule, self.v_R)
        except (ws.ScheduleError, GoalError) as exc:
            return self._reject(str(exc))
        # now, not the last sample's stamp: a sensor that went silent must look stale
        t = max(self._now(), self._last_t if self._last_t is not None else -math.inf)
        # the checks name a stale sensor; on a frozen clock they pass, and the steady clock says it
        reason = check_reason(self.monitor.inputs(t)) or self._stalled()
        if reason:
            return self._reject(reason)
        self.cycle = WeldCycle(schedule, goal)      # reserved now: a second goal is refused at once
        self.last_rejection = ''
        self._begin()
        return GoalResponse.ACCEPT

    def _stalled(self) -> str:
        """Why a goal accepted now would never step ('' = it would): the sensors' stamps (and so the ROS
        clock of a sim) judged on the steady clock. A stamp-based check alone cannot see this: on a frozen
        /clock the last sample always looks fresh. The lockstep sim holds sim time at a step whose checks
        passed, until a goal executes: that step is the last one, and the hold is not a stall."""
        if self._held_for_goal:
            return ''
        idle = time.monotonic() - self._last_step_wall
        limit = self.get_parameter('stalled_after_s').value
        if idle <= limit:
            return ''
        return (f'the graph stands still: no sensor set for {idle:.1f} s of wall time (limit stalled_after_s '
                f'{limit:g} s); the robot\'s sensors or the sim\'s clock are not advancing')

    def _begin(self) -> None:
        """Start the accepted goal's cycle at the last step's stamp, here in the goal callback and not in
        the execute task: the lockstep sim goes on once the status says EXECUTING, and the task may run
        after the next steps (its own process drains the inputs outside the executor), which made the
        cycle start a few steps later in one deployment than in the other."""
        self.cycle_id += 1
        self._cancel = False
        self._pass_said = False          # the pass after this goal is said at once too
        self._fb_gate.reset()
        self._fb_backlog = []
        self.monitor.reset()
        self._done = Future()
        t0 = self._last_t if self._last_t is not None else self._now()
        self.cycle.start(t0)
        self._open_record()
        self.get_logger().info(f'cycle {self.cycle_id}: accepted (speed {self.cycle.goal.travel_speed * 1e3:g} '
                               f'mm/s, length {self.cycle.goal.length:g} m, schedule {self.cycle.schedule.name})')

    def _on_cancel(self, goal_handle) -> CancelResponse:
        self._cancel = True
        self.get_logger().info(f'cycle {self.cycle_id}: cancel requested (controlled stop)')
        return CancelResponse.ACCEPT

    async def _execute(self, goal_handle):
        self._goal_handle = goal_handle              # the cycle started at acceptance (_begin)
        for fb in self._fb_backlog:
            goal_handle.publish_feedback(fb)
        self._fb_backlog = []
        res = await self._done
        result = Weld.Result(outcome=int(res.outcome), reason=res.reason, distance=float(res.distance),
                             duration=float(res.duration), e2_rms=float(res.e2_rms))
        r = self.record
        if r is not None:
            result.verdict = r.verdict()[0]
            result.heat_input_mean = float(r.mean_heat_input)
            result.record = r.meta['name'] if self._record_file is not None else ''
        result.restarts = int(res.restarts)
        result.restart_lost_at = [float(a) for a, _ in res.restart_zones]
        result.restart_restruck_at = [float(b) for _, b in res.restart_zones]
        if res.outcome == COMPLETED:
            goal_handle.succeed()
        elif res.outcome == CANCELLED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        self._goal_handle = None
        self._done = None
        return result

    # --- diagnostics --------------------------------------------------------------------------------
    def _set_dirty(self) -> None:
        self._publish_status()

    def _flush_status(self) -> None:
        """Idle: publish the status as soon as the goal checks changed (an operator, run_sim's too, waits
        for 'checks: pass'; the lockstep sim holds at t_1 meanwhile), not at the next 1 Hz one. Called
        by each step and by a timer, since a held sim steps no more."""
        if not self._checks_changed:
            return
        passed = self._checks_now == 'pass'
        if (passed and not self._pass_said) or time.monotonic() - self._status_wall >= STATUS_ON_CHANGE_MIN_S:
            self._checks_changed = False
            self._pass_said = self._pass_said or passed
            self._publish_status('' if passed else self._checks_now)

    def _publish_status(self, checks: Optional[str] = None) -> None:
        """The weld cycle's status on /diagnostics (1 Hz, and at once on a phase or checks change);
        ``checks``: the step's own check_reason (None: evaluated here)."""
        c = self.cycle
        phase = c.phase if c is not None else 'idle'
        running = c is not None and not c.done and phase != 'idle'
        if running:
            level, message = OK, f'welding: {phase}'
            if c.recovery_step:          # arc_recovery: which step (stop, back, still, pre_flow, strike)
                message += f' ({c.recovery_step})'
        elif self.last_outcome == 'ABORTED':
            level, message = ERROR, f'last weld aborted: {self.last_reason}'
        elif self.last_rejection:
            level, message = WARN, f'goal rejected: {self.last_rejection}'
        else:
            level, message = OK, 'idle' + (f' (last weld {self.last_outcome}: {self.last_reason})'
                                           if self.last_outcome else '')
        st = DiagnosticStatus(level=level, name=f'{self.get_name()}: weld cycle', message=message,
                              hardware_id='wmm')
        # before any sample too: the sensors are stale then, and an e-stop already pressed shows
        if checks is None:
            checks = check_reason(self.monitor.inputs(max(self._now(), self._last_t if self._last_t is not None
                                                          else -math.inf)))
        values = [('phase', phase), ('checks', checks or 'pass'), ('cycle_id', str(self.cycle_id)),
                  ('last_outcome', self.last_outcome),
                  ('last_reason', self.last_reason), ('last_rejection', self.last_rejection),
                  ('rejections', str(self.rejections)), ('action', self.action_name),
                  ('arc_restarts', str(c.restarts if c is not None else 0))]
        if self.sync is not None:       # synced: steps taken with an input given up on (lost or late)
            values.append(('inputs_given_up', str(self.sync.gave_up)))
        if self.record is not None:
            values.append(('record', self.record.meta['name']))
        if self._record_errors:
            st.level, st.message = ERROR, self._record_error
            values.append(('record_errors', str(self._record_errors)))
        st.values = [KeyValue(key=k, value=v) for k, v in values]
        self._status_wall = time.monotonic()
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)


def main(argv=None) -> int:
    return run(WeldSupervisorNode, argv, choose_executor=False)


if __name__ == '__main__':
    sys.exit(main())
