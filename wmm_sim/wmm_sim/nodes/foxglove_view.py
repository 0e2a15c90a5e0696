"""``foxglove_view``: the graph's topics to Foxglove over WebSocket on 127.0.0.1 (``make sim ARGS=--view``).

ROS glue over :mod:`wmm_sim.foxglove_bridge`: one serialized (``raw=True``) best-effort subscription
per topic of the contract, whose CDR bytes go to the Foxglove channel of the same name with the
``ros2msg`` schema; plus ``/wmm/view/torch`` (torch speed, Eq. 17) from the platform state and
``/wmm/joint_states``. Best-effort, volatile subscriptions match every publisher and never gate the
lockstep. Parameters (read-only after start): ``port`` (0..65535, 0 = any free port),
``topics`` (default: every topic of ``wmm_control.topics.TOPICS``), ``platform_source``
(``ground_truth`` in simulation | ``odom`` on the robot).
"""
from __future__ import annotations

import sys
from typing import Optional, Sequence

import rclpy
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from wmm_control import topics as T
from wmm_sim import foxglove_bridge as fb

NODE_NAME = 'wmm_foxglove_view'
PLATFORM_SOURCES = {'ground_truth': T.SIM_GROUND_TRUTH, 'odom': T.ODOM}


def _stamp_s(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


class FoxgloveView(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        S, SA, I = (ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_STRING_ARRAY,  # noqa: E741
                    ParameterType.PARAMETER_INTEGER)
        self.declare_parameter('port', fb.DEFAULT_PORT, ParameterDescriptor(
            type=I, read_only=True, description='WebSocket port on 127.0.0.1 (0: any free port)',
            integer_range=[IntegerRange(from_value=0, to_value=65535, step=1)]))
        self.declare_parameter('topics', [t.name for t in T.TOPICS], ParameterDescriptor(
            type=SA, read_only=True, description='topics of the contract to serve'))
        self.declare_parameter('platform_source', 'ground_truth', ParameterDescriptor(
            type=S, read_only=True, description='platform state of the torch speed: ground_truth (sim) | odom'))
        self.add_on_set_parameters_callback(
            lambda params: SetParametersResult(successful=False, reason='foxglove_view parameters are read-only'))
        by_name = {t.name: t for t in T.TOPICS}
        wanted = list(self.get_parameter('topics').value)
        unknown = [t for t in wanted if t not in by_name]
        source = self.get_parameter('platform_source').value
        if unknown:
            raise ValueError(f'topics {unknown} are not in the topic contract; valid: {", ".join(sorted(by_name))}')
        if source not in PLATFORM_SOURCES:
            raise ValueError(f'platform_source {source!r} is not valid; valid values: {", ".join(PLATFORM_SOURCES)}')
        self.view = fb.ViewServer(port=int(self.get_parameter('port').value))
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
        for name in wanted:
            type_name = by_name[name].type
            self.view.add_cdr_topic(name, type_name)
            # the robot's own topics (its namespace), served under the contract names (one layout for any robot)
            self.create_subscription(T.message_class(type_name), T.local(name), self._forward(name), qos, raw=True)
        self.view.add_json_topic(fb.TORCH_TOPIC, fb.TORCH_SCHEMA)
        self.torch = fb.TorchSpeed()
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState
        self.create_subscription(Odometry, T.local(PLATFORM_SOURCES[source]), self._on_platform, qos)
        self.create_subscription(JointState, T.local(T.JOINT_STATES), self._on_joints, qos)
        self.get_logger().info(f'Foxglove WebSocket on ws://{fb.HOST}:{self.view.port} '
                               f'({len(wanted)} topics + {fb.TORCH_TOPIC})')

    def _forward(self, topic: str):
        def forward(data) -> None:
            self.view.log(topic, bytes(data), self.get_clock().now().nanoseconds)
        return forward

    def _on_platform(self, od) -> None:
        q = od.pose.pose.orientation
        import math
        phi = 2.0 * math.atan2(q.z, q.w)          # planar: rotation about z only
        v = self.torch.on_platform(_stamp_s(od.header), od.pose.pose.position.x, od.pose.pose.position.y, phi,
                                   od.twist.twist.linear.x, od.twist.twist.angular.z)
        if v is not None:
            self.view.log(fb.TORCH_TOPIC, v, self.get_clock().now().nanoseconds)

    def _on_joints(self, js) -> None:
        self.torch.on_joints(_stamp_s(js.header), list(js.position), list(js.velocity))

    def close(self) -> None:
        self.view.stop()


def main(argv: Optional[Sequence[str]] = None) -> int:
    from rclpy.exceptions import ParameterException
    from wmm_control.nodes.common import shutdown_is_normal
    argv = list(sys.argv if argv is None else argv)
    try:
        rclpy.init(args=argv)
    except RuntimeError as exc:
        print(f'foxglove_view: bad ROS arguments: {str(exc).splitlines()[0]}', file=sys.stderr, flush=True)
        return 2
    node = None
    code = 0
    try:
        with shutdown_is_normal():
            node = FoxgloveView()
            rclpy.spin(node)
    except (ParameterException, ValueError, TypeError) as exc:    # a bad parameter: one line
        print(f'foxglove_view: {exc}', file=sys.stderr, flush=True)
        code = 2
    except RuntimeError as exc:                     # the port taken (a shutdown is normal, above)
        print(f'foxglove_view: {exc}', file=sys.stderr, flush=True)
        code = 1
    finally:
        from wmm_control.exit_deadline import teardown_deadline
        if node is not None:
            node.close()
        teardown_deadline(code)         # a DDS teardown that livelocks must not keep the process
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
