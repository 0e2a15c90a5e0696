"""weld_driver: WELD_COMMAND (gas_on, arc_on) -> weld board relays; weld board samples -> WELD_STATE.

The weld board sits beside the welding power source (doc/protocol.md): gas valve and arc contactor
relays, the power source's "arc established" and the gas flow switch as inputs, weld current and
arc voltage read-back. What reaches the relays is decided by ``arc_interlock.ArcInterlock`` (the
same ROS-free policy the sim's weld board uses), the last line before the arc:

- a ``WeldCommand`` is taken only from ``expected_publisher`` (the weld supervisor of this driver's
  namespace) as the single publisher of the topic, stamped within ``command_timeout_s`` of the ROS
  clock and newer than the last one taken; everything else is refused and counted. A second
  publisher of the weld command or of ``/wmm/cycle`` is a fault: outputs off (post flow if the arc
  burned), on /diagnostics, until the graph is clean again and a command re-arms;
- the arc burns only while the weld cycle (``/wmm/cycle``) is in an arc phase and alive, both
  controllers' commands are free of ``safe_stop``, the platform's motion stream is alive and valid,
  and in travel the platform has not stood still longer than the schedule allows; a stream stopping
  for ``stream_timeout_s`` (two control periods) drops the arc, checked every ``interlock_period_s``;
- after an abnormal arc off the gas flows for the schedule's post flow; the e-stop drops everything;
- arc and gas off when no command came for ``command_timeout_s``, after deactivate / port loss, and
  then until a command with ``arc_on = false`` re-arms.

The gated outputs are sent on every change and every ``refresh_period_s``, so the board's own
watchdog (200 ms) opens both relays only when this host is gone. Each board sample becomes one
``WeldState`` stamped when the board took it.
"""
from __future__ import annotations

import threading
import time
from dataclasses import fields

from rclpy.clock import Clock, ClockType
from std_msgs.msg import Bool
from wmm_msgs.msg import CycleCommand, JointVelocityCommand, PlatformMotion, WeldCommand, WeldState, WheelTorqueCommand

from wmm_control import topics
from wmm_control.nodes.direct_wait import take_queued
from wmm_control.weld_cycle import ARC_PERMITTED_PHASES
from wmm_control.nodes.estop_inputs import EstopInputs
from wmm_drivers import conversions as C
from wmm_drivers import protocol as P
from wmm_drivers.arc_interlock import ArcInterlock, InterlockConfig
from wmm_drivers.nodes.motor_command import full_node_name, publisher_refusal, topic_publishers
from wmm_drivers.nodes.driver_base import ERROR, OK, WARN, BoardDriver, run

_CAL_DOC = {
    'current_gain': 'weld current read-back [A/count]', 'current_offset': 'weld current at count 0 [A]',
    'voltage_gain': 'arc voltage read-back [V/count]', 'voltage_offset': 'arc voltage at count 0 [V]',
    'adc_max': 'full-scale ADC count of the read-backs',
}


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class WeldDriver(BoardDriver):
    BOARD = P.BoardKind.WELD
    DEFAULT_PORT = '/dev/wmm_weld'
    NODE_NAME = topics.WELD_DRIVER
    OUTPUTS_OFF = 'arc and gas off'
    OUTPUTS_OFF_STATUS = 'arc and gas commanded off'
    # FLAG_FAULT in a weld sample is the power source's fault (the arc went out with the contactor
    # closed), not a hardware fault: handle_sample reports it (ERROR 'arc lost', WeldState.board_fault
    # for the supervisor) and it clears with the contactor open; hardware ErrorReports still latch
    SAMPLE_FAULT_LATCHES = False
    PUBLISH_WHILE_FAULTED = True

    def declare_driver_parameters(self):
        default = C.WeldCalibration()
        for f in fields(default):
            self._declare(f'calibration.{f.name}', getattr(default, f.name), _CAL_DOC[f.name],
                          (1, 65535) if f.name == 'adc_max' else None)
        self._declare('command_timeout_s', 0.5, 'no weld command for this long -> arc and gas off [s]', (0.02, 10.0))
        # like the motor boards (issue 14): a weld board that would keep the arc burning long after the
        # host died fails configure
        self._declare('max_board_watchdog_ms', 250, 'configure fails if the weld board announces no watchdog or '
                      'one longer than this [ms] (read-only)', (1, 20000), read_only=True)
        self._declare('refresh_period_s', 0.05, "the gated outputs are re-sent this often (feeds the board's "
                      'watchdog while this driver is alive) [s]', (0.005, 1.0))
        self._declare('expected_publisher', topics.WELD_SUPERVISOR,
                      'the only node whose weld commands and cycle reach the relays, and only as the single '
                      "publisher of each (relative: in the driver's namespace) (read-only)", read_only=True)
        d = InterlockConfig()
        self._declare('stream_timeout_s', d.stream_timeout_s, 'while the arc burns: no weld command, cycle or '
                      'platform motion for this long drops the arc (two control periods) [s] (read-only)',
                      (0.002, 1.0), read_only=True)
        self._declare('interlock_period_s', 0.01, 'the arc interlock is evaluated this often besides on every '
                      'input (one control period) [s] (read-only)', (0.001, 0.1), read_only=True)
        self._declare('stopped_speed', d.stopped_speed, 'platform speed below which it stands still [m/s] '
                      '(read-only)', (0.0, 0.1), read_only=True)
        self._declare('max_standstill_s', d.max_standstill_s, 'the longest standstill in travel with the arc on '
                      "that any schedule may ask for (the schedule's max_standstill_s, capped) [s] (read-only)",
                      (0.0, 10.0), read_only=True)
        self._declare('post_flow_s', d.post_flow_s, 'gas after an abnormal arc off when the cycle gives no post '
                      'flow [s] (read-only)', (0.0, 30.0), read_only=True)
        name = self.p('expected_publisher')
        self.expected = name if name.startswith('/') else full_node_name(self.get_namespace(), name)
        self.cal = default
        self.interlock = ArcInterlock(InterlockConfig(
            command_timeout_s=self.p('command_timeout_s'), stream_timeout_s=self.p('stream_timeout_s'),
            stopped_speed=self.p('stopped_speed'), max_standstill_s=self.p('max_standstill_s'),
            post_flow_s=self.p('post_flow_s')))
        self._cycle_pubs_checked = -1.0
        self._cycle_refused = True            # until the first look at who publishes the cycle
        self.setpoints = (0.0, 0.0)      # the last command's (current, voltage), sent with the outputs
        self._lock = threading.Lock()
        self.seq = 0
        self.sent = 0
        self.last_bits = 0
        self.last_reason = 'no weld command yet'
        self.reading = None
        self.published = 0
        self.arc_lost_seen = 0
        self._fault_before = False
        self._last_refusal_logged = ''
        self._drop_logged = ''
        self._faults = {}              # topic -> why it has more than one publisher

    def create_interfaces(self):
        self.state_pub = self.create_publisher(WeldState, topics.local(topics.WELD_STATE), topics.QOS_DEPTH)
        q = topics.QOS_DEPTH
        sub = self.create_subscription
        self._interlock_subs = [
            sub(WeldCommand, topics.local(topics.WELD_COMMAND), self._on_command, q),
            # what the arc interlock watches besides: the cycle, both controllers' safe stops, the platform
            sub(CycleCommand, topics.local(topics.CYCLE), self._on_cycle, q),
            sub(JointVelocityCommand, topics.local(topics.ARM_JOINT_VELOCITY_CMD),
                lambda m: self._on_controller('arm', m), q),
            sub(WheelTorqueCommand, topics.local(topics.BASE_WHEEL_TORQUE_CMD),
                lambda m: self._on_controller('platform', m), q),
            sub(PlatformMotion, topics.local(topics.PLATFORM_MOTION), self._on_motion, q)]
        self._estops = EstopInputs(self, self._on_estop)     # the robot's and the shop's: either
        steady = Clock(clock_type=ClockType.STEADY_TIME)      # wall time: the robot has no sim time
        self.create_timer(self.p('refresh_period_s'), self._refresh, clock=steady)
        self.create_timer(self.p('interlock_period_s'), self._check, clock=steady)

    def configure_driver(self):
        kw = {f.name: self.p(f'calibration.{f.name}') for f in fields(C.WeldCalibration)}
        self.cal = C.WeldCalibration(**kw)       # validates: ValueError names the field

    # -- commands --------------------------------------------------------------------------------
    def _on_command(self, msg: WeldCommand):
        now = time.monotonic()
        with self._lock:
            why = self._authority(topics.WELD_COMMAND, now)
            if not why:
                ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                age = None if ns <= 0 else (self.get_clock().now().nanoseconds - ns) * 1e-9
                why = self.interlock.command(bool(msg.gas_on), bool(msg.arc_on), ns * 1e-9 if ns > 0 else None,
                                             age, now)
                if not why:       # the procedure's setpoints of a command taken
                    self.setpoints = C.weld_setpoints(msg.current_setpoint, msg.voltage_setpoint)
            if why and why != self._last_refusal_logged:
                self._last_refusal_logged = why
                self.get_logger().error(f'weld command refused {why}' if why.startswith('from ')
                                        else f'weld command refused: {why}')
        self._apply()

    def _on_cycle(self, msg: CycleCommand):
        now = time.monotonic()
        with self._lock:
            # who publishes the cycle: every 0.1 s, and before any strike
            if now - self._cycle_pubs_checked >= 0.1 or (msg.phase in ARC_PERMITTED_PHASES and not self.interlock.arc_on):
                self._cycle_pubs_checked = now
                self._cycle_refused = bool(self._authority(topics.CYCLE, now))
                if self._cycle_refused:
                    self._cycle_pubs_checked = -1.0      # look again at the next one
            if not self._cycle_refused:
                self.interlock.cycle(bool(msg.enable), int(msg.cycle_id), str(msg.phase), now,
                                     float(msg.post_flow_s), float(msg.max_standstill_s), _stamp_s(msg))
        self._apply()

    def _authority(self, topic: str, now: float) -> str:
        """'' when the expected supervisor is the single publisher of ``topic``, else why not (counted). A
        second publisher is a fault (outputs off) until the graph is clean again; a single other one (a
        stray node, or ours not yet discovered) only has its messages refused."""
        pubs = topic_publishers(self, topics.local(topic))
        why = publisher_refusal(pubs, self.expected, topic, 'switch the arc and the gas')
        if why and len(pubs) > 1:
            if not self.interlock.fault:
                self.get_logger().error(f'weld outputs off: {why}')
            self._faults[topic] = why
            self.interlock.authority_fault(why, now)
        elif why:
            self.interlock.refuse('publisher', why)
        elif self._faults.pop(topic, None) and not self._faults:
            self.interlock.clear_fault()
            self.get_logger().warn('a single weld supervisor again: weld outputs off until a command re-arms')
        return why

    def _on_controller(self, name: str, msg):
        with self._lock:
            self.interlock.controller(name, bool(msg.safe_stop), _stamp_s(msg))
        if msg.safe_stop and self.interlock.arc_on:
            self._apply()

    def _on_motion(self, msg: PlatformMotion):
        with self._lock:
            self.interlock.motion(float(msg.v), bool(msg.valid), bool(msg.safe_stop), time.monotonic())

    def _check(self):
        if not (self.interlock.arc_on or self.interlock.fault):
            return
        # the messages that came while this process was not running first (the executor runs timers
        # before subscriptions): our own stall must not look like the supervisor's silence
        for s in self._interlock_subs:
            for m in take_queued(s):
                s.callback(m)
        self._apply()

    def _on_estop(self, msg: Bool, source: str):
        with self._lock:
            was = self.interlock.estop
            self.interlock.set_estop(self._estops.pressed)
        if self.interlock.estop and not was:
            self.get_logger().error('e-stop: arc and gas off')
        self._apply()

    def _refresh(self):
        self._apply()

    def _apply(self) -> None:
        """Send what the interlock allows now (only while active and connected; otherwise the board holds off)."""
        with self._lock:
            self.interlock.gate.timeout_s = self.p('command_timeout_s')
            out = self.interlock.outputs(time.monotonic())
            if self.interlock.last_drop != self._drop_logged:
                self._drop_logged = self.interlock.last_drop
                self.get_logger().error(f'arc off: {self.interlock.last_drop}; gas post flow')
            bits = (P.WELD_GAS if out.gas_on else 0) | (P.WELD_ARC if out.arc_on else 0)
            if out.reason != self.last_reason:
                if out.reason and out.reason != 'no weld command yet' and not self.last_reason:
                    self.get_logger().warn(f'weld outputs off: {out.reason}')
                self.last_reason = out.reason
            if not self.active:
                return
            self._send(bits)

    def _send(self, bits: int) -> bool:
        link = self.link
        if link is None:
            return False
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        current, voltage = self.setpoints
        ok = link.send(P.WeldOutputCmd(self.seq, bits, current, voltage))
        if ok:
            self.sent += 1
            if bits != self.last_bits:
                self.get_logger().info(f'weld outputs: gas {"on" if bits & P.WELD_GAS else "off"}, '
                                       f'arc {"on" if bits & P.WELD_ARC else "off"}')
            self.last_bits = bits
        return ok

    def send_zero(self):
        with self._lock:
            self._send(0)

    def on_deactivate(self, state):
        with self._lock:
            self.interlock.gate.latch('weld driver deactivated')
        return super().on_deactivate(state)

    def on_activate(self, state):
        with self._lock:
            self.interlock.gate.latch('weld driver (re)activated')
        return super().on_activate(state)

    def on_link_lost(self):
        with self._lock:
            self.interlock.gate.latch('weld board port lost')
            self.last_bits = 0        # the board opened its relays with the port

    # -- samples ---------------------------------------------------------------------------------
    def reset_stream_state(self):
        self.reading = None

    def handle_sample(self, msg: P.WeldSample):
        r = C.weld_reading_from_sample(msg.outputs, msg.inputs, msg.current_adc, msg.voltage_adc, msg.adc_max,
                                       msg.flags, self.cal)
        if r.board_fault and not self._fault_before:
            self.arc_lost_seen += 1
            self.get_logger().error('weld board: the arc went out with the contactor closed (arc lost)')
        self._fault_before = r.board_fault
        self.reading = r
        m = WeldState()
        m.header.stamp = self.sample_stamp
        m.sequence = msg.sequence
        m.device_time_us = msg.device_time_us
        m.gas_on, m.arc_on, m.arc_established, m.gas_flow = r.gas_on, r.arc_on, r.arc_established, r.gas_flow
        m.current, m.voltage = float(r.current), float(r.voltage)
        m.valid, m.board_fault, m.watchdog = r.valid, r.board_fault, r.watchdog
        reason = self.last_reason
        m.command_blocked = bool(reason) and reason != 'no weld command yet' or self.interlock.estop
        m.reason = reason if m.command_blocked else r.reason
        self.state_pub.publish(m)
        self.published += 1

    # -- diagnostics -----------------------------------------------------------------------------
    def driver_status(self):
        r = self.reading
        if self.interlock.estop:
            return WARN, 'e-stop: arc and gas off'
        if self.interlock.fault:
            return ERROR, f'weld outputs off: {self.interlock.fault}'
        if self.last_reason.startswith(('arc dropped', 'post flow')):
            return ERROR, f'arc dropped by the interlock ({self.interlock.last_drop}); off until re-armed'
        if r is not None and r.board_fault:
            return ERROR, 'arc lost: the arc went out with the contactor closed (board fault until arc off)'
        if r is not None and r.watchdog and self.interlock.gate.commands:
            return WARN, "the weld board's watchdog opened both relays (no command from this host in time)"
        if r is not None and not r.valid:
            return WARN, f'read-back out of range (published valid=false): {r.reason}'
        reason = self.last_reason
        if reason:
            if reason == 'no weld command yet' or (self.interlock.gate.latched == 'stale' and not any(self.interlock.gate.last_command)):
                return OK, f'idle: {reason}; arc and gas off'
            return WARN, f'arc and gas held off: {reason}'
        if r is None:
            return OK, 'streaming'
        return OK, (f'streaming; gas {"on" if r.gas_on else "off"}, arc '
                    + ('established' if r.arc_established else 'striking' if r.arc_on else 'off'))

    def driver_values(self):
        r = self.reading
        vals = [('samples_published', str(self.published)), ('commands_received', str(self.interlock.gate.commands)),
                ('outputs_sent', str(self.sent)), ('outputs', f'gas {bool(self.last_bits & P.WELD_GAS)}, '
                                                           f'arc {bool(self.last_bits & P.WELD_ARC)}'),
                ('held_off_reason', self.last_reason or '-'), ('stale_events', str(self.interlock.gate.stale_events)),
                ('estop', str(self.interlock.estop)), ('arc_lost_events', str(self.arc_lost_seen)),
                ('expected_publisher', self.expected)] + self.interlock.values()
        if r is not None:
            vals += [('arc_established', str(r.arc_established)), ('gas_flow', str(r.gas_flow)),
                     ('current_a', f'{r.current:.1f}'), ('voltage_v', f'{r.voltage:.2f}'),
                     ('board_watchdog', str(r.watchdog)), ('board_fault', str(r.board_fault))]
        return vals


def main(args=None):
    run(WeldDriver, args)


if __name__ == '__main__':
    main()
