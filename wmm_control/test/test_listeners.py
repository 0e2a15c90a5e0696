"""ListenedPublishers: a topic nobody subscribes to is skipped, a new subscriber is seen at the next refresh."""
from rclpy.clock import ClockType

from wmm_control.nodes.listeners import DEFAULT_PERIOD_S, ListenedPublishers


class FakePublisher:
    def __init__(self, subscribers=0):
        self.subscribers = subscribers

    def get_subscription_count(self):
        return self.subscribers


class FakeNode:
    def __init__(self):
        self.timers = []

    def create_timer(self, period, callback, clock=None):
        self.timers.append((period, callback, clock))


def test_membership_follows_the_subscriber_counts_at_each_refresh():
    node = FakeNode()
    quiet, heard = FakePublisher(0), FakePublisher(2)
    lp = ListenedPublishers(node, [quiet, heard])
    assert heard in lp and quiet not in lp          # counted at construction already
    quiet.subscribers, heard.subscribers = 1, 0     # `ros2 topic echo` on one, the other's reader left
    assert heard in lp and quiet not in lp          # unchanged until the next refresh
    period, refresh, clock = node.timers[0]
    refresh()
    assert quiet in lp and heard not in lp
    assert period == DEFAULT_PERIOD_S
    assert clock.clock_type == ClockType.STEADY_TIME   # refreshes while sim time stands still (lockstep)


def test_a_publisher_not_given_is_never_listened():
    lp = ListenedPublishers(FakeNode(), [FakePublisher(1)])
    assert FakePublisher(5) not in lp
