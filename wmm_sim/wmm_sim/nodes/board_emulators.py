"""board_emulators: the WMM boards on pseudo-terminals, for the drivers to talk to (``make sim --hil``).

Starts the touch-sensor, arm (two interfaces), base and weld board emulators of ``wmm_sim.emulators``,
each advertised through a symlink path (parameters ``*_path``; '' disables a board; ``boards`` lists
the ones to run, e.g. ``['weld']`` for ``make sim --hil``), and publishes their state on /diagnostics.
The weld board's power source is ``wmm_sim.power_source`` (parameters ``weld_*``). Standalone device models: the arm integrates its applied joint rates, the base
turns its wheels at ``base_wheel_speed``; the touch sensor reads ``touch_e2``/``touch_e3`` in contact.
A physics sim that wants to drive the boards embeds the emulators (Python API) instead.

Fault injection on command (no ros2 CLI needed: any parameter client works)::

    inject := '<board>:<fault>[:<count or seconds>]'   board: touch|arm_joints|arm_motors|base|weld
    faults: garbage, bad_crc, truncated (count), stall, vanish, reset (seconds; vanish and reset power-cycle
    the board: counters and device clock from 0, silent until the host asks again);
    weld only: no_ignition (count: the next strikes fail), arc_drop (seconds: the burning arc goes out now,
    or the next one that long after it is established)
"""
from __future__ import annotations

import math
from typing import Dict

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node

from wmm_control import topics
from wmm_drivers import conversions as C
from wmm_drivers import protocol as P
from wmm_sim import emulators as E

BOARDS = ('touch', 'arm_joints', 'arm_motors', 'base', 'weld')


def parse_fault(text: str):
    """'base:vanish:2' -> ('base', 'vanish', 2.0); ValueError with a reason otherwise."""
    parts = text.strip().split(':')
    if len(parts) not in (2, 3):
        raise ValueError(f"inject must be '<board>:<fault>[:<n>]', got {text!r}")
    board, fault = parts[0], parts[1]
    if board not in BOARDS:
        raise ValueError(f'unknown board {board!r}; boards: {", ".join(BOARDS)}')
    known = E.WeldBoardEmulator.FAULTS if board == 'weld' else E.FAULTS
    if fault not in known:
        raise ValueError(f'unknown fault {fault!r} for the {board} board; faults: {", ".join(known)}')
    try:
        value = float(parts[2]) if len(parts) == 3 else (0.0 if fault == 'arc_drop' else 1.0)
    except ValueError:
        raise ValueError(f'fault amount must be a number, got {parts[2]!r}') from None
    if not (math.isfinite(value) and (value > 0 or (fault == 'arc_drop' and value == 0))):
        raise ValueError(f'fault amount must be > 0, got {value!r}')
    return board, fault, value


class BoardEmulatorsNode(Node):
    def __init__(self):
        super().__init__('board_emulators')

        def dbl(name, default, desc, lo, hi):
            self.declare_parameter(name, float(default), ParameterDescriptor(
                description=desc, floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]))
        self.declare_parameter('touch_path', '/tmp/wmm/touch', ParameterDescriptor(description='symlink of the touch board ('' = off)'))
        self.declare_parameter('arm_joints_path', '/tmp/wmm/arm_joints', ParameterDescriptor(description='symlink of the arm joint-encoder interface'))
        self.declare_parameter('arm_motors_path', '/tmp/wmm/arm_motors', ParameterDescriptor(description='symlink of the arm motor interface'))
        self.declare_parameter('base_path', '/tmp/wmm/base', ParameterDescriptor(description='symlink of the base board'))
        self.declare_parameter('weld_path', '/tmp/wmm/weld', ParameterDescriptor(description='symlink of the weld board'))
        from rcl_interfaces.msg import ParameterType
        self.declare_parameter('boards', list(BOARDS), ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY, description='boards to emulate: ' + ', '.join(BOARDS)))
        self.declare_parameter('baud', 115200, ParameterDescriptor(description='baud rate the boards expect'))
        dbl('rate_hz', 100.0, 'sample rate of every board [Hz]', 1.0, 2000.0)
        dbl('watchdog_s', 0.2, 'motor watchdog timeout [s]', 0.01, 10.0)
        dbl('roller_radius', 0.01545, 'roller radius r_r of the touch sensor [m]', 0.001, 0.1)
        dbl('touch_e2', 0.0, 'standalone touch sensor: lateral error e2 [m]', -0.02, 0.02)
        dbl('touch_e3', 0.0, 'standalone touch sensor: heading error e3 [rad]', -0.8, 0.8)
        dbl('adc_noise_counts', 0.0, 'Gaussian ADC noise [counts]', 0.0, 100.0)
        dbl('base_wheel_speed', 0.3, 'standalone base: both wheels turn at this speed [rad/s]', -20.0, 20.0)
        from wmm_sim.power_source import PowerSourceConfig
        ps = PowerSourceConfig()
        dbl('weld_ignition_delay_s', ps.ignition_delay_s, 'power source: contactor closed -> arc established [s]',
            0.0, 5.0)
        dbl('weld_current_a', ps.current_a, 'power source: weld current while the arc burns [A]', 0.0, 500.0)
        dbl('weld_voltage_v', ps.voltage_v, 'power source: arc voltage while the arc burns [V]', 0.0, 80.0)
        self.declare_parameter('inject', '', ParameterDescriptor(
            description="fault '<board>:<fault>[:<count|seconds>]', e.g. 'base:vanish:2.0'"))

        g = lambda n: self.get_parameter(n).value
        wanted = [str(b) for b in g('boards')]
        unknown = [b for b in wanted if b not in BOARDS]
        if unknown:
            raise ValueError(f'boards {unknown} unknown; boards: {", ".join(BOARDS)}')
        on = lambda board: board in wanted and bool(g(f'{board}_path'))
        common = dict(rate_hz=g('rate_hz'), baud=g('baud'), watchdog_s=g('watchdog_s'))
        self.emulators: Dict[str, E.BoardEmulator] = {}
        self.ifaces: Dict[str, P.BoardKind] = {}
        if on('touch'):
            cal = C.TouchSensorCalibration(roller_radius=g('roller_radius'))
            touch = E.TouchBoardEmulator(g('touch_path'), cal=cal, noise_counts=g('adc_noise_counts'), **common)
            touch.set_tracking_error(g('touch_e2'), g('touch_e3'))
            self.emulators['touch'] = touch
            self.ifaces['touch'] = P.BoardKind.TOUCH
        if on('arm_joints') or on('arm_motors'):
            arm = E.ArmBoardEmulator(g('arm_joints_path') if on('arm_joints') else None,
                                     g('arm_motors_path') if on('arm_motors') else None,
                                     integrate=True, **common)
            self.emulators['arm_joints'] = self.emulators['arm_motors'] = arm
            self.ifaces['arm_joints'], self.ifaces['arm_motors'] = P.BoardKind.ARM_JOINTS, P.BoardKind.ARM_MOTORS
        if on('base'):
            base = E.BaseBoardEmulator(g('base_path'), integrate=True, **common)
            base.set_sensor_state(right_speed=g('base_wheel_speed'), left_speed=g('base_wheel_speed'))
            self.emulators['base'] = base
            self.ifaces['base'] = P.BoardKind.BASE
        if on('weld'):
            power = PowerSourceConfig(ignition_delay_s=g('weld_ignition_delay_s'), current_a=g('weld_current_a'),
                                      voltage_v=g('weld_voltage_v'))
            self.emulators['weld'] = E.WeldBoardEmulator(g('weld_path'), power=power, **common)
            self.ifaces['weld'] = P.BoardKind.WELD
        for emu in set(self.emulators.values()):
            emu.start()
            for name, path in emu.paths().items():
                self.get_logger().info(f'{name} board emulated on {path}')
        self.add_on_set_parameters_callback(self._on_params)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.local(topics.DIAGNOSTICS), topics.QOS_DEPTH)
        self.create_timer(1.0, self._diagnostics)

    def _on_params(self, params):
        for prm in params:
            if prm.name == 'inject' and prm.value:
                try:
                    board, fault, value = parse_fault(prm.value)
                    emu = self.emulators.get(board)
                    if emu is None:
                        raise ValueError(f'board {board!r} is not emulated (its path is empty)')
                    emu.inject(fault, count=max(1, int(value)), duration=value, interface=self.ifaces[board])
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                self.get_logger().warn(f'fault injected: {prm.value}')
            elif prm.name in ('touch_e2', 'touch_e3') and 'touch' in self.emulators:
                e2 = prm.value if prm.name == 'touch_e2' else self.get_parameter('touch_e2').value
                e3 = prm.value if prm.name == 'touch_e3' else self.get_parameter('touch_e3').value
                self.emulators['touch'].set_tracking_error(e2, e3)
        return SetParametersResult(successful=True)

    def _diagnostics(self):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        for board, emu in self.emulators.items():
            kind = self.ifaces[board]
            values = {'path': emu.ports[kind].path, 'streaming': str(emu.streaming(kind)),
                      'vanished': str(emu.vanished), 'watchdog_tripped': str(emu.watchdog_tripped),
                      'watchdog_trips': str(emu.watchdog_trips), 'commands_received': str(emu.commands_received),
                      'frames_rejected': str(sum(emu.rejected().values()))}
            if hasattr(emu, 'last_command'):
                values['applied'] = ' '.join(f'{v:.4f}' for v in emu.last_command())
            if isinstance(emu, E.WeldBoardEmulator):
                st = emu.state()
                values.update(gas_on=str(st.gas_on), arc_on=str(st.arc_on), arc_established=str(st.arc_established),
                              current_a=f'{st.current:.1f}', voltage_v=f'{st.voltage:.2f}', arc_lost=str(st.arc_lost))
            level = DiagnosticStatus.WARN if emu.vanished else DiagnosticStatus.OK
            arr.status.append(DiagnosticStatus(level=level, name=f'board_emulators: {board}',
                                               message='vanished (fault)' if emu.vanished else 'up',
                                               hardware_id=values['path'],
                                               values=[KeyValue(key=k, value=v) for k, v in values.items()]))
        self.diag_pub.publish(arr)

    def shutdown(self):
        for emu in set(self.emulators.values()):
            emu.stop()


def main(args=None):
    from wmm_control.exit_deadline import teardown_deadline
    from rclpy.executors import SingleThreadedExecutor
    from wmm_control.nodes.common import build_node, init_ros, shutdown_executor, shutdown_is_normal, \
        spin_until_stopped
    init_ros(args)
    node = None
    executor = SingleThreadedExecutor()
    try:
        with shutdown_is_normal():        # also a signal while the node is being built (RCLError)
            node = build_node(BoardEmulatorsNode)
            executor.add_node(node)
            spin_until_stopped(executor)
    finally:
        if node is not None:
            node.shutdown()
        teardown_deadline(0)          # a DDS teardown that livelocks must not keep the process
        shutdown_executor(executor)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == '__main__':
    main()
