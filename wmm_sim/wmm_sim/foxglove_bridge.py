"""The live view of ``make sim ARGS=--view`` (issue 16, item 3): our topics as Foxglove WebSocket channels.
ROS-free (the ROS glue is ``wmm_sim.nodes.foxglove_view``).

Every topic of the contract (``wmm_control.topics.TOPICS``) is served as it is in a bag: the CDR bytes
as received, with the ``ros2msg`` schema rosbag2 writes (``wmm_sim.bag.definitions``), so Foxglove
decodes them itself and one layout (``wmm_sim/foxglove/wmm_layout.json``) serves the live view and the
committed bags alike: the 3D panel shows ``/wmm/sim/markers`` (seam, reference point, platform, torch),
the plots read ``/wmm/tracking_error.e1..e3`` and ``/wmm/platform_error.e4..e6``.

One derived channel that no bag has: ``/wmm/view/torch`` (JSON), the torch speed over the ground
|V_E| (paper Eq. 17, ``wmm_control.kinematics.torch_world_velocity``) from the platform's pose and
twist (``/wmm/sim/ground_truth`` in the sim, else ``/wmm/odom``) and the arm's joint angles and rates
(``/wmm/joint_states``), in mm/s as the paper's speed claims.

The server binds 127.0.0.1 only. ``make sim`` runs in a private network namespace whose loopback is
its own: ``wmm_sim.socket_relay`` carries the host's 127.0.0.1:PORT into it (README, "Looking at a
running sim").
"""
from __future__ import annotations

import math
from typing import Dict, Optional, Sequence

DEFAULT_PORT = 8765
HOST = '127.0.0.1'
TORCH_TOPIC = '/wmm/view/torch'
TORCH_SCHEMA = {
    'type': 'object',
    'title': 'wmm_view/TorchSpeed',
    'properties': {
        'stamp_s': {'type': 'number', 'description': 'time of the platform/joint samples [s]'},
        'speed_mm_s': {'type': 'number', 'description': 'torch speed over the ground |V_E| (Eq. 17) [mm/s]'},
        'vx_mm_s': {'type': 'number', 'description': 'world X velocity of the torch tip E [mm/s]'},
        'vy_mm_s': {'type': 'number', 'description': 'world Y velocity of the torch tip E [mm/s]'},
        'x_m': {'type': 'number', 'description': 'world X of E [m]'},
        'y_m': {'type': 'number', 'description': 'world Y of E [m]'},
    },
}


def ros2msg_schema(type_name: str) -> bytes:
    """The schema text of ``type_name`` as rosbag2 stores it (the installed .msg files)."""
    from wmm_sim.bag.definitions import full_message_definition
    return full_message_definition(type_name).encode('utf-8')


class TorchSpeed:
    """|V_E| from the latest platform state and joint state (whichever arrives second triggers)."""

    def __init__(self, geometry=None):
        from wmm_control.params import Geometry
        self.g = geometry or Geometry()
        self.platform = None     # (t, (X, Y, Phi), v, w)
        self.joints = None       # (t, theta, theta_dot)

    def on_platform(self, t: float, x: float, y: float, phi: float, v: float, w: float) -> Optional[dict]:
        self.platform = (t, (x, y, phi), v, w)
        return self._value(t)

    def on_joints(self, t: float, theta: Sequence[float], theta_dot: Sequence[float]) -> Optional[dict]:
        if len(theta) < 3 or len(theta_dot) < 3:
            return None          # malformed: no value rather than a wrong one
        self.joints = (t, tuple(theta[:3]), tuple(theta_dot[:3]))
        return None

    def _value(self, t: float) -> Optional[dict]:
        from wmm_control.kinematics import torch_world_pose, torch_world_velocity
        if self.platform is None or self.joints is None:
            return None
        _, pose, v, w = self.platform
        _, th, thd = self.joints
        vals = (*pose, v, w, *th, *thd)
        if not all(math.isfinite(float(x)) for x in vals):
            return None
        vx, vy, _ = torch_world_velocity(pose, v, w, th, thd, self.g)
        xe, ye, _ = torch_world_pose(pose, th, self.g)
        return {'stamp_s': float(t), 'speed_mm_s': 1000.0 * math.hypot(vx, vy), 'vx_mm_s': 1000.0 * vx,
                'vy_mm_s': 1000.0 * vy, 'x_m': float(xe), 'y_m': float(ye)}


class ViewServer:
    """A Foxglove WebSocket server on 127.0.0.1:``port`` with one channel per topic (own context)."""

    def __init__(self, port: int = DEFAULT_PORT, name: str = 'wmm'):
        import foxglove
        from foxglove import Context
        if not 0 <= int(port) <= 65535:
            raise ValueError(f'port {port} is not valid; valid values: 0..65535 (0: any free port)')
        self._foxglove = foxglove
        self.context = Context()
        self.server = foxglove.start_server(name=name, host=HOST, port=int(port), context=self.context)
        self.channels: Dict[str, object] = {}
        self.logged: Dict[str, int] = {}

    @property
    def port(self) -> int:
        return self.server.port

    def add_cdr_topic(self, topic: str, type_name: str, schema: Optional[bytes] = None) -> None:
        """Advertise ``topic`` carrying CDR messages of the ROS type ``type_name``."""
        from foxglove import Channel, Schema
        schema = ros2msg_schema(type_name) if schema is None else schema
        self.channels[topic] = Channel(topic, message_encoding='cdr', context=self.context,
                                       schema=Schema(name=type_name, encoding='ros2msg', data=schema))

    def add_json_topic(self, topic: str, json_schema: dict) -> None:
        from foxglove import Channel
        self.channels[topic] = Channel(topic, schema=json_schema, context=self.context)

    def log(self, topic: str, msg, log_time_ns: Optional[int] = None) -> None:
        """Send ``msg`` (CDR bytes, or a dict on a JSON channel) to the clients subscribed to ``topic``."""
        ch = self.channels[topic]
        ch.log(msg, log_time=log_time_ns)
        self.logged[topic] = self.logged.get(topic, 0) + 1

    def stop(self) -> None:
        for ch in self.channels.values():
            try:
                ch.close()
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass
        self.server.stop()
