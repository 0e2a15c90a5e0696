"""arm_driver: ARM_JOINT_VELOCITY_CMD -> arm board motor interface (th1', th2', th3').

The arm board is one composite USB device with two serial interfaces (doc/protocol.md): joint
encoders (joint_sensor_driver) and joint servos (this node), so each lifecycle node owns its port.
The motor interface streams ArmMotorStatus (applied rates, watchdog flag) for the diagnostics, and
its ``last_cmd_sequence`` is checked: while the board's outputs are live (no WATCHDOG flag) it must be
one of the last 256 sequence numbers this driver sent. Anything else means the servos applied a
command this driver did not send (another host or process on the port): ERROR diagnostic (for 2 s after
the last mismatch, ``cmd_sequence_mismatches`` counts them) and zero is sent at once. Command gating:
see motor_command (stamp, safe_stop, single expected publisher, e-stop).
"""
from __future__ import annotations

from wmm_msgs.msg import JointVelocityCommand

from wmm_control import topics
from wmm_drivers import protocol as P
import time

from wmm_drivers.nodes.driver_base import ERROR, WARN, BoardDriver, run
from wmm_drivers.nodes.motor_command import MotorCommandForwarder


class ArmDriver(BoardDriver):
    BOARD = P.BoardKind.ARM_MOTORS
    DEFAULT_PORT = '/dev/wmm_arm_motors'
    NODE_NAME = topics.ARM_DRIVER
    PUBLISH_WHILE_FAULTED = False      # its motor status publishes nothing; a faulted board's is not checked

    def declare_driver_parameters(self):
        self._declare('max_joint_rate', 2.0, 'commands above this |th\'| [rad/s] are refused (read-only)',
                      (0.0, 20.0), read_only=True)
        self.board_flags = 0
        self.seq_mismatches = 0
        self._mismatch: tuple = (0.0, '')
        self.applied = (0.0, 0.0, 0.0)

    def create_interfaces(self):
        self.cmd = MotorCommandForwarder(self, self._send_cmd, 3, 'max_joint_rate', topics.ARM_JOINT_VELOCITY_CMD,
                                         topics.MANIPULATOR_CONTROLLER)
        self.create_subscription(JointVelocityCommand, topics.local(topics.ARM_JOINT_VELOCITY_CMD), self._on_cmd,
                                 topics.QOS_DEPTH)

    def _send_cmd(self, seq, vals):
        return self.link is not None and self.link.send(P.JointVelocityCmd(seq, tuple(vals)))

    def _on_cmd(self, msg: JointVelocityCommand):
        self.cmd.forward(list(msg.velocity), msg.header.stamp, msg.safe_stop)

    def send_zero(self):
        self.cmd.zero()

    def handle_sample(self, msg: P.ArmMotorStatus):
        self.board_flags = msg.flags
        self.applied = msg.applied
        live = not msg.flags & P.FLAG_WATCHDOG          # outputs zero: an old sequence does not matter
        if live and msg.last_cmd_sequence not in self.cmd.recent_seqs:
            self.seq_mismatches += 1
            why = (f'board applied last_cmd_sequence {msg.last_cmd_sequence}, which this driver did not send '
                   f'(another host or process on {self.p("port")}?): zero sent')
            if self._mismatch[1] != why:
                self.get_logger().error(why)
            self._mismatch = (time.monotonic(), why)
            self.cmd.zero()

    def driver_status(self):
        t, why = self._mismatch
        if why and time.monotonic() - t < 2.0:
            return ERROR, why
        if self.board_flags & P.FLAG_WATCHDOG and not self.cmd.zeroed_for_timeout:
            return WARN, 'board motor watchdog tripped: outputs zero'
        return self.cmd.status()

    def driver_values(self):
        return [('board_watchdog', str(bool(self.board_flags & P.FLAG_WATCHDOG))),
                ('applied_rates', ' '.join(f'{v:.4f}' for v in self.applied)),
                ('cmd_sequence_mismatches', str(self.seq_mismatches))] + self.cmd.values()


def main(args=None):
    run(ArmDriver, args)


if __name__ == '__main__':
    main()
