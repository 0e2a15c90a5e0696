"""The e-stop inputs of every node that must stop on them (controllers, motor drivers, weld driver,
weld supervisor, the sim's power source): written once.

Two sources (topic table): the robot's own ``/wmm/estop`` (in the robot's namespace) and the
shop-wide ``/wmm/shop_estop`` (global). Pressed while either says so: a release of one never clears
the other. Each is read twice: volatile, which matches every publisher, and transient-local, so that a
transient-local publisher (the recommended one) hands a node started after the press the latched
state (a transient-local reader does not match a volatile writer).
"""
from __future__ import annotations

from typing import Callable, Dict, Optional

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool

from wmm_control import topics

SOURCES = (topics.ESTOP, topics.SHOP_ESTOP)


def latched_qos() -> QoSProfile:
    """The transient-local reader of an e-stop topic (the latched state of a late joiner)."""
    return QoSProfile(depth=topics.ESTOP_LATCHED_DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class EstopInputs:
    """Subscribes ``node`` to both e-stops; ``pressed`` is true while either says so.

    ``on_message(msg, source)`` runs after every message, with ``pressed_by`` already updated (the
    node decides what a press or a release does: latch, zero its board, drop the arc)."""

    def __init__(self, node, on_message: Optional[Callable[[Bool, str], None]] = None):
        self.pressed_by: Dict[str, bool] = dict.fromkeys(SOURCES, False)
        self._on_message = on_message
        self.subscriptions = [node.create_subscription(Bool, topics.local(source),
                                                       lambda msg, s=source: self._on(msg, s), qos)
                              for source in SOURCES for qos in (topics.QOS_DEPTH, latched_qos())]

    @property
    def pressed(self) -> bool:
        return any(self.pressed_by.values())

    def _on(self, msg: Bool, source: str) -> None:
        self.pressed_by[source] = bool(msg.data)
        if self._on_message is not None:
            self._on_message(msg, source)


__all__ = ['EstopInputs', 'SOURCES', 'latched_qos']
