"""board_emulators: the WMM boards on pseudo-terminals, for the drivers to talk to (``make sim --hil``).

Starts the touch-sensor, arm (two interfaces) and base board emulators of ``wmm_sim.emulators``, each
advertised through a symlink path (parameters ``*_path``; '' disables a board), and publishes their
state on /diagnostics. Standalone device models: the arm integrates its applied joint rates, the base
turns its wheels at ``base_wheel_speed``; the touch sensor reads ``touch_e2``/``touch_e3`` in contact.
A physics sim that wants to drive the boards embeds the emulators (Python API) instead.

Fault injection on command (no ros2 CLI needed: any parameter client works)::

    inject := '<board>:<fault>[:<count or seconds>]'   board: touch|arm_joints|arm_motors|base
    faults: garbage, bad_crc, truncated (count), stall, vanish (seconds)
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

BOARDS = ('touch', 'arm_joints', 'arm_motors', 'base')


def parse_fault(text: str):
    """'base:vanish:2' -> ('base', 'vanish', 2.0); ValueError with a reason otherwise."""
    parts = text.strip().split(':')
    if len(parts) not in (2, 3):
        raise ValueError(f"inject must be '<board>:<fault>[:<n>]', got {text!r}")
    board, fault = parts[0], parts[1]
    if board not in BOARDS:
        raise ValueError(f'unknown board {board!r}; boards: {", ".join(BOARDS)}')
    if fault not in E.FAULTS:
        raise ValueError(f'unknown fault {fault!r}; faults: {", ".join(E.FAULTS)}')
    value = float(parts[2]) if len(parts) == 3 else 1.0
    if not (math.isfinite(value) and value > 0):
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
        self.declare_parameter('baud', 115200, ParameterDescriptor(description='baud rate the boards expect'))
        dbl('rate_hz', 100.0, 'sample rate of every board [Hz]', 1.0, 2000.0)
        dbl('watchdog_s', 0.2, 'motor watchdog timeout [s]', 0.01, 10.0)
        dbl('roller_radius', 0.01545, 'roller radius r_r of the touch sensor [m]', 0.001, 0.1)
        dbl('touch_e2', 0.0, 'standalone touch sensor: lateral error e2 [m]', -0.02, 0.02)
        dbl('touch_e3', 0.0, 'standalone touch sensor: heading error e3 [rad]', -0.8, 0.8)
        dbl('adc_noise_counts', 0.0, 'Gaussian ADC noise [counts]', 0.0, 100.0)
        dbl('base_wheel_speed', 0.3, 'standalone base: both wheels turn at this speed [rad/s]', -20.0, 20.0)
        self.declare_parameter('inject', '', ParameterDescriptor(
            description="fault '<board>:<fault>[:<count|seconds>]', e.g. 'base:vanish:2.0'"))

        g = lambda n: self.get_parameter(n).value
        common = dict(rate_hz=g('rate_hz'), baud=g('baud'), watchdog_s=g('watchdog_s'))
        self.emulators: Dict[str, E.BoardEmulator] = {}
        self.ifaces: Dict[str, P.BoardKind] = {}
        if g('touch_path'):
            cal = C.TouchSensorCalibration(roller_radius=g('roller_radius'))
            touch = E.TouchBoardEmulator(g('touch_path'), cal=cal, noise_counts=g('adc_noise_counts'), **common)
            touch.set_tracking_error(g('touch_e2'), g('touch_e3'))
            self.emulators['touch'] = touch
            self.ifaces['touch'] = P.BoardKind.TOUCH
        if g('arm_joints_path') or g('arm_motors_path'):
            arm = E.ArmBoardEmulator(g('arm_joints_path') or None, g('arm_motors_path') or None,
                                     integrate=True, **common)
            self.emulators['arm_joints'] = self.emulators['arm_motors'] = arm
            self.ifaces['arm_joints'], self.ifaces['arm_motors'] = P.BoardKind.ARM_JOINTS, P.BoardKind.ARM_MOTORS
        if g('base_path'):
            base = E.BaseBoardEmulator(g('base_path'), integrate=True, **common)
            base.set_sensor_state(right_speed=g('base_wheel_speed'), left_speed=g('base_wheel_speed'))
            self.emulators['base'] = base
            self.ifaces['base'] = P.BoardKind.BASE
        for emu in set(self.emulators.values()):
            emu.start()
            for name, path in emu.paths().items():
                self.get_logger().info(f'{name} board emulated on {path}')
        self.add_on_set_parameters_callback(self._on_params)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.QOS_DEPTH)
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
    from rclpy.executors import ExternalShutdownException
    rclpy.init(args=args)
    node = None
    try:
        node = BoardEmulatorsNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # a signal while the node was being built: the context is gone under create_publisher (RCLError)
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.shutdown()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == '__main__':
    main()
