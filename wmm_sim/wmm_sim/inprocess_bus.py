"""In-process delivery for the composed lockstep (issue 15): rclcpp's intra-process comms, for rclpy.

In the composed process (``wmm_sim.composed``, loop ``bus``) a message from one node to another node of
the same process need not go through DDS at all: rclpy has no intra-process path, so every delivery
there is a Python -> C conversion, a CDR serialisation, a DDS write, a wait-set wake-up, a take and a
C -> Python conversion (``bench_composed``: ~0.9 ms of a 100 Hz step's ~1.4 ms). The bus hands the
message to the local subscribers' callbacks through one FIFO queue instead.

What stays as it was:
- every node, publisher and subscription is still created (names, topics, QoS, ``ros2 topic info``);
- a publisher still writes to DDS whenever a reader outside the bus is matched (``ros2 topic echo``, a
  recorder in a process of its own): :meth:`InProcessBus.wrap` compares its matched readers with the
  readers the bus feeds. While the lockstep steps, that count (also what the publisher's
  ``get_subscription_count`` answers, for the nodes' ``listened`` checks) is the one the loop looked
  up last, at most ``REFRESH_EVERY * SPIN_EVERY_S`` (0.1 s) of wall time old (wmm_sim.composed): a
  reader discovered meanwhile gets the messages from the next lookup on;
- topics without a publisher in the process (the e-stops, the operator's) stay on DDS.

Rules (the same as rclcpp's intra-process delivery, checked in ``test_inprocess_bus``):
- one copy per publish (:func:`copy_message`), shared by the local subscribers: the nodes reuse their
  message objects (``self._m_err``), so the object published cannot be the one delivered;
- deliveries run in publish order (FIFO), from :meth:`InProcessBus.run`, never inside ``publish``: a
  callback that publishes does not recurse;
- a subscription the bus feeds ignores what DDS brings it (a copy of a local publish that went out for
  an outside reader), and :meth:`InProcessBus.discard_dds_copies` takes those copies off its queue (left
  there, each would take an executor turn ahead of the services and the action); a publisher OUTSIDE the
  process on such a topic is not heard in the composed lockstep, so the bus counts it
  (:attr:`outside_publishers`) and the composed graph reports it;
- the recorder in the process gets the CDR bytes of each publish on a topic it records (it records
  CDR), serialised once, with the publish time as both stamps;
- the nodes' TimeSources (use_sim_time) get /clock as ONE delivery that sets every node's clock to
  the same rclpy Time, what each TimeSource's clock_callback would do (:func:`_clock_fanout`).
"""
from __future__ import annotations

import time
from collections import deque
from typing import Callable, Dict, Iterable, List, Optional

from wmm_control.nodes.direct_wait import take_queued

__all__ = ['copier_for', 'copy_message', 'is_message', 'InProcessBus']


def is_message(v) -> bool:
    """A rosidl-generated message instance."""
    return hasattr(type(v), 'get_fields_and_field_types')


def copy_message(m):
    """A field-by-field copy of a rosidl message: nested messages and sequences are copied, strings
    and numbers shared (immutable). The copier of each message class is generated once
    (:func:`_copier`): ~8x cheaper than walking the slots generically, which was ~40 us of a 100 Hz
    composed step's ~7 copies (bench_composed step accounting)."""
    return copier_for(type(m))(m)


_COPIERS: Dict[type, Callable] = {}


def copier_for(cls: type) -> Callable:
    """``copy(m)`` for message class ``cls``, compiled at its first use."""
    return _COPIERS.get(cls) or _copier(cls)


def _copier(cls: type) -> Callable:
    """Compile ``copy(m)`` for message class ``cls`` from its slot types: a nested message gets its
    class's copier; a fixed numeric array (numpy) ``.copy()``; any other array or sequence (array.array,
    lists of strings or bools) a slice; a sequence of messages a list of copies; the rest is shared."""
    from rosidl_parser import definition as d
    from wmm_sim.bag.cdr import message_class_of
    env: Dict[str, object] = {'_new': object.__new__, '_cls': cls}
    lines = ['def copy(m):', '    n = _new(_cls)']
    types = dict(zip(cls.__slots__, cls.SLOT_TYPES))
    for k, slot in enumerate(cls.__slots__):
        t = types.get(slot)          # '_check_fields' has no slot type: a flag, shared
        inner = t.value_type if isinstance(t, (d.Array, d.AbstractSequence)) else t
        sub = None
        if isinstance(inner, d.NamespacedType):
            sub = f'_c{k}'
            nested = message_class_of(inner)     # compiled now: an IDL type cannot contain itself
            env[sub] = copier_for(nested)
        if t is None or isinstance(t, (d.BasicType, d.AbstractGenericString)):
            expr = f'm.{slot}'
        elif isinstance(t, d.NamespacedType):
            expr = f'{sub}(m.{slot})'
        elif sub is not None:
            expr = f'[{sub}(e) for e in m.{slot}]'
        elif isinstance(t, d.Array) and isinstance(inner, d.BasicType) and inner.typename != 'boolean':
            expr = f'm.{slot}.copy()'     # numpy: a slice would be a view
        else:
            expr = f'm.{slot}[:]'
        lines.append(f'    n.{slot} = {expr}')
    lines.append('    return n')
    exec(compile('\n'.join(lines) + '\n', f'<copy {cls.__module__}.{cls.__name__}>', 'exec'), env)  # noqa: S102
    f = _COPIERS[cls] = env['copy']
    return f


# rclpy 7.1's TimeSource.clock_callback, which _clock_fanout does once for every TimeSource of the
# process: the names its code uses (another rclpy's that differ: each TimeSource gets its own delivery)
_CLOCK_CALLBACK_NAMES = ('Time', 'from_msg', 'clock', '_last_time_set', '_associated_clocks',
                         'set_ros_time_override')


def _time_source_of(callback):
    """The rclpy TimeSource whose ``clock_callback`` ``callback`` is, or None."""
    from rclpy.time_source import TimeSource
    f = getattr(callback, '__func__', None)
    if f is TimeSource.clock_callback and f.__code__.co_names == _CLOCK_CALLBACK_NAMES:
        return callback.__self__
    return None


def _clock_fanout(sources: List) -> Callable:
    """One delivery of /clock for the TimeSources ``sources`` (every node on sim time): what each one's
    ``clock_callback`` does, with ONE rclpy Time (immutable) for all of them instead of one each, and one
    queued delivery instead of one per node (4 nodes of make sim's composed process: ~2 % of a step)."""
    from rclpy.time import Time
    from_msg = Time.from_msg

    def deliver(msg) -> None:
        t = from_msg(msg.clock)
        for ts in sources:
            ts._last_time_set = t
            for clock in ts._associated_clocks:
                clock.set_ros_time_override(t)
    return deliver


def _drop(*_args) -> None:
    """The DDS-side callback of a bus-fed subscription (its messages come through the bus)."""


class InProcessBus:
    """Feeds ``subscriptions`` (the step subscriptions of the composed nodes) from the ``publishers`` of
    the same process; ``recorder``: the process's recorder node or None.

    ``fed``: the subscriptions the bus feeds (a local publisher on their topic); ``rest``: the others,
    still fed by DDS (the composed loop waits on them). ``run()`` delivers what is queued."""

    def __init__(self, publishers: Iterable, subscriptions: Iterable, recorder=None,
                 clock_ns: Callable[[], int] = time.time_ns):
        self.queue: deque = deque()
        self._clock_ns = clock_ns
        self._recorder = recorder
        self._rec_seen = 0                       # len(recorder._subs) when the record map was built
        self._record: Dict[str, Callable] = {}   # resolved topic -> the recorder's store (bus-fed)
        self._readers: Dict[str, int] = {}       # resolved topic -> DDS readers in the process the bus feeds
        self._callbacks: Dict[str, List[Callable]] = {}
        publishers = list(publishers)
        self._local_publishers: Dict[str, int] = {}      # resolved topic -> publishers in the process
        for p in publishers:
            self._local_publishers[p.topic_name] = self._local_publishers.get(p.topic_name, 0) + 1
        self.fed: List = []
        self.rest: List = []
        self._dds_side: Dict[str, List] = {}    # resolved topic -> the bus-fed subscriptions (theirs, DDS copies)
        self._dds_sent: set = set()             # topics written to DDS since discard_dds_copies
        for s in subscriptions:
            topic = s.topic_name
            if topic not in self._local_publishers:
                self.rest.append(s)
                continue
            self._callbacks.setdefault(topic, []).append(s.callback)
            self._take_over(s)
            self.fed.append(s)
        for cbs in self._callbacks.values():
            sources = [(cb, _time_source_of(cb)) for cb in cbs]
            fanned = [ts for _, ts in sources if ts is not None]
            if len(fanned) > 1:        # the nodes' TimeSources on /clock: one delivery for all
                cbs[:] = [cb for cb, ts in sources if ts is None] + [_clock_fanout(fanned)]
        self.delivered = 0       # callbacks run from the queue
        self.dds_publishes = 0   # publishes that also went to DDS (a reader outside the bus)
        self.discarded = 0       # DDS copies taken off the bus-fed subscriptions
        self._refreshers: List[Callable[[], None]] = []
        # True: every publish looks up its matched readers (before t_0: a reader the sim waits for is
        # matched just before the first step's publishes); False: the lookups of the last refresh()
        self.match_each_publish = True
        for p in publishers:
            self.wrap(p)

    # ------------------------------------------------------------------------------ the recorder
    def _refresh_record(self) -> None:
        """The recorder subscribes as it discovers topics: take over each new one it records that a local
        publisher writes (its DDS side then ignores what comes, as for the fed subscriptions)."""
        rec = self._recorder
        self._rec_seen = len(rec._subs)
        for topic, sub in list(rec._subs.items()):
            resolved = sub.topic_name
            if resolved in self._record or resolved not in self._local_publishers:
                continue
            self._record[resolved] = rec.direct_store(topic)
            self._take_over(sub)
        self.refresh()

    def _take_over(self, sub) -> None:
        """``sub`` is fed by the bus from now on: what DDS brings it is a copy of a local publish, ignored
        by the executor's turns and taken off by :meth:`discard_dds_copies`."""
        topic = sub.topic_name
        sub.callback = _drop
        self._readers[topic] = self._readers.get(topic, 0) + 1
        self._dds_side.setdefault(topic, []).append(sub)

    # ------------------------------------------------------------------------------ publishing
    def wrap(self, pub) -> None:
        """Make ``pub.publish`` the bus's: one copy queued for the local subscribers, the CDR bytes to
        the recorder, and the DDS write only when a reader outside the bus is matched (looked up by
        :meth:`refresh`, not per publish: ``get_subscription_count`` is a graph query)."""
        from wmm_sim.bag.cdr import serialize, serializer
        topic = pub.topic_name
        dds_publish = pub.publish
        msg_type = pub.msg_type
        # this publisher's copier and CDR encoder, looked up once (a message type's are compiled once)
        copy = copier_for(msg_type)
        encode = serializer(msg_type) or serialize
        callbacks = self._callbacks.setdefault(topic, [])
        queue = self.queue
        bus = self
        need_dds = [True]     # until the first refresh: a DDS copy more is harmless, a lost one is not
        live_count = pub.get_subscription_count
        count = [0]
        sent = self._dds_sent

        def refresh() -> None:
            # a matched reader the bus does not feed (an outside echo or recorder; a local subscription
            # not yet counted): DDS too. The bus-fed readers ignore that copy.
            count[0] = n = live_count()
            need_dds[0] = n != bus._readers.get(topic, 0)

        def subscription_count() -> int:
            # the nodes' listened() checks (nodes/listeners.py) ask this for their tools-only topics at
            # every step: while stepping, the count looked up by the last refresh (at most one loop turn
            # old, like need_dds) instead of a graph query per publish
            return live_count() if bus.match_each_publish else count[0]

        def publish(msg) -> None:
            if not isinstance(msg, msg_type):     # bytes, or the wrong type: rclpy's own path (and error)
                dds_publish(msg)
                return
            rec = bus._recorder
            if rec is not None and len(rec._subs) != bus._rec_seen:
                bus._refresh_record()
            if callbacks:
                m = copy(msg)
                for cb in callbacks:
                    queue.append((cb, m))
            store = bus._record.get(topic)
            if store is not None:
                try:
                    data = encode(msg)
                except Exception:  # noqa: BLE001 - serialize() says which value cannot be encoded
                    data = serialize(msg)
                t = bus._clock_ns()
                store(data, t, t)
            if bus.match_each_publish:
                refresh()
            if need_dds[0]:
                bus.dds_publishes += 1
                sent.add(topic)
                dds_publish(msg)

        pub.publish = publish
        pub.get_subscription_count = subscription_count
        self._refreshers.append(refresh)
        refresh()

    def refresh(self) -> None:
        """Look again which publishers have readers outside the bus. While the lockstep steps, the composed
        loop sets ``match_each_publish`` False and calls this between steps, every ``REFRESH_EVERY *
        SPIN_EVERY_S``: a reader found by discovery seconds after it started gets the next messages (it got
        none through DDS until then anyway)."""
        for r in self._refreshers:
            r()

    def discard_dds_copies(self) -> int:
        """Take off the bus-fed subscriptions what DDS brought them since the last call: the copies of
        local publishes that went out for a reader outside the process (``ros2 topic echo``). Left
        queued, every one of them would take one executor turn (a turn runs one callback, every
        ``SERVICE_EVERY * SPIN_EVERY_S`` while stepping) ahead of the services and the weld action. Only
        the topics written to DDS since are looked at: nothing to do without an outside reader. How many."""
        n = 0
        sent = self._dds_sent
        while sent:
            for s in self._dds_side.get(sent.pop(), ()):
                # a raw (the recorder's) subscription: not deserialised
                n += sum(1 for _ in take_queued(s, raw=getattr(s, 'raw', False)))
        self.discarded += n
        return n

    # ------------------------------------------------------------------------------ delivering
    def run(self, limit: Optional[int] = None) -> int:
        """Run the queued deliveries in publish order (what they publish is queued behind them) until the
        queue is empty (or ``limit``); how many."""
        n = 0
        q = self.queue
        while q and (limit is None or n < limit):
            cb, m = q.popleft()
            cb(m)
            n += 1
        self.delivered += n
        return n

    def outside_publishers(self) -> Dict[str, int]:
        """Bus-fed topics that also have publishers outside the process (not heard in the composed
        lockstep): topic -> how many."""
        out = {}
        for s in self.fed:
            extra = s.get_publisher_count() - self._local_publishers.get(s.topic_name, 0)
            if extra > 0:
                out[s.topic_name] = extra
        return out
