"""weld_driver: WELD_COMMAND (gas_on, arc_on) -> weld board relays; weld board samples -> WELD_STATE.

The weld board sits beside the welding power source (doc/protocol.md): gas valve and arc contactor
relays, the power source's "arc established" and the gas flow switch as inputs, weld current and
arc voltage read-back. What reaches the relays is decided by ``conversions.WeldCommandGate`` (the
same ROS-free policy the sim uses): arc and gas off while ``/wmm/estop`` is true, when no command
came for ``command_timeout_s``, after deactivate / port loss, and then until a command with
``arc_on = false`` re-arms. The gated outputs are sent on every command and every
``refresh_period_s``, so the board's own watchdog (200 ms) opens both relays only when this host is
gone. Each board sample becomes one ``WeldState`` stamped when the board took it.
"""
from __future__ import annotations

import threading
import time
from dataclasses import fields

from rclpy.clock import Clock, ClockType
from std_msgs.msg import Bool
from wmm_msgs.msg import WeldCommand, WeldState

from wmm_control import topics
from wmm_control.nodes.estop_inputs import EstopInputs
from wmm_drivers import conversions as C
from wmm_drivers import protocol as P
from wmm_drivers.nodes.driver_base import ERROR, OK, WARN, BoardDriver, run

_CAL_DOC = {
    'current_gain': 'weld current read-back [A/count]', 'current_offset': 'weld current at count 0 [A]',
    'voltage_gain': 'arc voltage read-back [V/count]', 'voltage_offset': 'arc voltage at count 0 [V]',
    'adc_max': 'full-scale ADC count of the read-backs',
}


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
        self.cal = default
        self.gate = C.WeldCommandGate(self.p('command_timeout_s'))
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

    def create_interfaces(self):
        self.state_pub = self.create_publisher(WeldState, topics.local(topics.WELD_STATE), topics.QOS_DEPTH)
        self.create_subscription(WeldCommand, topics.local(topics.WELD_COMMAND), self._on_command, topics.QOS_DEPTH)
        self._estops = EstopInputs(self, self._on_estop)     # the robot's and the shop's: either
        steady = Clock(clock_type=ClockType.STEADY_TIME)      # wall time: the robot has no sim time
        self.create_timer(self.p('refresh_period_s'), self._refresh, clock=steady)

    def configure_driver(self):
        kw = {f.name: self.p(f'calibration.{f.name}') for f in fields(C.WeldCalibration)}
        self.cal = C.WeldCalibration(**kw)       # validates: ValueError names the field

    # -- commands --------------------------------------------------------------------------------
    def _on_command(self, msg: WeldCommand):
        with self._lock:
            self.gate.command(bool(msg.gas_on), bool(msg.arc_on), time.monotonic())
            self.setpoints = C.weld_setpoints(msg.current_setpoint, msg.voltage_setpoint)
        self._apply()

    def _on_estop(self, msg: Bool, source: str):
        with self._lock:
            was = self.gate.estop
            self.gate.set_estop(self._estops.pressed)
        if self.gate.estop and not was:
            self.get_logger().error('e-stop: arc and gas off')
        self._apply()

    def _refresh(self):
        self._apply()

    def _apply(self) -> None:
        """Send what the gate allows now (only while active and connected; otherwise the board holds off)."""
        with self._lock:
            self.gate.timeout_s = self.p('command_timeout_s')
            out = self.gate.outputs(time.monotonic())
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
            self.gate.latch('weld driver deactivated')
        return super().on_deactivate(state)

    def on_activate(self, state):
        with self._lock:
            self.gate.latch('weld driver (re)activated')
        return super().on_activate(state)

    def on_link_lost(self):
        with self._lock:
            self.gate.latch('weld board port lost')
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
        m.command_blocked = bool(reason) and reason != 'no weld command yet' or self.gate.estop
        m.reason = reason if m.command_blocked else r.reason
        self.state_pub.publish(m)
        self.published += 1

    # -- diagnostics -----------------------------------------------------------------------------
    def driver_status(self):
        r = self.reading
        if self.gate.estop:
            return WARN, 'e-stop: arc and gas off'
        if r is not None and r.board_fault:
            return ERROR, 'arc lost: the arc went out with the contactor closed (board fault until arc off)'
        if r is not None and r.watchdog and self.gate.commands:
            return WARN, "the weld board's watchdog opened both relays (no command from this host in time)"
        if r is not None and not r.valid:
            return WARN, f'read-back out of range (published valid=false): {r.reason}'
        reason = self.last_reason
        if reason:
            if reason == 'no weld command yet' or (self.gate.latched == 'stale' and not any(self.gate.last_command)):
                return OK, f'idle: {reason}; arc and gas off'
            return WARN, f'arc and gas held off: {reason}'
        if r is None:
            return OK, 'streaming'
        return OK, (f'streaming; gas {"on" if r.gas_on else "off"}, arc '
                    + ('established' if r.arc_established else 'striking' if r.arc_on else 'off'))

    def driver_values(self):
        r = self.reading
        vals = [('samples_published', str(self.published)), ('commands_received', str(self.gate.commands)),
                ('outputs_sent', str(self.sent)), ('outputs', f'gas {bool(self.last_bits & P.WELD_GAS)}, '
                                                           f'arc {bool(self.last_bits & P.WELD_ARC)}'),
                ('held_off_reason', self.last_reason or '-'), ('stale_events', str(self.gate.stale_events)),
                ('estop', str(self.gate.estop)), ('arc_lost_events', str(self.arc_lost_seen))]
        if r is not None:
            vals += [('arc_established', str(r.arc_established)), ('gas_flow', str(r.gas_flow)),
                     ('current_a', f'{r.current:.1f}'), ('voltage_v', f'{r.voltage:.2f}'),
                     ('board_watchdog', str(r.watchdog)), ('board_fault', str(r.board_fault))]
        return vals


def main(args=None):
    run(WeldDriver, args)


if __name__ == '__main__':
    main()
