"""DirectWait: wait() blocks until something is queued and takes it all; take_all() takes what is already
queued without waiting (the composed bus loop's e-stop check after each batch: an empty zero-timeout rcl
wait cost ~60 us there, most of it per step)."""
import time

import pytest

pytest.importorskip('rclpy')

from std_msgs.msg import Int32  # noqa: E402


@pytest.fixture
def pair(rclpy_session):
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    node = rclpy.create_node('direct_wait_test')
    got = []
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    subs = [node.create_subscription(Int32, f'direct_wait_test/in{i}', got.append, qos) for i in range(2)]
    pubs = [node.create_publisher(Int32, f'direct_wait_test/in{i}', qos) for i in range(2)]
    deadline = time.monotonic() + 20.0
    while any(p.get_subscription_count() < 1 for p in pubs):      # matched (intra-participant: quick)
        assert time.monotonic() < deadline, 'publishers never matched their subscriptions'
        time.sleep(0.01)
    yield node, subs, pubs, got
    node.destroy_node()


def test_take_all_takes_every_queued_message_in_queue_order_and_nothing_when_empty(pair):
    from wmm_control.nodes.direct_wait import DirectWait
    node, subs, pubs, got = pair
    wait = DirectWait(node, subs)
    assert wait.take_all() == 0 and got == []
    for k in (1, 2, 3):
        pubs[1].publish(Int32(data=10 + k))
    pubs[0].publish(Int32(data=1))
    deadline = time.monotonic() + 20.0
    n = 0
    while n < 4:                       # delivery is asynchronous: take what is there until all four came
        assert time.monotonic() < deadline, f'took {n} of 4'
        n += wait.take_all()
        if n < 4:
            wait.wait_ready(0.1)
    assert n == 4
    assert sorted(m.data for m in got) == [1, 11, 12, 13]
    assert [m.data for m in got if m.data > 10] == [11, 12, 13]      # each queue in publish order
    assert wait.take_all() == 0


def test_wait_blocks_until_a_message_is_queued_then_takes_it(pair):
    from wmm_control.nodes.direct_wait import DirectWait
    node, subs, pubs, got = pair
    wait = DirectWait(node, subs)
    t = time.monotonic()
    assert wait.wait(0.2) == 0                    # nothing published: the timeout
    assert time.monotonic() - t >= 0.15
    pubs[0].publish(Int32(data=7))
    deadline = time.monotonic() + 20.0
    n = 0
    while n == 0:
        assert time.monotonic() < deadline
        n = wait.wait(1.0)
    assert n == 1 and [m.data for m in got] == [7]
