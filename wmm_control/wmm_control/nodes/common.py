"""Glue shared by the two controller nodes: parameters, lockstep/timer triggering, safety, diagnostics.

No control maths lives here (that is ``wmm_control.manipulator_controller``, ``sliding_mode``,
``estimation``). :class:`ControllerNode` owns

- the parameters: ``profile`` (read-only, selects the defaults), every flat profile parameter of
  ``params.profile_to_parameters`` declared from ``params.PARAMETER_SPECS`` (typed, ranged, described),
  ``control_rate_hz``, ``trigger``, ``input_timeout_s``, ``executor``; run-time changes are validated
  through ``params.profile_from_parameters`` and either refused with a reason or rebuild the maths;
- triggering: ``synced`` (lockstep, doc/ARCHITECTURE.md: compute once per sensor stamp t_k when every
  sensor is stamped t_k and the other controller's feedback is stamped t_{k-1}) or ``timer``;
- safety (doc/ARCHITECTURE.md, "Safety contract"): stale/missing inputs, the other controller's
  ``safe_stop`` (followed, not latched), e-stop latch (also from a transient-local publisher to a late
  joiner; optional heartbeat), the fault latch (after the first good step of a run, any own fault keeps
  the commands at zero until ``~/estop_reset`` or a new ``CycleCommand.cycle_id``), the resume ramp
  (``wmm_control.resume``), the weld-cycle gate (``require_cycle``); the subclass validates message
  contents and publishes zero commands with ``safe_stop`` on any fault;
- ``/diagnostics`` at 1 Hz (steady clock, so a stalled sim clock still reports) and on state change.

Subclasses set ``SENSORS`` / ``FEEDBACK`` and implement :meth:`build`, :meth:`control_step`,
:meth:`reset_maths`, :meth:`status_values`.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import re
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, \
    SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException, \
    ParameterException
from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from wmm_msgs.msg import CycleCommand

from wmm_control import params as wparams
from wmm_control import topics
from wmm_control.exit_deadline import owns_process, teardown_deadline
from wmm_control.interrupts import StopRequest
from wmm_control.nodes.specs import EXECUTORS, TRIGGERS
from wmm_control.nodes.estop_inputs import EstopInputs
from wmm_control.resume import ResumeRamp

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
_LEVEL_NAME = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}
NS = 1_000_000_000
REFUSED_STATUS = 2          # the exit status of an executable that refused its parameters
JOINT_LIST = list(topics.JOINT_NAMES)
ESTOP_FAULT = 'e-stop latched (reset: ros2 run wmm_control estop_reset)'
RESET_HINT = 'reset: ros2 run wmm_control estop_reset'
HEARTBEAT_RANGE = (0.01, 60.0)
DEFAULT_HEARTBEAT_S = 0.5

# Node-level parameters: name -> (default, description, (min, max) or choices)
RATE_RANGE = (50.0, 1000.0)
TIMEOUT_RANGE = (0.001, 60.0)
DEFAULT_RATE_HZ = 100.0
DEFAULT_TIMEOUT_S = 0.1
DEFAULT_EXECUTOR = 'events'


_NUMBER = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|nan|inf')


def _kind(message: str) -> str:
    """A status message without its numbers: a change of kind is a state change, new values are not."""
    return _NUMBER.sub('#', message)


# Synced lockstep: the sim sends t_k+1 only once both controllers answered t_k, so the other node's
# answer is at most one step ahead of our newest sensor stamp; one this far ahead is from an old run
OLD_RUN_FEEDBACK_S = 1.0


class ConfigError(Exception):
    """A parameter given at start is unusable; main() prints it as one line and exits non-zero."""


#: SIGINT/SIGTERM of this executable, recorded (wmm_control.interrupts.StopRequest; see init_ros)
STOP = StopRequest()


def init_ros(args=None) -> None:
    """``rclpy.init`` for an executable's main(): SIGINT and SIGTERM only request the stop
    (:data:`STOP`), which the main loop reads (:func:`running`), then it destroys its nodes and shuts
    the context down itself; rclpy's handler, which shuts the context down under a running callback,
    is not installed. A main() called in another process (a test) keeps rclpy's handler."""
    from rclpy.signals import SignalHandlerOptions
    if not owns_process():
        rclpy.init(args=args)
        return
    STOP.install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)


def running() -> bool:
    """The main loop goes on: the context is valid and no stop was requested."""
    return rclpy.ok() and not STOP.requested


def spin_until_stopped(executor, timeout_s: float = 0.2) -> None:
    """``executor.spin()`` that ends on a stop request (one turn at most ``timeout_s`` later)."""
    while running():
        executor.spin_once(timeout_sec=timeout_s)


def shutdown_executor(executor) -> None:
    """Before the nodes are destroyed: an rclpy 7.1 executor keeps its last wait set's entity handles
    until it is shut down, and a node destroyed under it keeps its DDS endpoints until the interpreter's
    exit collects them (wmm_sim.composed.ComposedGraph.destroy)."""
    if executor is not None:
        try:
            executor.shutdown(timeout_sec=1.0)
        except Exception:  # noqa: BLE001 - a context already shut down: nothing left to drop
            pass


def shutdown_in_progress(wait_s: float = 1.0) -> bool:
    """True when rclpy's context is shutting down (SIGINT/SIGTERM), waiting up to ``wait_s`` for it.

    rclpy 7.1.6's EventsExecutor.spin_once can raise a pybind11 conversion RuntimeError while the
    signal handler shuts the context down -- that is the shutdown we asked for, not a crash -- and the
    error can come just BEFORE rclpy.ok() turns false, so give the shutdown a moment to complete.
    """
    if STOP.requested:
        return True
    deadline = time.monotonic() + wait_s
    while rclpy.ok() and time.monotonic() < deadline:
        time.sleep(0.01)
    return not rclpy.ok()


@contextlib.contextmanager
def shutdown_is_normal():
    """Around a node's construction and spin: SIGINT/SIGTERM ending them is a normal end, not an error.

    Besides KeyboardInterrupt and ExternalShutdownException, a spin iteration (or a create_*) that
    starts while the signal handler shuts the context down fails with a RuntimeError (RCLError 'context
    is not valid' building its wait set, seen under SIGTERM in a fresh-clone make test; rclpy 7.1.6's
    EventsExecutor, a pybind11 conversion error): the same shutdown (see :func:`shutdown_in_progress`).
    Any other error is raised.
    """
    from rclpy.executors import ExternalShutdownException
    try:
        yield
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if not shutdown_in_progress():
            raise


def build_node(cls, *args, **kwargs):
    """``cls(*args, **kwargs)``, except that a node whose constructor raises (a refused parameter, a
    signal) is destroyed before the error goes on.

    Its parameter services, /rosout and parameter-event publishers already exist then; left to the
    garbage collector they would be torn down after ``rclpy.shutdown()``, in no particular order, the
    lazy teardown rclpy itself calls a possible hang (``Node.destroy_node``: "destroy dependent items
    eagerly", ros2/build_cop#248; ros2/launch#124). A bad-parameter start hung past 60 s once in CI.
    In an executable, that teardown gets the exit deadline of :mod:`wmm_control.exit_deadline` (a
    refusal's status 2, an interrupt's 0): Fast DDS can livelock deleting the participant.
    """
    node = cls.__new__(cls)
    try:
        node.__init__(*args, **kwargs)
    except BaseException as exc:
        interrupted = isinstance(exc, (KeyboardInterrupt, SystemExit)) or not running()
        teardown_deadline(0 if interrupted else REFUSED_STATUS)
        try:
            node.destroy_node()
        except Exception:  # noqa: BLE001 - Node.__init__ itself failed: nothing to destroy
            pass
        raise
    return node


def stamp_ns(stamp) -> int:
    return stamp.sec * NS + stamp.nanosec


def finite(*values: float) -> bool:
    for v in values:
        if not math.isfinite(v):
            return False
    return True


def joint_positions(msg, index_cache: dict) -> Tuple[Optional[Tuple[float, float, float]], Optional[str]]:
    """(th1, th2, th3) from a sensor_msgs/JointState by name (fast path: names in contract order)."""
    names = msg.name
    pos = msg.position
    if names == JOINT_LIST:
        if len(pos) < 3:
            return None, f'{topics.JOINT_STATES}: {len(pos)} positions for 3 joints'
        return (pos[0], pos[1], pos[2]), None
    key = tuple(names)
    idx = index_cache.get(key)
    if idx is None:
        missing = [n for n in JOINT_LIST if n not in names]
        if missing:
            return None, f'{topics.JOINT_STATES}: no joint(s) {", ".join(missing)} (names {list(names)})'
        idx = index_cache[key] = tuple(names.index(n) for n in JOINT_LIST)
    if len(pos) != len(names):
        return None, f'{topics.JOINT_STATES}: {len(pos)} positions for {len(names)} names'
    return (pos[idx[0]], pos[idx[1]], pos[idx[2]]), None


def _spec_field(spec, field: str, default=None):
    if isinstance(spec, dict):
        return spec.get(field, default)
    return getattr(spec, field, default)


def descriptor_for(name: str, value, spec=None, read_only: bool = False) -> ParameterDescriptor:
    """ParameterDescriptor with type from ``value``, description/unit/range from a PARAMETER_SPECS entry."""
    d = ParameterDescriptor(name=name, read_only=read_only)
    desc = _spec_field(spec, 'description', '') if spec is not None else ''
    unit = _spec_field(spec, 'unit', '') if spec is not None else ''
    d.description = f'{desc} [{unit}]' if unit else (desc or name)
    lo = _spec_field(spec, 'min') if spec is not None else None
    hi = _spec_field(spec, 'max') if spec is not None else None
    if isinstance(value, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(value, int):
        d.type = ParameterType.PARAMETER_INTEGER
        if lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
    elif isinstance(value, float):
        d.type = ParameterType.PARAMETER_DOUBLE
        if lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi):
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        if lo is not None or hi is not None:
            d.additional_constraints = f'range [{lo}, {hi}]'
    elif isinstance(value, str):
        d.type = ParameterType.PARAMETER_STRING
    elif isinstance(value, (list, tuple)) and all(isinstance(v, float) for v in value):
        d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    return d


class _Pending:
    """Sensor messages collected for one stamp t_k (synced mode)."""

    __slots__ = ('msgs', 'count', 'since', 'complete_at', 'resent')

    def __init__(self, n: int):
        self.msgs: List[object] = [None] * n
        self.count = 0
        self.since = time.monotonic()
        self.complete_at: Optional[float] = None   # wall time the last sensor of the set arrived
        self.resent = False                         # a sensor of the set arrived again (sender re-sent)


class ControllerNode(Node):
    """Base of both controller nodes (see module docstring)."""

    #: (topic, message class) of each required sensor input, in the order control_step receives them
    SENSORS: Sequence[Tuple[str, type]] = ()
    #: (topic, message class) of the other controller's output fed back into this one (Fig. 8)
    FEEDBACK: Tuple[str, type] = ('', object)

    def __init__(self, node_name: str, executor_default: str = DEFAULT_EXECUTOR, **kwargs):
        super().__init__(node_name, **kwargs)
        self._declare_all(executor_default)
        self._n = len(self.SENSORS)
        self._estop = False
        self._estop_heard: Optional[float] = None   # steady time of the newest /wmm/estop message
        self._estop_since = time.monotonic()
        self._latched: Optional[str] = None      # the fault that latched the commands at zero
        self._armed = False                      # a good step happened in this run: faults latch
        self._follow: Optional[str] = None       # this step stops only because the other controller does
        self._cycle: Dict[int, object] = {}      # synced: CycleCommand by stamp
        self._latest_cycle = None
        self._cycle_id: Optional[int] = None     # cycle_id of the newest enabled cycle we ran
        self._last_cycle: Optional[int] = None   # synced: newest CycleCommand stamp received
        self._cycle_enabled = False              # the last CycleCommand used enabled motion
        self._idle = False
        self.cycle = None                        # the CycleCommand governing this step (require_cycle)
        self._level: Optional[bytes] = None
        self._message = ''
        self._faulted = True          # so the first good step counts as a recovery (resets nothing)
        self.steps = 0
        self.safe_steps = 0
        self.last_stamp_ns: Optional[int] = None
        # synced bookkeeping
        self._pending: Dict[int, _Pending] = {}
        self._fb: Dict[int, object] = {}
        self._prev: Optional[int] = None        # last computed stamp t_{k-1}
        self._epoch: Optional[int] = None       # first stamp after (re)start: 'never received' ages from it
        self._newest: Optional[int] = None      # newest sensor stamp seen
        self._last_sensor: List[Optional[int]] = [None] * self._n
        self._last_fb: Optional[int] = None
        # timer bookkeeping
        self._latest: List[object] = [None] * self._n
        self._latest_fb = None
        self._last_tick_ns: Optional[int] = None
        self._control_timer = None

        self.build(self.profile)
        self.ramp = ResumeRamp(self.profile.safety.resume_ramp_s)
        qos = topics.QOS_DEPTH
        self._input_subs = [self.create_subscription(cls, topics.local(topic), self._sensor_callback(i), qos)
                            for i, (topic, cls) in enumerate(self.SENSORS)]
        fb_topic, fb_cls = self.FEEDBACK
        self._input_subs.append(self.create_subscription(fb_cls, topics.local(fb_topic), self._on_feedback, qos))
        # the robot's own e-stop and the shop-wide one (global): either latches
        self._estops = EstopInputs(self, self._on_estop)
        self.create_subscription(CycleCommand, topics.local(topics.CYCLE), self._on_cycle, qos)
        self.create_service(Trigger, topics.ESTOP_RESET, self._on_estop_reset)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.local(topics.DIAGNOSTICS), qos)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._supervisor_ticks = 0
        self._last_step_wall: Optional[float] = None
        self._diag_dirty = False
        self._last_diag = 0.0
        self.create_timer(0.2, self._supervise, clock=steady)
        self._apply_trigger()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_pre_set_parameters_callback(self._report_descriptor_refusals)
        self._set_status(WARN, 'waiting for inputs')

    # ------------------------------------------------------------------ parameters
    def _declare_all(self, executor_default: str) -> None:
        try:
            name = self.declare_parameter(
                'profile', 'production', descriptor_for('profile', 'production', {
                    'description': 'control profile whose values are the defaults: ' + ', '.join(
                        sorted(wparams.PROFILES))}, read_only=True)).value
            try:
                base = wparams.load_profile(name)
            except (KeyError, ValueError) as exc:
                raise ConfigError(f'parameter profile = {name!r}: unknown profile, choose one of '
                                  f'{sorted(wparams.PROFILES)} ({exc})') from None
            self.profile_name = name
            self._base = base
            flat = wparams.profile_to_parameters(base)
            specs = getattr(wparams, 'PARAMETER_SPECS', {})
            values = {}
            for key, default in flat.items():
                values[key] = self.declare_parameter(
                    key, default, descriptor_for(key, default, specs.get(key))).value
            try:
                self.profile = wparams.profile_from_parameters(values, base)
            except (ValueError, TypeError) as exc:
                raise ConfigError(f'bad parameter: {exc}') from None
            self._flat = values
            self.control_rate_hz = self._declare_node_param(
                'control_rate_hz', DEFAULT_RATE_HZ, 'control rate in timer mode; first-step dt in synced mode',
                'Hz', RATE_RANGE)
            self.trigger = self._declare_node_param(
                'trigger', 'timer', "'timer': compute at control_rate_hz from the latest inputs; 'synced': "
                'lockstep, once per sensor stamp (doc/ARCHITECTURE.md)', '', None)
            if self.trigger not in TRIGGERS:
                raise ConfigError(f'parameter trigger = {self.trigger!r}: must be one of {list(TRIGGERS)}')
            self.input_timeout_s = self._declare_node_param(
                'input_timeout_s', DEFAULT_TIMEOUT_S, 'an input older than this is stale -> safe stop',
                's', TIMEOUT_RANGE)
            self.require_cycle = self._declare_node_param(
                'require_cycle', False, 'true: move only while /wmm/cycle (CycleCommand) enables it, with its '
                'v_r (robot, weld-cycle sim); false: the reference moves from t_0 at v_R', '', None,
                read_only=True)
            self.require_estop_heartbeat = self._declare_node_param(
                'require_estop_heartbeat', False, 'true: /wmm/estop must be published at least every '
                'estop_heartbeat_timeout_s (silence = pressed, latched)', '', None, read_only=True)
            self.estop_heartbeat_timeout_s = self._declare_node_param(
                'estop_heartbeat_timeout_s', DEFAULT_HEARTBEAT_S, 'silence on /wmm/estop longer than this is '
                'a pressed e-stop (with require_estop_heartbeat)', 's', HEARTBEAT_RANGE, read_only=True)
            self.executor_name = self._declare_node_param(
                'executor', executor_default, 'rclpy executor: ' + ' | '.join(EXECUTORS) + ' (read at start)',
                '', None, read_only=True)
            if self.executor_name not in EXECUTORS:
                raise ConfigError(f'parameter executor = {self.executor_name!r}: must be one of {list(EXECUTORS)}')
        except InvalidParameterTypeException as exc:
            raise ConfigError(f'bad parameter type: {exc} (write floats with a decimal point, e.g. 2.0)') from None
        except InvalidParameterValueException as exc:
            raise ConfigError(f'bad parameter value: {exc}') from None
        except ParameterException as exc:
            raise ConfigError(f'bad parameter: {exc}') from None

    def _declare_node_param(self, name, default, description, unit, rng, read_only=False):
        spec = {'description': description, 'unit': unit,
                'min': rng[0] if rng else None, 'max': rng[1] if rng else None}
        return self.declare_parameter(name, default, descriptor_for(name, default, spec, read_only)).value

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        """Validate a run-time change as a whole; refuse with a reason or apply (rebuilding the maths)."""
        flat = dict(self._flat)
        node_changes = {}
        for p in parameters:
            if p.name in flat:
                flat[p.name] = p.value
            elif p.name in ('control_rate_hz', 'trigger', 'input_timeout_s'):
                node_changes[p.name] = p.value
        if 'trigger' in node_changes and node_changes['trigger'] not in TRIGGERS:
            return self._refuse_parameters(f'trigger must be one of {list(TRIGGERS)}, got {node_changes["trigger"]!r}')
        for key, rng in (('control_rate_hz', RATE_RANGE), ('input_timeout_s', TIMEOUT_RANGE)):
            v = node_changes.get(key)
            if v is not None and not (isinstance(v, float) and rng[0] <= v <= rng[1]):
                return self._refuse_parameters(f'{key} must be in [{rng[0]}, {rng[1]}], got {v!r}')
        profile = None
        if flat != self._flat:
            try:
                profile = wparams.profile_from_parameters(flat, self._base)
            except (ValueError, TypeError) as exc:
                return self._refuse_parameters(str(exc))
        if profile is not None:
            self._flat = flat
            self.profile = profile
            self.build(profile)
            self.ramp = ResumeRamp(profile.safety.resume_ramp_s)
            self.get_logger().info('parameters changed: controller rebuilt')
        if node_changes:
            self.input_timeout_s = node_changes.get('input_timeout_s', self.input_timeout_s)
            old = (self.trigger, self.control_rate_hz)
            self.control_rate_hz = node_changes.get('control_rate_hz', self.control_rate_hz)
            self.trigger = node_changes.get('trigger', self.trigger)
            if (self.trigger, self.control_rate_hz) != old:
                self._apply_trigger()
        return SetParametersResult(successful=True)

    def _report_descriptor_refusals(self, parameters):
        """rclpy refuses a wrong type or an out-of-range value by the descriptor before our callback
        runs: repeat its check here (pre-set, changes nothing) so that refusal is reported as well."""
        for p in parameters:
            try:
                res = self._apply_descriptor(p, check_read_only=True)
            except Exception:              # undeclared name etc.: rclpy answers it itself
                continue
            if not res.successful:
                self._refuse_parameters(res.reason)
                break
        return parameters

    def _refuse_parameters(self, reason: str) -> SetParametersResult:
        """A refused run-time change: the old values stay; the refusal is logged and sent as a WARN
        diagnostic once (the node's state is unchanged, so the next status report restores it)."""
        self.get_logger().warning(f'parameter change refused: {reason}')
        st = DiagnosticStatus(level=WARN, name=topics.diagnostic_name(self), message=f'parameter change refused: {reason}',
                              hardware_id='wmm')
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)
        return SetParametersResult(successful=False, reason=reason)

    def _apply_trigger(self) -> None:
        if self._control_timer is not None:
            self.destroy_timer(self._control_timer)
            self._control_timer = None
        self._restart()
        if self.trigger == 'timer':
            self._control_timer = self.create_timer(1.0 / self.control_rate_hz, self._on_tick)

    # ------------------------------------------------------------------ subclass interface
    def build(self, profile) -> None:
        """(Re)create the maths objects from ``profile``."""
        raise NotImplementedError

    def reset_maths(self) -> None:
        """Reset the maths' internal state (after a fault or a restart of the stamps)."""
        raise NotImplementedError

    def control_step(self, stamp, msgs: List[object], fb, dt: float, fault: Optional[str]) -> Tuple[bytes, str]:
        """Validate, compute and publish one step (zero commands with safe_stop if ``fault`` or bad input).

        Returns the diagnostic (level, message) of this step.
        """
        raise NotImplementedError

    def republish_last(self) -> None:
        """Publish the last step's outputs again, unchanged (their messages still hold its stamp)."""
        raise NotImplementedError

    def publish_safe(self, stamp) -> None:
        """Publish zero commands with safe_stop (used when control_step itself failed)."""
        raise NotImplementedError

    def status_values(self) -> List[Tuple[str, str]]:
        return []

    def feedback_stop(self, fb) -> Optional[str]:
        """Why the other controller's output ``fb`` says it is stopped (its ``safe_stop``), else None.

        This controller then stops too (zero command, safe_stop) but does not latch: it follows the
        other one, which holds the latch of its own fault."""
        return None

    def idle_step(self, stamp, msgs) -> None:
        """Publish a zero command without safe_stop (weld cycle disabled: 'idle', not a fault)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ inputs
    def _sensor_callback(self, i: int) -> Callable:
        def callback(msg):
            if self._control_timer is not None:
                self._latest[i] = msg
                return
            st = msg.header.stamp
            self._on_sensor(i, st.sec * NS + st.nanosec, msg)
        return callback

    def _on_sensor(self, i: int, t: int, msg) -> None:
        prev = self._prev
        if prev is not None and t <= prev:
            if t == prev or (t > self._epoch and prev - t <= self.input_timeout_s * NS):
                last = self._last_sensor[i]
                if last is None or t > last:   # (None: this input's first message came late)
                    self._last_sensor[i] = t   # late, but the input is alive
                if t == prev and self._last_step_wall is not None and (
                        time.monotonic() - self._last_step_wall > self.input_timeout_s):
                    # the sender re-sent a set we answered long ago: our answer was lost (e.g. sent
                    # before its reader had matched). Send the same answer again; never compute twice.
                    self.republish_last()
                return                     # a repeat of a computed stamp / a late message: once only
            self.get_logger().info(f'sensor stamps went back ({t / NS:.6f} s < {prev / NS:.6f} s): restart')
            self._restart(t)
        if self._epoch is None:
            self._epoch = t
        if self._newest is None or t > self._newest:
            self._newest = t
        last = self._last_sensor[i]
        if last is None or t > last:
            self._last_sensor[i] = t
        p = self._pending.get(t)
        if p is None:
            p = self._pending[t] = _Pending(self._n)
            if len(self._pending) > 64:    # an input that never completes a set: bound the memory
                del self._pending[min(self._pending)]
        if p.msgs[i] is None:
            p.count += 1
            if p.count == self._n:
                p.complete_at = time.monotonic()
        else:
            p.resent = True
        p.msgs[i] = msg
        self._drain()

    def _on_cycle(self, msg) -> None:
        if self._control_timer is not None:
            self._latest_cycle = msg
            return
        st = msg.header.stamp
        s = st.sec * NS + st.nanosec
        self._cycle[s] = msg
        if self._last_cycle is None or s > self._last_cycle:
            self._last_cycle = s
        if len(self._cycle) > 64:
            del self._cycle[min(self._cycle)]
        if self._pending:
            self._drain()

    def _cycle_wait(self, prev: Optional[int], newest: int, force: bool) -> bool:
        """Synced, require_cycle: wait for the CycleCommand stamped t_{k-1} as for feedback? (True:
        wait.) Not when none ever came (no supervisor: disabled at once), when a newer one came (lost),
        or when the newest is older than input_timeout_s of stamps (the supervisor went silent)."""
        if not self.require_cycle or prev is None or prev in self._cycle or force:
            return False
        last = self._last_cycle
        if last is None or last > prev:
            return False
        return newest - last <= int(self.input_timeout_s * NS)

    def _cycle_for(self, t: int):
        """(CycleCommand governing the step at ``t`` or None, why it is disabled or None).

        Missing/stale counts as disabled; the caller makes it a fault if the last one enabled motion."""
        if self._control_timer is None:             # lockstep: the one stamped t_{k-1}, like feedback
            prev = self._prev
            c = None if prev is None else self._cycle.get(prev)
            for k in [k for k in self._cycle if k < (prev if prev is not None else t)]:
                del self._cycle[k]
            if c is None:
                return None, ('no ' + topics.CYCLE + (' yet' if prev is None else f' stamped {prev / NS:.3f} s'))
            return c, None
        c = self._latest_cycle
        if c is None:
            return None, f'no {topics.CYCLE}'
        age = t - stamp_ns(c.header.stamp)
        if age > self.input_timeout_s * NS:
            return None, f'stale {topics.CYCLE} (age {age / NS:.3f} s)'
        return c, None

    def _on_feedback(self, msg) -> None:
        if self._control_timer is not None:
            self._latest_fb = msg
            return
        st = msg.header.stamp
        s = st.sec * NS + st.nanosec
        if self._newest is not None and s - self._newest > OLD_RUN_FEEDBACK_S * NS:
            # far ahead of every stamp of this run: the other node's answer to the run before our
            # restart, arriving late (it is in flight when the new run's first set comes). Taken as
            # feedback it made t_0's look lost: a safe stop at t_1 (replay_check, 1 of 25 replays)
            return
        self._fb[s] = msg
        if self._last_fb is None or s > self._last_fb:
            self._last_fb = s
        if len(self._fb) > 64:
            del self._fb[min(self._fb)]
        if self._pending:
            self._drain()

    def _drain(self, force_fault: Optional[str] = None) -> None:
        """Step the pending stamps in order while they are ready: every stamp gets exactly one answer
        (a node that skipped stamps would leave the other waiting for feedback that never comes)."""
        pending = self._pending
        while pending:
            t = min(pending) if len(pending) > 1 else next(iter(pending))
            if not self._try(t, pending[t], force_fault):
                return
            force_fault = None

    def _try(self, t: int, p: _Pending, force_fault: Optional[str] = None) -> bool:
        """Step t if its sensor set and the feedback stamped t_{k-1} are there, or will never be.

        A missing input is given up on (-> safe stop for t) only once a later stamp has arrived (the
        sensors moved on without it) and the input either already sent a later stamp (its message for
        t was lost) or has been silent for more than input_timeout_s of stamps. Until then it may be in
        flight and t waits: in lockstep the sim sends nothing later before our answer, so the outcome
        depends on the stamps only, never on arrival order. (A stalled lockstep is broken by the
        wall-clock supervisor.)
        """
        prev = self._prev
        if prev is None and p.count == self._n and force_fault is None and not self._t0_links_matched(p):
            return False                   # t_0 of a run: its answers must reach their readers (below)
        fb = None if prev is None else self._fb.get(prev)
        newest = self._newest
        cycle_wait = self._cycle_wait(prev, newest, force_fault is not None)
        if p.count == self._n and (prev is None or fb is not None) and force_fault is None and not cycle_wait:
            self._synced_step(t, p, fb, None)
            return True
        # The feedback stamped t_{k-1} is given up on while t_k's sensors are complete (the sim sends
        # nothing later before our answer, so waiting would stall the lockstep forever) when either
        # - feedback newer than t_{k-1} arrived: the other node's writer is reliable and in order, so
        #   t_{k-1}'s message is lost for good (e.g. sent before the two nodes had matched), or
        # - the sender re-sent t_k's set more than input_timeout_s (wall) after it was complete: both
        #   nodes may be waiting for each other's lost t_{k-1} feedback.
        fb_lost = p.count == self._n and prev is not None and fb is None and (
            (self._last_fb is not None and self._last_fb > prev)
            or (p.resent and p.complete_at is not None
                and time.monotonic() - p.complete_at > self.input_timeout_s))
        if newest <= t and force_fault is None and not fb_lost:
            return False                   # nothing later yet: what is missing may be in flight
        if cycle_wait and p.count == self._n and fb is not None:
            return False                   # only the CycleCommand t_{k-1} is missing: still expected
        timeout = int(self.input_timeout_s * NS)
        faults = []
        lost = 0      # faults that are one message lost in transport while its input is alive
        for j in range(self._n):
            if p.msgs[j] is None:
                last = self._last_sensor[j]
                if last is not None and last > t:
                    faults.append(f'lost {self.SENSORS[j][0]} stamped {t / NS:.3f} s')
                    lost += 1
                    continue
                age = newest - (last if last is not None else self._epoch)
                if age <= timeout and force_fault is None:
                    return False           # still expected
                faults.append(f'stale {self.SENSORS[j][0]} (' + (
                    'no message' if last is None else f'newest {last / NS:.3f} s') + f' at t = {t / NS:.3f} s)')
        if prev is not None and fb is None:
            last = self._last_fb
            if last is not None and last > prev:
                faults.append(f'feedback {self.FEEDBACK[0]} stamped {prev / NS:.3f} s lost')
                lost += 1
            elif fb_lost:
                faults.append(f'feedback {self.FEEDBACK[0]} stamped {prev / NS:.3f} s lost (the sensor set '
                              f'was re-sent, nothing newer came)')
                lost += 1
            else:
                age = newest - (last if last is not None else self._epoch)
                if age <= timeout and force_fault is None:
                    return False
                faults.append(f'stale feedback {self.FEEDBACK[0]} (none stamped {prev / NS:.3f} s)')
        if force_fault:
            faults.append(force_fault)
        self._synced_step(t, p, fb, '; '.join(faults) if faults else None,
                          transient=bool(faults) and lost == len(faults))
        return True

    def _synced_step(self, t: int, p: _Pending, fb, fault: Optional[str], transient: bool = False) -> None:
        prev = self._prev
        dt = (t - prev) / NS if prev is not None else 1.0 / self.control_rate_hz
        stamp = next(m for m in p.msgs if m is not None).header.stamp
        self._step(t, stamp, p.msgs, fb, dt, fault, transient)
        self._prev = t
        del self._pending[t]
        if len(self._fb) > 1:
            for k in [k for k in self._fb if k < t]:
                del self._fb[k]

    def _on_tick(self) -> None:
        """Timer mode: one step from the latest inputs, each checked against input_timeout_s."""
        now_t = self.get_clock().now()
        now = now_t.nanoseconds
        timeout = int(self.input_timeout_s * NS)
        faults = []
        for j in range(self._n):
            m = self._latest[j]
            if m is None:
                faults.append(f'no message on {self.SENSORS[j][0]}')
            elif now - stamp_ns(m.header.stamp) > timeout:
                faults.append(f'stale {self.SENSORS[j][0]} (age {(now - stamp_ns(m.header.stamp)) / NS:.3f} s)')
        fb = self._latest_fb
        if fb is None:
            faults.append(f'no feedback on {self.FEEDBACK[0]}')
        elif now - stamp_ns(fb.header.stamp) > timeout:
            faults.append(f'stale feedback {self.FEEDBACK[0]} (age {(now - stamp_ns(fb.header.stamp)) / NS:.3f} s)')
        last = self._last_tick_ns
        period = 1.0 / self.control_rate_hz
        dt = period if last is None else min(max((now - last) / NS, 1e-6), 5.0 * period)
        self._last_tick_ns = now
        self._step(now, now_t.to_msg(), self._latest, fb, dt, '; '.join(faults) if faults else None)

    def _estop_silent(self) -> Optional[str]:
        """With require_estop_heartbeat: the silence on /wmm/estop that counts as a pressed e-stop."""
        if not self.require_estop_heartbeat:
            return None
        heard = self._estop_heard if self._estop_heard is not None else self._estop_since
        silent = time.monotonic() - heard
        if silent > self.estop_heartbeat_timeout_s:
            return (f'no e-stop heartbeat on {topics.ESTOP} for {silent:.3f} s (wall; '
                    f'estop_heartbeat_timeout_s = {self.estop_heartbeat_timeout_s:g} s): counts as pressed')
        return None

    def _step(self, t: int, stamp, msgs, fb, dt: float, fault: Optional[str], transient: bool = False) -> None:
        """One control step. ``transient``: ``fault`` is only messages of this stamp lost in transport
        while their inputs are alive (lockstep): a safe stop for this stamp that does not latch."""
        pre = fault
        silent = self._estop_silent()
        if silent and not self._estop:
            self._estop = True
            self.get_logger().error(silent)
        if self._estop:
            reason = ESTOP_FAULT if not silent else f'{ESTOP_FAULT}: {silent}'
            fault = reason if fault is None else f'{reason}; {fault}'
        cycle = None
        if self.require_cycle and fault is None:
            cycle, why = self._cycle_for(t)
            if cycle is None and self._cycle_enabled:
                # the gate went silent while it enabled motion: a fault, not an idle
                self._cycle_enabled = False
                fault = f'{why} while the weld cycle was enabled (weld_supervisor gone?)'
                why = None
            elif cycle is not None and not cycle.enable:
                why = f'{topics.CYCLE} enable = false (phase {cycle.phase!r})'
            self._cycle_enabled = cycle is not None and bool(cycle.enable)
            if cycle is not None and cycle.enable and self._latched is not None and (
                    self._cycle_id is None or cycle.cycle_id != self._cycle_id):
                self.get_logger().info(f'new cycle_id {cycle.cycle_id}: fault latch cleared ({self._latched})')
                self._latched = None                 # a new weld goal re-arms (shared design)
            if why is not None:
                self._idle_step(t, stamp, msgs, why)
                return
            if cycle is not None:
                self._cycle_id = cycle.cycle_id
        if fault is None and self._latched is not None:
            fault = f'latched: {self._latched} ({RESET_HINT})'
        follow = self.feedback_stop(fb) if (fault is None and fb is not None) else None
        self._follow = follow
        self._idle = False
        self.cycle = cycle
        try:
            level, message = self.control_step(stamp, msgs, fb, dt, fault if fault is not None else follow)
        except Exception as exc:  # a bug or an unforeseen input must stop the robot, not the node
            level, message = ERROR, f'internal error in control step: {exc!r}'
            try:
                self.publish_safe(stamp)
            except Exception as exc2:
                message += f'; zero command failed too: {exc2!r}'
        self.steps += 1
        self.last_stamp_ns = t
        self._last_step_wall = time.monotonic()
        if level == ERROR:
            self.safe_steps += 1
            if self._armed:
                self.ramp.stop()           # whatever restarts the motion starts from rest
                # not latched here: following the other controller, a lost message of one stamp, the
                # e-stop alone (it has its own latch; the same reset clears both)
                if self._latched is None and message != follow and not (
                        (transient or (self._estop and pre is None)) and message == fault):
                    # an own fault after the run started: stays at zero until an explicit reset / new cycle
                    self._latched = message
                    self.get_logger().error(f'fault latched: {message} ({RESET_HINT})')
            if not self._faulted:
                self._faulted = True
                self.reset_maths()         # resume from a fresh controller state, not a stale one
        else:
            self._faulted = False
            self._armed = True
        if level != self._level or (message != self._message and _kind(message) != _kind(self._message)):
            self._set_status(level, message)
        else:
            self._message = message        # same state, new numbers: goes out with the 1 Hz status

    def _idle_step(self, t: int, stamp, msgs, why: str) -> None:
        """Weld cycle disabled (require_cycle): zero command without safe_stop, status 'idle' (OK)."""
        self.idle_step(stamp, msgs)
        self.steps += 1
        self.last_stamp_ns = t
        self._last_step_wall = time.monotonic()
        self._follow = None
        self.ramp.stop()              # enabling starts from rest, like a resume
        if not self._idle:
            self._idle = True
            self.reset_maths()
        message = f'idle: {why}' + (f' (latched: {self._latched})' if self._latched else '')
        if self._level != OK or _kind(message) != _kind(self._message):
            self._set_status(OK, message)
        else:
            self._message = message

    def _restart(self, t: Optional[int] = None) -> None:
        """Forget every stamp (new run from stamp ``t``, or a mode change) and reset the maths.

        A new run (the sensor stamps went back: a new simulation run) also clears the fault latch and
        the resume ramp: the run starts like a fresh start (the e-stop latch stays)."""
        self._latched = None
        self._armed = False
        self._cycle.clear()
        self._latest_cycle = None
        self._cycle_id = None
        self._last_cycle = None
        self._cycle_enabled = False
        if hasattr(self, 'ramp'):
            self.ramp.reset()
        self._pending.clear()
        self._prev = None
        self._epoch = None
        self._newest = None
        self._last_sensor = [None] * self._n
        # feedback stamped >= t may already be the other node's answer in the new run; later ones are
        # the old run's and would be mistaken for answers once the new run reaches their stamps
        if t is None:
            self._fb.clear()
        else:
            for k in [k for k in self._fb if k > t]:
                del self._fb[k]
        self._last_fb = max(self._fb) if self._fb else None
        self._latest = [None] * self._n
        self._latest_fb = None
        self._last_tick_ns = None
        self.reset_maths()

    # ------------------------------------------------------------------ e-stop
    @property
    def _estop_pressed(self) -> bool:
        """The newest robot or shop e-stop message said true (read from the one EstopInputs)."""
        return self._estops.pressed

    def _on_estop(self, msg: Bool, source: str = topics.ESTOP) -> None:
        # pressed while the robot's OR the shop's e-stop says so: a release of one never clears the
        # other; the heartbeat (require_estop_heartbeat) is the robot's own e-stop source
        if source == topics.ESTOP:
            self._estop_heard = time.monotonic()
        if msg.data and not self._estop:
            self._estop = True
            self.get_logger().error('e-stop: zero commands until ' + self.resolve_service_name(topics.ESTOP_RESET)
                                    + ' is called (ros2 run wmm_control estop_reset calls both controllers)')
            self._set_status(ERROR, ESTOP_FAULT)

    def _on_estop_reset(self, request, response):
        """Clear the e-stop latch and the fault latch (refused while the e-stop is pressed)."""
        silent = self._estop_silent()
        if self._estop_pressed or silent:
            response.success = False
            response.message = ('refused: the e-stop is still pressed (newest ' + ', '.join(
                t for t, v in self._estops.pressed_by.items() if v) + ' = true); release it first') if self._estop_pressed else f'refused: {silent}'
            self.get_logger().warning('reset ' + response.message)
            return response
        cleared = []
        if self._estop:
            cleared.append('e-stop cleared')
        if self._latched is not None:
            cleared.append(f'fault latch cleared ({self._latched})')
        response.success = True
        response.message = '; '.join(cleared) if cleared else 'e-stop was not latched'
        if cleared:
            self._estop = False
            self._latched = None
            self.get_logger().info('reset: ' + response.message)
            self._set_status(WARN, 'e-stop reset: latch cleared, resuming from rest at the next step')
        return response

    # ------------------------------------------------------------------ diagnostics
    #: the other controller, the consumer of this node's feedback output (FEEDBACK of the other node)
    FEEDBACK_CONSUMER = ''
    #: longest wall time t_0 of a lockstep run waits for its output links to match (a ghost subscriber
    #: of a killed process never matches; a consumer absent from this graph: nothing to wait for)
    T0_MATCH_WAIT_S = 0.5

    def output_links(self) -> List[Tuple[object, Tuple[str, ...]]]:
        """Each output publisher and the nodes that must get its t_0 message in a lockstep run
        (the topic table's readers): the other controller (feedback), the sim (commands, series) and,
        with require_cycle, the weld supervisor ("controllers alive" and the platform's motion)."""
        return []

    def _consumers(self, *names: str, driver: bool = False) -> Tuple[str, ...]:
        """``names``, the weld supervisor when the cycle gates this node (it reads every output) and,
        with ``driver``, the node whose sensor set we answer (the lockstep sim, a probe, a replay: it
        waits for our command)."""
        out = names + ((topics.WELD_SUPERVISOR,) if self.require_cycle else ())
        if driver:
            topic = self.resolve_topic_name(topics.local(self.SENSORS[0][0]))
            out += tuple(i.node_name for i in self.get_publishers_info_by_topic(topic))
        return out

    def _t0_links_matched(self, p: '_Pending') -> bool:
        """Whether t_0's answers will reach every node that reads them.

        Why: a reliable volatile writer drops what it publishes before a reader has matched, and
        discovery is pairwise: the sim seeing every endpoint (its start-up wait) does not mean that this
        writer has matched that reader. Lost at t_0 that way (each seen in a fresh-clone make test):
        the feedback (t_1 a safe stop), the platform's motion to the sim's series (row 0 NaN), a command
        to the weld supervisor ("controllers alive" never true while the sim held sim time). So t_0
        waits until, on each output topic, the expected readers are discovered and every discovered
        reader is matched to our writer, for at most T0_MATCH_WAIT_S of wall time. The answer does not
        depend on when it is computed, so the run stays deterministic."""
        try:
            for pub, consumers in self.output_links():
                subs = self.get_subscriptions_info_by_topic(pub.topic_name)
                names = {i.node_name for i in subs}
                if not set(consumers) <= names or pub.get_subscription_count() < len(subs):
                    return time.monotonic() - p.since > self.T0_MATCH_WAIT_S
        except Exception:  # noqa: BLE001 - a graph query failing must not stall the lockstep
            return True
        return True

    def input_links(self) -> str:
        """Each input topic's publishers matched to our reader / discovered in the graph, e.g.
        '/wmm/joint_states 0/1': a stopped input with its publisher discovered but not matched is DDS
        (discovery, a restarted peer), not a dead sensor; 0/0 is a source that is gone."""
        parts = []
        for sub in self._input_subs:
            try:
                seen = len(self.get_publishers_info_by_topic(sub.topic_name))
                parts.append(f'{sub.topic_name} {sub.get_publisher_count()}/{seen}')
            except Exception:  # noqa: BLE001 - a graph query failing must not hide the fault itself
                parts.append(f'{sub.topic_name} ?')
        return 'publishers matched/discovered: ' + ', '.join(parts)

    def _supervise(self) -> None:
        """Steady-clock supervisor: 1 Hz diagnostics; synced mode: break a wait for lost feedback."""
        self._supervisor_ticks += 1
        if self._control_timer is None and self._pending and self._prev is None:
            self._drain()                  # t_0 waiting for its output links (_t0_links_matched)
        if self._control_timer is None and self._pending:
            t = min(self._pending)
            p = self._pending[t]
            waited = time.monotonic() - p.since
            if waited > max(self.input_timeout_s, 1.0):
                # t_k has waited for a sensor or for the other controller's t_{k-1} answer for a long
                # (wall) time: the input died or the other node started late. Answer t_k safely so a
                # lockstep loop goes on (and the sim sees the fault) instead of stalling.
                missing = [self.SENSORS[j][0] for j in range(self._n) if p.msgs[j] is None]
                if self._prev is not None and self._prev not in self._fb:
                    missing.append(f'feedback {self.FEEDBACK[0]}')
                if self.require_cycle and self._prev is not None and self._prev not in self._cycle:
                    missing.append(topics.CYCLE)
                self._drain(force_fault=f'waited {waited:.1f} s (wall) for {", ".join(missing) or "inputs"} '
                                        f'stamped {t / NS:.3f} s ({self.input_links()})')
        elif (self.steps > 0 and self._level != ERROR and self._last_step_wall is not None
              and time.monotonic() - self._last_step_wall > max(self.input_timeout_s, 1.0)):
            # the inputs (sensors, sim, /clock) stopped altogether: nothing is pending, so nothing
            # above would notice. Say so; the next step (good input) clears it by itself.
            gap = time.monotonic() - self._last_step_wall
            if (self._control_timer is None and self.require_cycle and not self._cycle_enabled
                    and not self._level == WARN):
                # lockstep with the weld cycle, idle: the sim holds sim time until a weld goal executes
                self._set_status(WARN, f'idle: no control step for {gap:.1f} s (wall): the lockstep sim holds '
                                       f'until a weld goal (or the sim is gone)')
            elif not (self._control_timer is None and self.require_cycle and not self._cycle_enabled):
                self._set_status(ERROR, f'no control step for {gap:.1f} s (wall): sensor input stopped '
                                        f'(drivers or sim gone?; {self.input_links()})')
        if self._supervisor_ticks % 5 == 0 or self._diag_dirty:
            self._publish_status()

    def _set_status(self, level: bytes, message: str) -> None:
        old = self._level
        self._level, self._message = level, message
        if level == ERROR:
            self.get_logger().error(message)   # on change only: the caller publishes on change
        elif old == ERROR:
            self.get_logger().info('recovered: ' + message)
        elif old != level and level == OK:
            self.get_logger().info(message)
        # ERROR (and leaving it) goes out at once; OK <-> WARN flapping (saturation) at most at 10 Hz,
        # the rest with the supervisor's next tick
        now = time.monotonic()
        if level == ERROR or old == ERROR or now - self._last_diag >= 0.1:
            self._publish_status()
        else:
            self._diag_dirty = True

    def _publish_status(self) -> None:
        self._diag_dirty = False
        self._last_diag = time.monotonic()
        st = DiagnosticStatus(level=self._level if self._level is not None else WARN, name=topics.diagnostic_name(self),
                              message=self._message, hardware_id='wmm')
        values = [('level', _LEVEL_NAME.get(st.level, '?')), ('profile', self.profile_name),
                  ('trigger', self.trigger), ('estop_latched', str(self._estop)),
                  ('estop_pressed', str(self._estop_pressed)), ('fault_latched', str(self._latched is not None)),
                  ('following', str(self._follow is not None)), ('idle', str(self._idle)),
                  ('steps', str(self.steps)), ('safe_stop_steps', str(self.safe_steps)),
                  ('last_stamp_s', 'none' if self.last_stamp_ns is None else f'{self.last_stamp_ns / NS:.6f}')]
        values += self.status_values()
        st.values = [KeyValue(key=k, value=v) for k, v in values]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)


# ---------------------------------------------------------------------- main
def _make_executor(name: str):
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def run(node_cls, argv: Optional[Sequence[str]] = None, choose_executor: bool = True) -> int:
    """main() of a controller node (and of the weld supervisor, ``choose_executor=False``: single
    threaded, no ``--executor``): init, spin, shut down cleanly; the exit code."""
    from rclpy.utilities import remove_ros_args
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog=node_cls.NODE_NAME, description=(node_cls.__doc__ or '').split('\n')[0])
    if choose_executor:
        parser.add_argument('--executor', choices=EXECUTORS, default=None,
                            help=f'rclpy executor (default: parameter executor, else {DEFAULT_EXECUTOR})')
    # a malformed --params-file would otherwise be an RCLError traceback from remove_ros_args/init
    from wmm_control.nodes.paramfiles import check_argv
    err = check_argv(argv)
    if err:
        print(f'{node_cls.NODE_NAME}: {err}', file=sys.stderr, flush=True)
        return 2
    try:
        opts = parser.parse_args(remove_ros_args(argv)[1:])
        init_ros(argv)
    except RuntimeError as exc:           # rclpy's RCLError / RCLInvalidROSArgsError
        print(f'{node_cls.NODE_NAME}: bad ROS arguments: {str(exc).splitlines()[0]}', file=sys.stderr, flush=True)
        return 2
    node = executor = None
    code = 0
    try:
        with shutdown_is_normal():
            if choose_executor:
                node = build_node(node_cls, executor_default=opts.executor or DEFAULT_EXECUTOR)
                name = opts.executor or node.executor_name
            else:
                node, name = build_node(node_cls), 'single'
            executor = _make_executor(name)
            executor.add_node(node)
            if hasattr(node, 'spin_with'):
                node.spin_with(executor)           # a node with a loop of its own (weld_supervisor)
            elif name == 'events':
                # EventsExecutor.spin() of rclpy 7.1.6 stalls here (busy, callbacks starved); spin_once works
                spin_until_stopped(executor, 0.2)
            else:
                spin_until_stopped(executor)
    except ConfigError as exc:
        print(f'{node_cls.NODE_NAME}: {exc}', file=sys.stderr, flush=True)
        code = 2
    finally:
        teardown_deadline(code)            # a DDS teardown that livelocks must not keep the process
        shutdown_executor(executor)
        if node is not None:
            try:
                node.destroy_node()
            except Exception:  # already torn down by the shutdown
                pass
        rclpy.try_shutdown()
    return code
