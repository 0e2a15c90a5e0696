"""Publish a tools-only topic only when someone subscribes, so a message nobody reads is neither built
nor sent.

Why: in rclpy on Fast DDS a publish costs about 20 us of Python-to-C conversion and serialisation even
with no subscriber, plus about 30 us per subscriber (bench/bench_dds_floor.py). In the lockstep
simulation every step is on the critical path, and topics such as the ground truth or the platform's
sliding surfaces often have no subscriber (no recorder, no RViz). The check asks the writer for its
matched readers at publish time (under 1 us), so it is exact: with the volatile QoS of every data
topic, a publish with no matched reader would have reached no one, and a ``ros2 topic echo`` gets the
next message as soon as it is matched. (In the composed lockstep the in-process bus answers for the
publisher while the sim steps: the count of the loop's last turn, see ``wmm_sim.inprocess_bus``.)
"""
from __future__ import annotations


def listened(pub) -> bool:
    """True when the publisher ``pub`` has at least one matched subscriber now."""
    return pub.get_subscription_count() > 0
