"""listened(): a topic is built and published only while a subscriber is matched."""
import pytest

from wmm_control.nodes.listeners import listened


class FakePublisher:
    def __init__(self, subscribers=0):
        self.subscribers = subscribers

    def get_subscription_count(self):
        return self.subscribers


def test_follows_the_matched_subscriber_count_at_each_call():
    pub = FakePublisher(0)
    assert not listened(pub)
    pub.subscribers = 1           # `ros2 topic echo` matched: the very next publish goes out
    assert listened(pub)
    pub.subscribers = 0
    assert not listened(pub)


@pytest.mark.graph
def test_a_real_publisher_sees_a_subscriber_of_the_same_process():
    import rclpy
    from std_msgs.msg import Header
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node('listeners_test', context=ctx)
        pub = node.create_publisher(Header, '/wmm_test/listened', 10)
        assert not listened(pub)
        node.create_subscription(Header, '/wmm_test/listened', lambda m: None, 10)
        import time
        deadline = time.monotonic() + 10
        while not listened(pub) and time.monotonic() < deadline:
            time.sleep(0.01)   # polling the match state, not a fixed sleep
        assert listened(pub)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
