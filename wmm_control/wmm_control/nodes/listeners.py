"""Which of a node's publishers have subscribers, so a message nobody reads is neither built nor sent.

Why: in rclpy on Fast DDS a publish costs about 20 us of Python-to-C conversion and serialisation even
with no subscriber, plus about 30 us per subscriber (measured by bench/bench_graph.py's DDS floor). In
the lockstep simulation every step is on the critical path, and topics such as the ground truth or the
platform's sliding surfaces often have no subscriber at all (no recorder, no RViz). The counts are
refreshed on a steady timer, so a late ``ros2 topic echo`` gets messages within ``period_s``; the QoS
is volatile, so a skipped message was one nobody could have received.
"""
from __future__ import annotations

from typing import Iterable

from rclpy.clock import Clock, ClockType

DEFAULT_PERIOD_S = 0.25


class ListenedPublishers:
    """``pub in listened`` is True when ``pub`` had at least one subscriber at the last refresh."""

    def __init__(self, node, publishers: Iterable, period_s: float = DEFAULT_PERIOD_S):
        self._pubs = list(publishers)
        self._active = set()
        self.refresh()
        node.create_timer(period_s, self.refresh, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def refresh(self) -> None:
        self._active = {p for p in self._pubs if p.get_subscription_count() > 0}

    def __contains__(self, pub) -> bool:
        return pub in self._active
