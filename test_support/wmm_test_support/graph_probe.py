"""Graph-test helpers: wait for what a test reads from the ROS graph, with a deadline and a message
naming what never came (no fixed sleeps), and collect messages and diagnostics in a probe node.

Discovery on loopback takes seconds, and graph introspection lags behind it: endpoint info can name a
node ``_NODE_NAME_UNKNOWN_`` until that participant's node names have been discovered, a service can be
"ready" before its response writer matched. Tests read the graph only through these waits.
"""
from __future__ import annotations

import time
from typing import Callable, Dict, Iterable, List, Optional, Set, Tuple

from wmm_control.service_call import call_resending
from wmm_sim.process_graph import RosGraph


def wait_until(predicate: Callable[[], bool], timeout: float, spin: Optional[Callable[[float], None]] = None,
               what: str = 'condition', on_timeout: Optional[Callable[[], str]] = None) -> None:
    """Poll ``predicate`` (spinning ``spin(dt)`` between polls) until true or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return
        if time.monotonic() > deadline:
            extra = ('\n' + on_timeout()) if on_timeout else ''
            raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}{extra}')
        if spin is not None:
            spin(0.05)
        else:
            time.sleep(0.02)


def wait_exit(proc, timeout: float, spin: Optional[Callable[[float], None]] = None, what: str = '') -> int:
    """The exit code of ``proc`` (a ``NodeProcess``), spinning ``spin`` while it runs; past ``timeout``
    ``proc.hung`` ends it, so the TimeoutError carries its stacks (where it hung), not only "still
    running"."""
    deadline = time.monotonic() + timeout
    while proc.alive() and time.monotonic() < deadline:
        if spin is not None:
            spin(0.05)
        else:
            time.sleep(0.02)
    if proc.alive():
        raise TimeoutError(f'waiting for {what or proc.label + " to exit"}: {proc.hung(timeout)}')
    return proc.wait(5)


def call_idempotent(client, request, timeout: float, spin: Callable[[float], None], what: str = 'service',
                    on_timeout: Optional[Callable[[], str]] = None, resend_s: float = 2.0):
    """Call an idempotent service (get/set/describe parameters, a reset), re-sending the request every
    ``resend_s`` until a response arrives; its result.

    Why: ``service_is_ready()`` only means the client's request writer matched the server's reader.
    Discovery is pairwise, so the server's response writer may not have matched the client's reader
    yet, and a response sent before that is lost (a known ROS 2 race, seen on the loaded 2-core CI
    machine as a 15 s timeout). Never use it for a request that must not run twice (lifecycle
    transitions).
    """
    wait_until(client.service_is_ready, timeout, spin, f'{what} (service ready)', on_timeout)
    response, sent = call_resending(client, request, timeout, spin, resend_s)
    if response is None:
        extra = ('\n' + on_timeout()) if on_timeout else ''
        raise TimeoutError(f'timed out after {timeout:.1f} s waiting for the response of {what} '
                           f'({sent} requests sent){extra}')
    return response


def lifecycle_transition(change_client, get_client, transition_id: int, goal_state_id: int, timeout: float,
                         spin: Callable[[float], None], on_timeout: Optional[Callable[[], str]] = None,
                         reply_s: float = 3.0) -> str:
    """Ask a lifecycle node for one transition and check that it reached ``goal_state_id``; how that was
    known: ``'reply'`` (the change_state response said success) or ``'state'`` (the response was lost and
    ``get_state`` shows the goal state).

    A transition must not be sent twice, so a lost change_state response (the race of
    :func:`call_idempotent`) is not re-sent: after ``reply_s`` without it, the node's state is read
    through the idempotent ``get_state`` instead. A refused transition still fails the caller.
    """
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    wait_until(change_client.service_is_ready, timeout, spin, f'{change_client.srv_name} (service ready)',
               on_timeout)
    fut = change_client.call_async(ChangeState.Request(transition=Transition(id=transition_id)))
    deadline = time.monotonic() + timeout
    ask_state_at = time.monotonic() + reply_s
    label = None
    while not fut.done():
        if time.monotonic() > deadline:
            extra = ('\n' + on_timeout()) if on_timeout else ''
            raise TimeoutError(f'timed out after {timeout:.1f} s: no reply of {change_client.srv_name} to '
                               f'transition {transition_id}, node state {label!r}{extra}')
        if time.monotonic() >= ask_state_at:
            # a slow transition is still running (a transition state): ask again later, never re-send it
            state = call_idempotent(get_client, GetState.Request(), max(deadline - time.monotonic(), 0.1), spin,
                                    get_client.srv_name, on_timeout).current_state
            if state.id == goal_state_id:
                change_client.remove_pending_request(fut)
                return 'state'
            label, ask_state_at = state.label, time.monotonic() + reply_s
        spin(0.05)
    if not fut.result().success:
        raise AssertionError(f'{change_client.srv_name}: transition {transition_id} refused')
    return 'reply'


class GraphProbe:
    """An rclpy node in the test process that waits for discovery and collects messages."""

    def __init__(self, node, executor=None):
        import rclpy
        self.node = node
        self._rclpy = rclpy
        self.executor = executor
        self._owns_executor = False      # GraphProbe.own: the executor is this probe's, closed with it
        self.received: Dict[str, list] = {}

    @classmethod
    def own(cls, node) -> 'GraphProbe':
        """A probe that spins ``node`` with an executor of its own (not rclpy's global one), so that
        :meth:`close` can release it: see there."""
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        probe = cls(node, executor)
        probe._owns_executor = True
        return probe

    def close(self) -> None:
        """Destroy the node, its own executor shut down first: an rclpy 7.1 executor whose last turn ran a
        waitable (an action client's answer) holds every entity handle in a suspended wait-set generator,
        and destroy_node then leaves the node's DDS endpoints alive for the later tests of the session
        (the same cause as wmm_sim.composed.ComposedGraph.destroy, test_composed)."""
        if self._owns_executor:
            self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()

    def spin(self, seconds: float) -> None:
        if self.executor is not None:
            if self._owns_executor and self.node.executor is not self.executor:
                # rclpy.spin_once(node) elsewhere (LockstepProbe on the same node) adds the node to the
                # global executor, which takes it out of this one (Node.executor's setter), and removes it
                # from that one afterwards: the node is in no executor until it is added back
                self.executor.add_node(self.node)
            self.executor.spin_once(timeout_sec=seconds)
        else:
            self._rclpy.spin_once(self.node, timeout_sec=seconds)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin(min(0.05, max(0.0, end - time.monotonic())))

    def topic_types(self) -> Dict[str, List[str]]:
        return dict(self.node.get_topic_names_and_types())

    def wait_for_topics(self, expected: Dict[str, str], timeout: float = 20.0,
                        graph: Optional[RosGraph] = None) -> None:
        """Wait until every ``topic -> type`` in ``expected`` is in the graph with that type."""
        def ok():
            types = self.topic_types()
            return all(t in types and typ in types[t] for t, typ in expected.items())
        wait_until(ok, timeout, self.spin, f'topics {sorted(expected)}',
                   on_timeout=lambda: f'graph has: {self.topic_types()}\n' + (graph.report() if graph else ''))

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 20.0,
                            graph: Optional[RosGraph] = None) -> None:
        wait_until(lambda: self.node.count_publishers(topic) >= count, timeout, self.spin,
                   f'{count} publisher(s) on {topic}', on_timeout=(graph.report if graph else None))

    def wait_for_subscribers(self, topic: str, count: int = 1, timeout: float = 20.0,
                             graph: Optional[RosGraph] = None) -> None:
        wait_until(lambda: self.node.count_subscribers(topic) >= count, timeout, self.spin,
                   f'{count} subscriber(s) on {topic}', on_timeout=(graph.report if graph else None))

    def wait_for_nodes(self, names: Iterable[str], timeout: float = 20.0,
                       graph: Optional[RosGraph] = None) -> None:
        names = set(names)
        wait_until(lambda: names <= set(self.node.get_node_names()), timeout, self.spin,
                   f'nodes {sorted(names)}', on_timeout=(graph.report if graph else None))

    def endpoint_nodes(self, topic: str) -> Tuple[Set[str], Set[str]]:
        """(publisher node names, subscriber node names) of ``topic`` as this probe sees them now.

        A participant whose node names are not discovered yet shows as ``_NODE_NAME_UNKNOWN_``: read
        these only through :meth:`wait_for_endpoints`."""
        pubs = {i.node_name for i in self.node.get_publishers_info_by_topic(topic)}
        subs = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}
        return pubs, subs

    def wait_for_endpoints(self, topic: str, publishers: Iterable[str] = (), subscribers: Iterable[str] = (),
                           timeout: float = 20.0, graph: Optional[RosGraph] = None) -> Tuple[Set[str], Set[str]]:
        """Wait until each node of ``publishers`` publishes and each of ``subscribers`` subscribes
        ``topic`` by name; returns :meth:`endpoint_nodes` as read when they all were there."""
        want_pubs, want_subs = set(publishers), set(subscribers)
        seen = [(set(), set())]

        def ok():
            seen[0] = self.endpoint_nodes(topic)
            return want_pubs <= seen[0][0] and want_subs <= seen[0][1]
        wait_until(ok, timeout, self.spin,
                   f'{topic}: publishers {sorted(want_pubs)}, subscribers {sorted(want_subs)} by node name',
                   on_timeout=lambda: (f'last read: publishers {sorted(seen[0][0])}, subscribers '
                                       f'{sorted(seen[0][1])}\n' + (graph.report() if graph else '')))
        return seen[0]

    def collect(self, topic: str, msg_type, qos=10) -> list:
        """Subscribe and append every message on ``topic`` to the returned (live) list."""
        bucket = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, bucket.append, qos)
        return bucket

    def wait_for_messages(self, topic: str, count: int, timeout: float = 20.0,
                          graph: Optional[RosGraph] = None) -> list:
        bucket = self.received[topic]
        wait_until(lambda: len(bucket) >= count, timeout, self.spin, f'{count} message(s) on {topic}',
                   on_timeout=(graph.report if graph else None))
        return bucket


class DiagnosticsWatch:
    """Collects the /diagnostics statuses of one node (status names are '<node>: <what>')."""

    def __init__(self, probe: GraphProbe, node_name: str):
        from diagnostic_msgs.msg import DiagnosticArray
        from wmm_control import topics
        self.probe, self.prefix, self.statuses = probe, node_name + ':', []
        probe.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._cb, 50)

    def _cb(self, arr) -> None:
        self.statuses += [s for s in arr.status if s.name.startswith(self.prefix)]

    def last(self):
        return self.statuses[-1] if self.statuses else None

    @staticmethod
    def value(status, key: str):
        """The value of ``key`` in a DiagnosticStatus (None if the status or the key is missing)."""
        return None if status is None else {kv.key: kv.value for kv in status.values}.get(key)

    def wait(self, pred, what: str, graph: Optional[RosGraph], timeout: float = 20.0,
             since: Optional[int] = None):
        """The first status received from index ``since`` (default: now) on that satisfies ``pred``."""
        start = len(self.statuses) if since is None else since
        found = []

        def ok():
            found.extend(s for s in self.statuses[start:] if pred(s))
            return bool(found)
        wait_until(ok, timeout, self.probe.spin, what,
                   on_timeout=lambda: f'last status: {self.last()}\n' + (graph.report() if graph else ''))
        return found[0]
