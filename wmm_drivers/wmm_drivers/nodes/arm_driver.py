"""arm_driver: ARM_JOINT_VELOCITY_CMD -> arm board motor interface (th1', th2', th3').

The arm board is one composite USB device with two serial interfaces (doc/protocol.md): joint
encoders (joint_sensor_driver) and joint servos (this node), so each lifecycle node owns its port.
The motor interface streams ArmMotorStatus (applied rates, watchdog flag) for the diagnostics.
"""
from __future__ import annotations

from wmm_msgs.msg import JointVelocityCommand

from wmm_control import topics
from wmm_drivers import protocol as P
from wmm_drivers.nodes.driver_base import WARN, BoardDriver, run
from wmm_drivers.nodes.motor_command import MotorCommandForwarder


class ArmDriver(BoardDriver):
    BOARD = P.BoardKind.ARM_MOTORS
    DEFAULT_PORT = '/dev/wmm_arm_motors'
    NODE_NAME = topics.ARM_DRIVER

    def declare_driver_parameters(self):
        self._declare('max_joint_rate', 2.0, 'commands above this |th\'| [rad/s] are refused', (0.0, 20.0))
        self.board_flags = 0
        self.applied = (0.0, 0.0, 0.0)

    def create_interfaces(self):
        self.cmd = MotorCommandForwarder(self, self._send_cmd, 3, 'max_joint_rate')
        self.create_subscription(JointVelocityCommand, topics.local(topics.ARM_JOINT_VELOCITY_CMD), self._on_cmd,
                                 topics.QOS_DEPTH)

    def _send_cmd(self, seq, vals):
        return self.link is not None and self.link.send(P.JointVelocityCmd(seq, tuple(vals)))

    def _on_cmd(self, msg: JointVelocityCommand):
        self.cmd.forward(list(msg.velocity))

    def send_zero(self):
        self.cmd.zero()

    def handle_sample(self, msg: P.ArmMotorStatus):
        self.board_flags = msg.flags
        self.applied = msg.applied

    def driver_status(self):
        if self.board_flags & P.FLAG_WATCHDOG and not self.cmd.zeroed_for_timeout:
            return WARN, 'board motor watchdog tripped: outputs zero'
        return self.cmd.status()

    def driver_values(self):
        return [('board_watchdog', str(bool(self.board_flags & P.FLAG_WATCHDOG))),
                ('applied_rates', ' '.join(f'{v:.4f}' for v in self.applied))] + self.cmd.values()


def main(args=None):
    run(ArmDriver, args)


if __name__ == '__main__':
    main()
