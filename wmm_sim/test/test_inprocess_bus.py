"""The composed process's in-process bus (wmm_sim.inprocess_bus), with stand-ins for rclpy's publishers,
subscriptions and the recorder (no DDS): the rules of its module docstring, one test each."""
from __future__ import annotations

import pytest

from wmm_sim.inprocess_bus import InProcessBus, copy_message, is_message


class Pub:
    """rclpy Publisher stand-in: ``sent`` is what reached DDS; ``readers`` its matched subscriptions."""

    def __init__(self, topic, msg_type, readers=0):
        self.topic_name, self.msg_type, self.readers, self.sent = topic, msg_type, readers, []

    def publish(self, msg):
        if not isinstance(msg, (self.msg_type, bytes)):
            raise TypeError(f'Expected {self.msg_type}, got {type(msg)}')
        self.sent.append(msg)

    def get_subscription_count(self):
        return self.readers


class Handle:
    """A subscription handle: ``queue`` is what DDS brought it (``take_message`` takes from it)."""

    def __init__(self):
        self.queue = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def take_message(self, msg_type, raw):
        return (self.queue.pop(0), {}) if self.queue else None


class Sub:
    def __init__(self, topic, callback, publishers=1, raw=False):
        self.topic_name, self.callback, self.publishers = topic, callback, publishers
        self.msg_type, self.raw, self.handle = None, raw, Handle()

    def get_publisher_count(self):
        return self.publishers


class Recorder:
    """The recorder's topic -> subscription dict the bus reads, and its direct_store(topic) -> f(data,
    received_ns, source_ns), which hands the topic over to the bus (its drain skips it from then on)."""

    def __init__(self):
        self._subs, self.stored, self.handed_over = {}, [], set()

    def record(self, topic):
        self._subs[topic] = Sub(topic, lambda data: self.stored.append((topic, data, None)), raw=True)

    def direct_store(self, topic):
        self.handed_over.add(topic)
        return lambda data, t_recv, t_src: self.stored.append((topic, data, (t_recv, t_src)))


def _error(e1=0.0, sec=0):
    from wmm_msgs.msg import TrackingError
    m = TrackingError(e1=e1)
    m.header.stamp.sec = sec
    return m


# ---------------------------------------------------------------------------------------------- copies
def test_copy_message_copies_nested_messages_and_sequences_and_shares_nothing_mutable():
    from sensor_msgs.msg import CameraInfo, JointState
    from visualization_msgs.msg import Marker, MarkerArray
    js = JointState(name=['joint_1', 'joint_2'], position=[0.1, 0.2], velocity=[0.0, 0.0])
    js.header.stamp.sec = 7
    c = copy_message(js)
    assert c == js and c is not js and c.header is not js.header and c.position is not js.position
    c.position[0] = 9.0
    c.header.stamp.sec = 8
    c.name.append('joint_3')
    assert js.position[0] == 0.1 and js.header.stamp.sec == 7 and js.name == ['joint_1', 'joint_2']
    ma = MarkerArray(markers=[Marker(id=3)])
    cm = copy_message(ma)
    assert cm == ma and cm.markers[0] is not ma.markers[0]
    ci = CameraInfo()
    ci.k[0] = 1.0                        # float64[9]: a numpy array
    cc = copy_message(ci)
    cc.k[0] = 2.0
    assert ci.k[0] == 1.0 and cc.k[0] == 2.0
    assert is_message(js) and not is_message(js.position) and not is_message(3)


# ---------------------------------------------------------------------------------------------- delivery
def test_deliveries_run_in_publish_order_from_run_never_inside_publish():
    from wmm_msgs.msg import JointVelocityCommand, TrackingError
    got = []
    err_pub = Pub('/wmm/tracking_error', TrackingError, readers=2)
    cmd_pub = Pub('/wmm/arm/joint_velocity_cmd', JointVelocityCommand, readers=1)

    def controller(msg):                  # answers each sample: queued behind what is already queued
        got.append(('controller', msg.header.stamp.sec))
        cmd = JointVelocityCommand()
        cmd.header.stamp = msg.header.stamp
        cmd_pub.publish(cmd)
    subs = [Sub('/wmm/tracking_error', controller), Sub('/wmm/tracking_error', lambda m: got.append(('other', m.header.stamp.sec))),
            Sub('/wmm/arm/joint_velocity_cmd', lambda m: got.append(('sim', m.header.stamp.sec)))]
    bus = InProcessBus([err_pub, cmd_pub], subs)
    err_pub.publish(_error(sec=1))
    err_pub.publish(_error(sec=2))
    assert got == [] and len(bus.queue) == 4          # nothing runs inside publish
    assert bus.run() == 6
    assert got == [('controller', 1), ('other', 1), ('controller', 2), ('other', 2), ('sim', 1), ('sim', 2)]
    assert bus.run() == 0 and bus.delivered == 6


def test_run_stops_at_its_limit_and_the_rest_stays_queued():
    from wmm_msgs.msg import TrackingError
    got = []
    pub = Pub('/t', TrackingError, readers=1)
    bus = InProcessBus([pub], [Sub('/t', lambda m: got.append(m.header.stamp.sec))])
    for k in range(5):
        pub.publish(_error(sec=k))
    assert bus.run(limit=2) == 2 and got == [0, 1] and len(bus.queue) == 3
    assert bus.run() == 3 and got == [0, 1, 2, 3, 4]


def test_a_reused_message_mutated_after_publish_does_not_change_what_was_delivered():
    from wmm_msgs.msg import TrackingError
    got = []
    pub = Pub('/t', TrackingError, readers=1)
    bus = InProcessBus([pub], [Sub('/t', got.append)])
    m = _error(e1=1.0, sec=1)            # the nodes keep one message object and refill it per step
    pub.publish(m)
    m.e1, m.header.stamp.sec = 2.0, 2
    pub.publish(m)
    bus.run()
    assert [(x.e1, x.header.stamp.sec) for x in got] == [(1.0, 1), (2.0, 2)]


# ---------------------------------------------------------------------------------------------- DDS
def test_dds_is_written_only_for_a_reader_the_bus_does_not_feed():
    from wmm_msgs.msg import TrackingError
    alone = Pub('/alone', TrackingError, readers=1)        # its one reader is the bus's subscription
    watched = Pub('/watched', TrackingError, readers=2)    # + an outside reader (ros2 topic echo)
    nobody = Pub('/nobody', TrackingError, readers=0)
    outside = Pub('/outside', TrackingError, readers=1)    # no subscription in the process: DDS only
    bus = InProcessBus([alone, watched, nobody, outside], [Sub('/alone', lambda m: None),
                                                            Sub('/watched', lambda m: None)])
    assert bus.match_each_publish
    bus.match_each_publish = False       # as while the lockstep steps
    for p in (alone, watched, nobody, outside):
        p.publish(_error(sec=3))
    assert (len(alone.sent), len(watched.sent), len(nobody.sent), len(outside.sent)) == (0, 1, 0, 1)
    assert bus.dds_publishes == 2
    assert watched.sent[0].header.stamp.sec == 3
    # the matches are looked up by refresh() (the composed loop's, between steps), not per publish
    alone.readers = 0            # a local reader not matched yet: the counts differ, DDS too (harmless)
    watched.readers = 1          # the echo went away
    alone.publish(_error())
    watched.publish(_error())
    assert (len(alone.sent), len(watched.sent)) == (0, 2)
    # the nodes' listened() asks the publisher: while stepping it answers the count of the last refresh
    assert (alone.get_subscription_count(), watched.get_subscription_count()) == (1, 2)
    bus.refresh()
    assert (alone.get_subscription_count(), watched.get_subscription_count()) == (0, 1)
    alone.publish(_error())
    watched.publish(_error())
    assert (len(alone.sent), len(watched.sent)) == (1, 2)
    bus.match_each_publish = True        # before t_0: every publish looks, and so does the count
    watched.readers = 2
    assert watched.get_subscription_count() == 2
    watched.publish(_error())
    assert len(watched.sent) == 3


def test_wrong_types_and_serialized_bytes_take_rclpys_own_path():
    from wmm_msgs.msg import JointVelocityCommand, TrackingError
    pub = Pub('/t', TrackingError, readers=1)
    bus = InProcessBus([pub], [Sub('/t', lambda m: None)])
    with pytest.raises(TypeError, match='Expected'):
        pub.publish(JointVelocityCommand())
    pub.publish(b'\x00\x01\x00\x00')
    assert pub.sent == [b'\x00\x01\x00\x00'] and not bus.queue


def test_fed_subscriptions_ignore_what_dds_brings_and_the_rest_stay_on_dds():
    from wmm_msgs.msg import TrackingError
    got = []
    fed = Sub('/t', got.append)
    estop = Sub('/wmm/estop', got.append)                  # published from outside only
    bus = InProcessBus([Pub('/t', TrackingError, readers=1)], [fed, estop])
    assert bus.fed == [fed] and bus.rest == [estop]
    fed.callback(_error())           # what an executor turn would do with a DDS copy: nothing
    assert got == [] and estop.callback == got.append


def test_dds_copies_on_the_fed_subscriptions_are_taken_off_after_a_dds_write_only():
    from wmm_msgs.msg import TrackingError
    rec = Recorder()
    rec.record('/t')
    watched = Pub('/t', TrackingError, readers=3)          # the fed one, the recorder's, an echo outside
    fed = Sub('/t', lambda m: None)
    bus = InProcessBus([watched], [fed], recorder=rec)
    bus.match_each_publish = False
    watched.publish(_error())                              # hands the recorder's /t over, then DDS
    assert rec.handed_over == {'/t'} and len(watched.sent) == 1
    fed.handle.queue += ['copy 1', 'copy 2']                 # what DDS brought the two bus-fed readers
    rec._subs['/t'].handle.queue += ['copy 1', 'copy 2']
    assert bus.discard_dds_copies() == 4 and bus.discarded == 4
    assert fed.handle.queue == [] and rec._subs['/t'].handle.queue == []
    fed.handle.queue.append('late copy')     # arrived after: taken after the next DDS write, not before
    assert bus.discard_dds_copies() == 0 and fed.handle.queue == ['late copy']
    watched.readers = 2                      # the echo went away: no DDS write, nothing to look at
    bus.refresh()
    watched.publish(_error())
    assert len(watched.sent) == 1 and bus.discard_dds_copies() == 0
    watched.readers = 3
    bus.refresh()
    watched.publish(_error())
    assert bus.discard_dds_copies() == 1 and fed.handle.queue == []


def test_outside_publishers_on_a_fed_topic_are_reported():
    from wmm_msgs.msg import TrackingError
    fed = Sub('/t', lambda m: None, publishers=1)
    bus = InProcessBus([Pub('/t', TrackingError, readers=1)], [fed])
    assert bus.outside_publishers() == {}
    fed.publishers = 3
    assert bus.outside_publishers() == {'/t': 2}


# ---------------------------------------------------------------------------------------------- recorder
def test_the_recorder_gets_each_publish_as_cdr_once_and_its_dds_side_is_dropped():
    from rclpy.serialization import deserialize_message
    from wmm_msgs.msg import TrackingError
    rec = Recorder()
    pub = Pub('/t', TrackingError, readers=2)       # the controller's subscription and the recorder's
    bus = InProcessBus([pub, Pub('/other', TrackingError)], [Sub('/t', lambda m: None)], recorder=rec,
                       clock_ns=lambda: 123)
    pub.publish(_error(e1=0.5, sec=1))            # the recorder has not discovered /t yet
    assert rec.stored == [] and len(pub.sent) == 1
    rec.record('/t')                                # ... now it has (its discovery timer)
    pub.publish(_error(e1=0.25, sec=2))
    assert len(pub.sent) == 1, 'both readers are the bus\'s now: no DDS write'
    (topic, data, t), = rec.stored
    assert topic == '/t' and t == (123, 123)
    m = deserialize_message(data, TrackingError)
    assert (m.e1, m.header.stamp.sec) == (0.25, 2)
    assert rec.handed_over == {'/t'}
    rec._subs['/t'].callback(b'dds copy')          # an executor turn on a DDS copy: dropped
    assert len(rec.stored) == 1
    rec.record('/from_outside')                    # no publisher in the process: stays the recorder's own
    pub.publish(_error(sec=3))                      # (the bus looks at the recorder's new topics here)
    assert rec.handed_over == {'/t'} and len(rec.stored) == 2
    rec._subs['/from_outside'].callback(b'cdr')
    assert rec.stored[-1] == ('/from_outside', b'cdr', None)


def test_the_composed_loop_takes_silent_topics_at_each_turn_and_published_ones_after_every_batch():
    """The subscriptions DDS still feeds (the e-stops): while their topic has no publisher they are taken
    at each loop turn (a ``ros2 topic pub --once`` that came and went between two turns is not lost);
    once it has one, after every batch of deliveries (ComposedGraph._published_rest)."""
    from wmm_control.nodes.direct_wait import DirectWait
    from wmm_sim.composed import ComposedGraph
    got = []
    robot = [Sub('/wmm/estop', lambda m, k=k: got.append((k, m)), publishers=0) for k in ('sim', 'arm')]
    shop = Sub('/estop', lambda m: got.append(('shop', m)), publishers=0)
    g = ComposedGraph.__new__(ComposedGraph)
    g._wait = DirectWait.__new__(DirectWait)
    g._wait._subs = robot + [shop]
    g._published_rest, g._silent_rest = [], {'/wmm/estop': robot, '/estop': [shop]}
    for s in robot:
        s.handle.queue.append('pressed')          # its publisher already gone (publishers = 0)
    g._take_silent_rest()
    assert got == [('sim', 'pressed'), ('arm', 'pressed')] and g._published_rest == []
    got.clear()
    shop.publishers = 1                           # a shop e-stop node appeared
    g._take_silent_rest()
    assert g._published_rest == [shop] and list(g._silent_rest) == ['/wmm/estop']
    shop.handle.queue.append('pressed')
    assert g._wait.take_all(g._published_rest) == 1 and got == [('shop', 'pressed')]


# ---------------------------------------------------------------------------------------------- /clock
def _time_source():
    from rclpy.clock import ROSClock
    from rclpy.time_source import TimeSource
    ts = TimeSource()
    clocks = (ROSClock(), ROSClock())
    for c in clocks:
        ts.attach_clock(c)
        c._set_ros_time_is_active(True)
    return ts, clocks


def test_the_time_sources_get_clock_as_one_delivery_that_sets_every_nodes_clock():
    """/clock to the nodes' TimeSources: one queued delivery, one rclpy Time shared by all, and each clock
    where its own clock_callback would have set it (a TimeSource fed by rclpy's own path beside it)."""
    from rosgraph_msgs.msg import Clock
    fed = [_time_source() for _ in range(3)]
    own, own_clocks = _time_source()
    other = []
    pub = Pub('/clock', Clock)
    bus = InProcessBus([pub], [Sub('/clock', ts.clock_callback) for ts, _ in fed] + [Sub('/clock', other.append)])
    for sec, nsec in ((1, 5), (2, 999_999_999), (1, 0)):      # forward, and a jump back
        m = Clock()
        m.clock.sec, m.clock.nanosec = sec, nsec
        pub.publish(m)
        assert len(bus.queue) == 2            # the fan-out and the other subscriber, not 3 + 1
        assert bus.run() == 2
        own.clock_callback(m)
        want = own_clocks[0].now().nanoseconds
        assert want == sec * 1_000_000_000 + nsec
        times = {id(ts._last_time_set) for ts, _ in fed}
        assert len(times) == 1                # one Time for every TimeSource
        for ts, clocks in fed:
            assert ts._last_time_set == own._last_time_set
            assert [c.now().nanoseconds for c in clocks] == [want, want]
    assert [o.clock.sec for o in other] == [1, 2, 1]


def test_one_time_source_and_other_rclpys_keep_their_own_delivery(monkeypatch):
    from rosgraph_msgs.msg import Clock
    from wmm_sim import inprocess_bus
    ts, _ = _time_source()
    bus = InProcessBus([Pub('/clock', Clock)], [Sub('/clock', ts.clock_callback)])
    assert bus._callbacks['/clock'] == [ts.clock_callback]
    # a clock_callback whose code is not the one _clock_fanout repeats (another rclpy): not fanned out
    monkeypatch.setattr(inprocess_bus, '_CLOCK_CALLBACK_NAMES', ('Time', 'from_msg'))
    a, b = _time_source(), _time_source()
    bus = InProcessBus([Pub('/clock', Clock)], [Sub('/clock', a[0].clock_callback),
                                                Sub('/clock', b[0].clock_callback)])
    assert bus._callbacks['/clock'] == [a[0].clock_callback, b[0].clock_callback]
