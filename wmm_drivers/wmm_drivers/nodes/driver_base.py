"""Shared glue of the four lifecycle board drivers: parameters, link lifecycle, diagnostics, main().

configure: validate parameters, open the port, hello handshake (fails with ONE sentence);
activate: enable the sample stream; deactivate: zero the motors, stop the stream; cleanup: close.
Every sample is stamped with the time it was taken on the board: its ``device_time_us`` mapped to ROS
time by :class:`~wmm_drivers.conversions.DeviceClockMapper` (parameters ``clock_window_s``,
``clock_max_error_s``), not with the time the host happened to read it; a board reset (device
time going back) restarts the mapping and the subclass's stream state.
A vanished port is handled by :class:`~wmm_drivers.serial_link.BoardLink` (ERROR diagnostic, motors
zero, reconnect with backoff); a stalled stream gives a 'stale' ERROR diagnostic. ``autostart``
configures + activates at start (tests, sim); with it a failed configure is retried every
``reconnect_backoff_max_s`` so the start order of boards and drivers does not matter.
A failed configure is ONE log line ``configure failed: <port and cause>`` (no such device, permission
denied, locked by another process -- with its pid --, no answer to the hello, wrong board or protocol
version), logged again only when the cause changes; the diagnostic message is the same text and the
diagnostic value ``configure_failures`` counts the attempts since the last success (issue 16).

Issue 14 (the drivers are the last line):
- a motor board whose ``Hello`` announces no watchdog (0 ms) or one above ``max_board_watchdog_ms``
  fails configure with one sentence (a board that would not stop by itself is never driven);
- a board fault -- ``FLAG_FAULT`` in a sample or heartbeat, ``ErrorReport`` ``SENSOR_FAULT`` /
  ``OVERCURRENT`` -- latches ``board_fault``: ERROR diagnostic naming it, motors zero and commands
  refused, every sample still PUBLISHED but marked invalid (wmm_control.validity: touch
  ``TrackingError.valid`` false, wheels ``WheelEncoders.valid`` false, joints all-NaN positions), so
  the controllers' step at that sample's stamp stops the machine at once (in lockstep a dropped
  sample would leave the set incomplete and stop it only after ``input_timeout_s``). It clears only
  with a new handshake: a board reset, a reconnect, or cleanup + configure;
- a board that resets with its port open (device clock restarts) is counted (``board_resets``); one
  whose stream stops for ``stale_timeout_s`` is asked again (``Hello`` + ``StreamControl(1)``, with
  backoff ``reconnect_backoff_min_s`` .. ``_max_s``) until it streams, so a board that rebooted silent
  is re-enabled by itself;
- every timeout of a driver runs on the monotonic clock (only a command's stamp is compared with the
  ROS clock, which is the clock the stamp is on).
"""
from __future__ import annotations

import threading
import time
from typing import Dict, List, Optional, Tuple

import rclpy
from rclpy.clock import Clock, ClockType
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import State, TransitionCallbackReturn
from rclpy.time import Time

from wmm_control import topics
from wmm_drivers import conversions as C
from wmm_drivers import protocol as P
from wmm_drivers.serial_link import BoardLink, LinkError

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
_LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}


class BoardDriver(LifecycleNode):
    """Base of the drivers; subclasses set BOARD and implement the hooks at the bottom."""

    BOARD: P.BoardKind = P.BoardKind.TOUCH
    DEFAULT_PORT = '/dev/ttyACM0'
    NODE_NAME = 'board_driver'
    # how a board with outputs (protocol.COMMAND_TYPE) says they are off (log / diagnostic)
    OUTPUTS_OFF = 'motors zero'
    OUTPUTS_OFF_STATUS = 'motors commanded to zero'

    def __init__(self, node_name: Optional[str] = None, **kwargs):
        super().__init__(node_name or self.NODE_NAME, **kwargs)
        self._declare('port', self.DEFAULT_PORT, 'serial device of the ' + P.BOARD_NAMES[self.BOARD])
        self._declare('baud', 115200, 'serial baud rate (must match the board firmware)', (1200, 4000000))
        self._declare('hello_timeout_s', 1.0, 'time the board has to answer the hello at configure [s]',
                      (0.05, 10.0))
        self._declare('stale_timeout_s', 0.1, 'no sample for this long -> stale ERROR diagnostic [s]',
                      (0.005, 10.0))
        self._declare('reconnect_backoff_min_s', 0.2, 'first retry delay after the port vanished [s]',
                      (0.01, 10.0))
        self._declare('reconnect_backoff_max_s', 2.0, 'largest retry delay (exponential backoff) [s]',
                      (0.05, 60.0))
        self._declare('diagnostics_period_s', 1.0, 'period of the /diagnostics report [s]', (0.05, 10.0))
        self._declare('clock_window_s', 1.0, 'window of the device-clock -> ROS-time offset estimate '
                      '(least transport delay seen in it) [s]', (0.05, 60.0))
        self._declare('clock_max_error_s', 0.1, 'a sample stamp is kept within this of its receive time [s]',
                      (0.001, 1.0))
        self._declare('autostart', False, 'configure and activate at start (no lifecycle manager)')
        self.declare_driver_parameters()

        self.link: Optional[BoardLink] = None
        self.active = False
        self.configure_error = ''
        self.configure_failures = 0        # failed configure attempts since the last success
        self._stat_lock = threading.Lock()
        self._last_sample_wall: Optional[float] = None
        self._samples_since_report = 0
        self._report_wall = time.monotonic()
        self._sample_rate = 0.0
        self._last_seq: Optional[int] = None
        self.sequence_gaps = 0
        self.handler_errors = 0
        self._last_handler_error: Optional[Tuple[float, str]] = None
        self.board_errors: Dict[str, int] = {}
        self._last_level: Optional[int] = None
        self._lost_total = 0
        self._logged_configure_error = ''
        self._rejected_seen = 0
        self._rejected_wall: Optional[float] = None
        self.clock_map = C.DeviceClockMapper()
        self._device_unwrap = C.Unwrapper(32)
        self.sample_stamp = None                # header stamp of the sample being handled
        self.sample_delay_s = float('nan')      # receive time - stamp of the latest sample
        self.board_fault = ''                   # latched hardware fault reported by the board ('' none)
        self.board_faults = 0
        self.board_resets = 0
        self._reset_wall: Optional[float] = None
        self.samples_dropped_fault = 0
        self._resync_backoff = 0.0
        self._next_resync = 0.0

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.local(topics.DIAGNOSTICS), topics.QOS_DEPTH)
        self.create_interfaces()
        # steady clock: with use_sim_time the sim's /clock starts only once the drivers stream, so
        # timers on the node's clock would never start them (and diagnostics must report a stalled clock)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(self.get_parameter('diagnostics_period_s').value,
                                             self.publish_diagnostics, clock=steady)
        self._stream_timer = self.create_timer(0.05, self._watch_stream, clock=steady)
        self._autostart_timer = None
        if self.get_parameter('autostart').value:
            self._autostart_timer = self.create_timer(0.01, self._autostart, clock=steady)

    # -- parameters ------------------------------------------------------------------------------
    def _declare(self, name, default, description, rng: Optional[Tuple[float, float]] = None,
                 read_only: bool = False):
        desc = ParameterDescriptor(name=name, description=description, read_only=read_only)
        if isinstance(default, bool):
            desc.type = ParameterType.PARAMETER_BOOL
        elif isinstance(default, int):
            desc.type = ParameterType.PARAMETER_INTEGER
            if rng:
                desc.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
        elif isinstance(default, float):
            desc.type = ParameterType.PARAMETER_DOUBLE
            if rng:
                desc.floating_point_range = [FloatingPointRange(from_value=float(rng[0]),
                                                                to_value=float(rng[1]), step=0.0)]
        elif isinstance(default, str):
            desc.type = ParameterType.PARAMETER_STRING
        elif isinstance(default, (list, tuple)):
            desc.type = ParameterType.PARAMETER_DOUBLE_ARRAY
            default = [float(x) for x in default]
        return self.declare_parameter(name, default, desc)

    def p(self, name):
        return self.get_parameter(name).value

    # read on every use; everything else (port, baud, calibration, ...) is read at configure
    # (the limits and timeouts of the motor drivers are read_only descriptors: rclpy refuses them first)
    LIVE_PARAMETERS = frozenset({'stale_timeout_s', 'autostart', 'use_sim_time'})
    # a faulted board's samples go out marked invalid (handle_sample reads board_fault); False: dropped
    # (the arm's motor status: nothing of it is published)
    PUBLISH_WHILE_FAULTED = True
    SAMPLE_FAULT_LATCHES = True     # FLAG_FAULT in a sample is a hardware fault (latched) on this board
    FAULT_CODES = (P.ErrorCode.SENSOR_FAULT, P.ErrorCode.OVERCURRENT)
    RESET_NOTE = ''

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult
        if self.link is None:
            return SetParametersResult(successful=True)
        for prm in params:
            if prm.name not in self.LIVE_PARAMETERS:
                return SetParametersResult(successful=False, reason=(
                    f'{prm.name} is read at configure: deactivate and clean up the node, set it, configure again'))
        return SetParametersResult(successful=True)

    # -- lifecycle -------------------------------------------------------------------------------
    def _autostart(self):
        from lifecycle_msgs.msg import State as S
        state = self._state_machine.current_state[0]
        if state == S.PRIMARY_STATE_UNCONFIGURED:
            self.trigger_configure()
            state = self._state_machine.current_state[0]
        if state == S.PRIMARY_STATE_INACTIVE:
            self.trigger_activate()
            state = self._state_machine.current_state[0]
        if state == S.PRIMARY_STATE_ACTIVE:
            self._autostart_timer.cancel()
        else:
            # retry later (a board may come up after its driver)
            self._autostart_timer.timer_period_ns = int(self.p('reconnect_backoff_max_s') * 1e9)

    def _fail_configure(self, sentence: str) -> TransitionCallbackReturn:
        """One log line per change of cause (the autostart retry repeats the same one silently); the
        diagnostic message is the same text."""
        text = f'configure failed: {sentence}'
        self.configure_error = text
        self.configure_failures += 1
        if text != self._logged_configure_error:
            self.get_logger().error(text)
            self._logged_configure_error = text
        self._last_level = ERROR          # just logged: not again as a change of level
        self.publish_diagnostics('unconfigured')
        return TransitionCallbackReturn.FAILURE

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        try:
            if self.p('reconnect_backoff_min_s') > self.p('reconnect_backoff_max_s'):
                raise ValueError('reconnect_backoff_min_s must not exceed reconnect_backoff_max_s')
            self.configure_driver()
            self.clock_map = C.DeviceClockMapper(self.p('clock_window_s'), self.p('clock_max_error_s'))
        except ValueError as exc:
            return self._fail_configure(f'invalid parameters: {exc}.')
        link = BoardLink(self.p('port'), self.p('baud'), self.BOARD,
                         hello_timeout=self.p('hello_timeout_s'),
                         backoff_min=self.p('reconnect_backoff_min_s'),
                         backoff_max=self.p('reconnect_backoff_max_s'),
                         on_message=self._on_message, on_lost=self._on_lost, on_reconnect=self._on_reconnect)
        try:
            hello = link.connect()
        except LinkError as exc:
            return self._fail_configure(str(exc))
        problem = self.check_watchdog(hello, link.port)
        if problem:
            link.close()
            return self._fail_configure(problem)
        self.board_fault = ''
        self.link = link
        self.configure_error = ''
        self._logged_configure_error = ''
        self.configure_failures = 0
        self.get_logger().info(
            f'{P.BOARD_NAMES[self.BOARD]} on {link.port}: firmware {hello.fw_major}.{hello.fw_minor}.'
            f'{hello.fw_patch}, serial {hello.serial_number}, {hello.sample_rate_hz} Hz'
            + (f', watchdog {hello.watchdog_ms} ms' if hello.watchdog_ms else ''))
        self.publish_diagnostics('inactive')
        return TransitionCallbackReturn.SUCCESS

    def check_watchdog(self, hello: P.Hello, port: str) -> str:
        """'' if a motor board's announced watchdog is there and short enough, else the sentence."""
        if self.BOARD not in P.COMMAND_TYPE:
            return ''
        limit = self.p('max_board_watchdog_ms')
        name = P.BOARD_NAMES[self.BOARD]
        if hello.watchdog_ms == 0:
            return (f'the {name} on {port} announces no motor watchdog (0 ms): refusing to drive motors that '
                    f'would not stop by themselves (max_board_watchdog_ms = {limit}); fix its firmware.')
        if hello.watchdog_ms > limit:
            return (f'the {name} on {port} announces a motor watchdog of {hello.watchdog_ms} ms, above '
                    f'max_board_watchdog_ms = {limit}: its motors would run that long after the host died; '
                    f'fix its firmware.')
        return ''

    def _set_board_fault(self, why: str) -> None:
        if self.board_fault:
            return
        self.board_fault = why
        self.board_faults += 1
        self.send_zero()
        motors = 'motors zero, commands refused, ' if self.BOARD in P.COMMAND_TYPE else ''
        self.get_logger().error(f'{P.BOARD_NAMES[self.BOARD]} reports a hardware fault ({why}): {motors}samples '
                                f'invalid until the board is reset or the driver reconfigured')
        self.publish_diagnostics()

    def _watch_stream(self) -> None:
        """Steady timer: a stream that stopped with the port still open (board reset) -> hello + stream on."""
        link = self.link
        if not self.active or link is None or not link.connected:
            self._resync_backoff = 0.0
            return
        age = self.sample_age()
        if age is None or age <= self.p('stale_timeout_s'):
            self._resync_backoff = 0.0
            return
        now = time.monotonic()
        if self._resync_backoff and now < self._next_resync:
            return
        self._resync_backoff = min(max(self._resync_backoff * 2.0, self.p('reconnect_backoff_min_s')),
                                   self.p('reconnect_backoff_max_s'))
        self._next_resync = now + self._resync_backoff
        link.resync()

    def _reset_clock(self, keep_floor: bool = False) -> None:
        self.clock_map.reset(keep_floor=keep_floor)
        self._device_unwrap = C.Unwrapper(32)

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        self._reset_clock()
        self.reset_stream_state()
        self._last_seq = None
        self._last_sample_wall = time.monotonic()   # the stale clock starts now
        self.active = True
        self.link.start()
        self.link.set_streaming(True)
        self.publish_diagnostics('active')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        self.active = False
        if self.link is not None:
            self.send_zero()
            self.link.set_streaming(False)
            self.link.stop()
        self.publish_diagnostics('inactive')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        self._close()
        self.publish_diagnostics('unconfigured')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: State) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def _close(self):
        self.active = False
        if self.link is not None:
            self.send_zero()
            self.link.close()
            self.link = None

    # -- link callbacks (reader thread) -------------------------------------------------------
    def _on_message(self, msg: P.Message) -> None:
        if isinstance(msg, P.ErrorReport):
            name = P.ErrorCode(msg.code).name if msg.code in P.ErrorCode._value2member_map_ else str(msg.code)
            self.board_errors[name] = self.board_errors.get(name, 0) + 1
            if msg.code in self.FAULT_CODES:
                self._set_board_fault(f'{name}, channel {msg.detail}')
            return
        if isinstance(msg, P.Heartbeat) and msg.flags & P.FLAG_FAULT:
            self._set_board_fault('FLAG_FAULT in its heartbeat')
            return
        if not isinstance(msg, P.SAMPLE_TYPE[self.BOARD]) or not self.active:
            return
        if self.SAMPLE_FAULT_LATCHES and getattr(msg, 'flags', 0) & P.FLAG_FAULT:
            self._set_board_fault('FLAG_FAULT in its samples')
        received_ns = self.get_clock().now().nanoseconds
        seq = msg.sequence
        if self._last_seq is not None and seq != (self._last_seq + 1) & 0xFFFFFFFF:
            self.sequence_gaps += 1
        self._last_seq = seq
        # the time the board took the sample, on the ROS clock (a board reset restarts the stream state)
        t, board_reset = self.clock_map.update(self._device_unwrap.update(msg.device_time_us) * 1e-6,
                                               received_ns * 1e-9)
        if board_reset:
            self.get_logger().warn(f'{P.BOARD_NAMES[self.BOARD]}: device clock jumped against the ROS clock (board '
                                   f'reset?): clock mapping and stream state restarted')
            # the new clock starts near 0: unwrap it afresh; the published stamps still never go back
            # (a plain reset here lost that floor: a stamp behind the last one, seen once in a test run)
            self._reset_clock(keep_floor=True)
            t, _ = self.clock_map.update(self._device_unwrap.update(msg.device_time_us) * 1e-6, received_ns * 1e-9)
            self.board_resets += 1
            self._reset_wall = time.monotonic()
            self._last_seq = None
            if self.board_fault and not getattr(msg, 'flags', 0) & P.FLAG_FAULT:
                self.get_logger().warn(f'board fault ({self.board_fault}) cleared by the board reset')
                self.board_fault = ''
            self.reset_stream_state()
        stamp_ns = int(round(t * 1e9))
        self.sample_delay_s = (received_ns - stamp_ns) * 1e-9
        self.sample_stamp = Time(nanoseconds=stamp_ns, clock_type=self.get_clock().clock_type).to_msg()
        with self._stat_lock:
            self._last_sample_wall = time.monotonic()
            self._samples_since_report += 1
        if self.board_fault and not self.PUBLISH_WHILE_FAULTED:
            self.samples_dropped_fault += 1
            return
        try:
            self.handle_sample(msg)
        except Exception as exc:  # a bug in a conversion must not stop the stream; say it loudly
            self.handler_errors += 1
            self._last_handler_error = (time.monotonic(), f'{type(exc).__name__}: {exc}')
            if self.handler_errors == 1 or self.handler_errors % 1000 == 0:
                self.get_logger().error(f'sample {msg!r} not published: {type(exc).__name__}: {exc} '
                                        f'({self.handler_errors} so far)')

    def _on_lost(self, reason: str) -> None:
        self._lost_total += 1
        motors = f'{self.OUTPUTS_OFF}, ' if self.BOARD in P.COMMAND_TYPE else ''
        self.get_logger().error(f'{P.BOARD_NAMES[self.BOARD]} on {self.p("port")} lost ({reason}); '
                                f'{motors}reconnecting')
        self.on_link_lost()
        self.publish_diagnostics()

    def _on_reconnect(self, hello: P.Hello) -> None:
        self.get_logger().info(f'{P.BOARD_NAMES[self.BOARD]} on {self.p("port")} reconnected')
        self.board_fault = ''
        problem = self.check_watchdog(hello, self.p('port'))
        if problem:
            self._set_board_fault(problem.rstrip('.'))
        self._last_seq = None
        with self._stat_lock:
            self._last_sample_wall = time.monotonic()   # the stale clock restarts with the stream
        self._reset_clock()
        self.reset_stream_state()
        self.send_zero()      # the board restarts with zero outputs; make it explicit
        self.publish_diagnostics()

    # -- diagnostics -----------------------------------------------------------------------------
    def stamp(self):
        return self.get_clock().now().to_msg()

    def _state_label(self) -> str:
        return self._state_machine.current_state[1]

    def status(self) -> Tuple[int, str]:
        """(level, message) of the node now."""
        if self.configure_error:
            return ERROR, self.configure_error
        if self.link is None:
            return WARN, 'unconfigured: port closed'
        if not self.active:
            return OK, f'inactive: {P.BOARD_NAMES[self.BOARD]} connected, not streaming'
        if self.link.lost_reason or not self.link.connected:
            motors = f'{self.OUTPUTS_OFF_STATUS}, ' if self.BOARD in P.COMMAND_TYPE else ''
            last = self.link.last_reconnect_error
            return ERROR, (f'port {self.link.port} lost ({self.link.lost_reason or "closed"}): {motors}'
                           f'reconnecting with backoff' + (f' (last attempt: {last.rstrip(".")})' if last else ''))
        age = self.sample_age()
        if age is not None and age > self.p('stale_timeout_s'):
            return ERROR, f'stale: no sample from the {P.BOARD_NAMES[self.BOARD]} for {age:.2f} s'
        if self.board_fault:
            motors = 'motors zero, commands refused, ' if self.BOARD in P.COMMAND_TYPE else ''
            what = 'published marked invalid' if self.PUBLISH_WHILE_FAULTED else 'not published'
            return ERROR, (f'board fault: {self.board_fault}: {motors}samples {what} (clears with a board '
                           f'reset / reconnect or cleanup + configure)')
        err = self._last_handler_error
        if err is not None and time.monotonic() - err[0] < 1.0:
            return ERROR, f'samples dropped by a driver error: {err[1]}'
        level, message = self.driver_status()
        if level != ERROR and self._reset_wall is not None and time.monotonic() - self._reset_wall < 2.0:
            return WARN, (f'board reset seen (device clock restarted, {self.board_resets} so far): stream state '
                          f'restarted' + self.RESET_NOTE + ('' if level == OK else f'; {message}'))
        if level == OK:
            # corrupted frames are dropped by the decoder (nothing of them is published); say so for a
            # second after the last one instead of only counting them in the values
            d = self.link.decoder
            n, now = d.rejected_total, time.monotonic()
            if n < self._rejected_seen:            # a new decoder after a reconnect
                self._rejected_seen = n
            elif n > self._rejected_seen:
                self._rejected_seen, self._rejected_wall = n, now
            if self._rejected_wall is not None and now - self._rejected_wall < 1.0:
                why = ', '.join(f'{r} {d.rejected[r]}' for r in P.REJECT_REASONS if d.rejected.get(r))
                return WARN, f'corrupted frames rejected ({n} since connect: {why}); only intact frames used'
        return level, message

    def sample_age(self) -> Optional[float]:
        with self._stat_lock:
            return None if self._last_sample_wall is None else time.monotonic() - self._last_sample_wall

    def publish_diagnostics(self, state: Optional[str] = None) -> None:
        """Publish now; ``state``: the state being entered (inside a transition callback)."""
        try:
            self._publish_diagnostics(state)
        except Exception as exc:  # context shut down during exit
            if rclpy.ok():
                self.get_logger().warn(f'diagnostics failed: {exc}')

    def _publish_diagnostics(self, state: Optional[str] = None) -> None:
        now = time.monotonic()
        with self._stat_lock:
            dt = now - self._report_wall
            if dt >= 0.2:
                self._sample_rate = self._samples_since_report / dt
                self._samples_since_report = 0
                self._report_wall = now
        level, message = self.status()
        link = self.link
        age = self.sample_age()
        values: List[Tuple[str, str]] = [
            ('state', state or self._state_label()), ('port', str(self.p('port'))), ('baud', str(self.p('baud'))),
            ('configure_failures', str(self.configure_failures)),
            ('sample_rate_hz', f'{self._sample_rate:.1f}'),
            ('last_sample_age_s', 'n/a' if age is None else f'{age:.3f}'),
            ('sequence_gaps', str(self.sequence_gaps)),
            ('handler_errors', str(self.handler_errors)),
            ('reconnects', str(link.reconnects if link else 0)),
            ('port_lost', str(self._lost_total)),
            ('sample_delay_ms', f'{self.sample_delay_s * 1e3:.3f}'),
            ('device_clock_resets', str(self.clock_map.resets)),
            ('board_resets', str(self.board_resets)),
            ('board_faults', str(self.board_faults)), ('board_fault', self.board_fault or 'none'),
            ('samples_dropped_fault', str(self.samples_dropped_fault)),
            ('heartbeats_sent', str(link.heartbeats_sent if link else 0)),
            ('stream_resyncs', str(link.resyncs if link else 0)),
        ]
        if link is not None:
            d = link.decoder
            values += [('frames_ok', str(d.frames_ok)), ('frames_rejected', str(d.rejected_total))]
            values += [(f'rejected_{r}', str(d.rejected.get(r, 0))) for r in P.REJECT_REASONS]
            if link.hello:
                h = link.hello
                values.append(('firmware', f'{h.fw_major}.{h.fw_minor}.{h.fw_patch}'))
        values += [(f'board_error_{k}', str(v)) for k, v in sorted(self.board_errors.items())]
        values += self.driver_values()
        st = DiagnosticStatus(level=level, name=f'{topics.diagnostic_name(self)}: {P.BOARD_NAMES[self.BOARD]}',
                              message=message, hardware_id=str(self.p('port')),
                              values=[KeyValue(key=k, value=v) for k, v in values])
        arr = DiagnosticArray()
        arr.header.stamp = self.stamp()
        arr.status = [st]
        self.diag_pub.publish(arr)
        if level != self._last_level and self._last_level is not None:
            if level == ERROR:
                self.get_logger().error(f'ERROR: {message}')
            else:
                self.get_logger().info(f'{_LEVEL_NAMES[level]}: {message}')
        self._last_level = level

    # -- hooks for subclasses ------------------------------------------------------------------------
    def declare_driver_parameters(self) -> None:
        pass

    def create_interfaces(self) -> None:
        pass

    def configure_driver(self) -> None:
        """Read + validate the driver's parameters (raise ValueError with a reason)."""

    def reset_stream_state(self) -> None:
        """Forget per-stream state (estimators, unwrappers) after (re)connect."""

    def handle_sample(self, msg: P.Message) -> None:
        raise NotImplementedError

    def send_zero(self) -> None:
        """Command zero to the motors (no-op on sensor-only boards)."""

    def on_link_lost(self) -> None:
        pass

    def driver_status(self) -> Tuple[int, str]:
        return OK, 'streaming'

    def driver_values(self) -> List[Tuple[str, str]]:
        return []


def run(node_cls, args=None) -> None:
    """main() of every driver: spin until SIGINT, then zero the motors and close the port."""
    import sys
    from rclpy.exceptions import ParameterException
    from wmm_control.exit_deadline import teardown_deadline
    from rclpy.executors import SingleThreadedExecutor
    from wmm_control.nodes.common import build_node, init_ros, shutdown_executor, shutdown_is_normal, \
        spin_until_stopped
    from wmm_control.nodes.paramfiles import check_argv
    argv = list(sys.argv if args is None else args)
    # a malformed params file or an out-of-range/mistyped value: one line and exit 2, no traceback
    err = check_argv(argv)
    if err is None:
        try:
            init_ros(args)
        except RuntimeError as exc:       # rclpy's RCLError (unparsable --ros-args)
            err = f'bad ROS arguments: {str(exc).splitlines()[0]}'
    node = None
    if err is None:
        try:
            with shutdown_is_normal():        # a signal while the node is being built
                node = build_node(node_cls)
        except (ParameterException, ValueError, TypeError) as exc:
            err = f'bad parameter: {exc}'
            rclpy.try_shutdown()
    if err is not None:
        print(f'{node_cls.NODE_NAME}: {err}', file=sys.stderr, flush=True)
        raise SystemExit(2)
    if node is None:
        rclpy.try_shutdown()
        return
    executor = SingleThreadedExecutor()
    try:
        with shutdown_is_normal():
            executor.add_node(node)
            spin_until_stopped(executor)
    finally:
        try:
            node._close()
        except Exception:
            pass
        teardown_deadline(0)      # motors zeroed and port closed: a DDS teardown that livelocks must not keep us
        shutdown_executor(executor)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
