"""The service-call helpers (the product's wmm_control.service_call, used by estop_reset, and the graph
tests' ones over it), against fake clients that lose replies the way a just-discovered client does
(the request reaches the server, the response is dropped)."""
import pytest
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import GetState

from wmm_control.service_call import call_resending
from wmm_test_support.graph_probe import call_idempotent, lifecycle_transition


class _Future:
    def __init__(self, result=None):
        self._result = result

    def done(self):
        return self._result is not None

    def result(self):
        return self._result


class FakeClient:
    """Answers ``reply(request)``, except that the first ``lose`` responses are dropped."""

    def __init__(self, reply, lose=0, name='/node/service'):
        self.reply, self.lose, self.srv_name = reply, lose, name
        self.requests, self.removed = [], []

    def service_is_ready(self):
        return True

    def call_async(self, request):
        self.requests.append(request)
        if len(self.requests) <= self.lose:
            return _Future()
        return _Future(self.reply(request))

    def remove_pending_request(self, fut):
        self.removed.append(fut)


class _Clock:
    """A fake monotonic clock that the helpers' spin advances, so the tests take no wall time."""

    def __init__(self, monkeypatch):
        import wmm_test_support.graph_probe as gp
        self.t = 0.0
        monkeypatch.setattr(gp.time, 'monotonic', lambda: self.t)

    def spin(self, dt):
        self.t += dt


def test_call_idempotent_re_sends_until_a_reply_comes(monkeypatch):
    clock = _Clock(monkeypatch)
    client = FakeClient(lambda req: ('answer', req), lose=2)
    assert call_idempotent(client, 'req', 10.0, clock.spin, resend_s=2.0) == ('answer', 'req')
    assert len(client.requests) == 3
    assert 3.9 < clock.t < 4.5                  # sent at 0, 2 and 4 s


def test_call_resending_gives_up_at_its_timeout_and_drops_its_pending_requests(monkeypatch):
    clock = _Clock(monkeypatch)
    client = FakeClient(lambda req: 'x', lose=10**6)
    assert call_resending(client, 'req', 5.0, clock.spin, resend_s=2.0) == (None, 3)
    assert len(client.removed) == 3 and 5.0 <= clock.t < 5.2


def test_call_idempotent_names_what_never_came(monkeypatch):
    clock = _Clock(monkeypatch)
    client = FakeClient(lambda req: 'x', lose=10**6)
    with pytest.raises(TimeoutError, match=r'/node/service \(\d+ requests sent\)'):
        call_idempotent(client, 'req', 5.0, clock.spin, '/node/service')


def _lifecycle(state_id, change_ok=True, lose_change=0, lose_get=0):
    state = {'id': State.PRIMARY_STATE_UNCONFIGURED}

    def change(req):
        state['id'] = state_id if change_ok else state['id']
        return type('R', (), {'success': change_ok})()

    def get(req):
        return GetState.Response(current_state=State(id=state['id'], label=f'state{state["id"]}'))
    change_client = FakeClient(change, lose=lose_change, name='/n/change_state')
    if lose_change:                   # a lost reply: the transition still ran at the node
        real = change_client.call_async

        def call_async(req):
            change(req)
            return real(req)
        change_client.call_async = call_async
    return change_client, FakeClient(get, lose=lose_get, name='/n/get_state')


def test_transition_with_its_reply(monkeypatch):
    clock = _Clock(monkeypatch)
    change, get = _lifecycle(State.PRIMARY_STATE_INACTIVE)
    assert lifecycle_transition(change, get, Transition.TRANSITION_CONFIGURE, State.PRIMARY_STATE_INACTIVE,
                                10.0, clock.spin) == 'reply'
    assert len(change.requests) == 1 and not get.requests


def test_a_lost_transition_reply_is_checked_by_get_state_never_re_sent(monkeypatch):
    clock = _Clock(monkeypatch)
    change, get = _lifecycle(State.PRIMARY_STATE_INACTIVE, lose_change=1, lose_get=1)
    assert lifecycle_transition(change, get, Transition.TRANSITION_CONFIGURE, State.PRIMARY_STATE_INACTIVE,
                                20.0, clock.spin) == 'state'
    assert len(change.requests) == 1            # the transition went out once
    assert len(get.requests) == 2 and change.removed


def test_a_refused_transition_fails(monkeypatch):
    clock = _Clock(monkeypatch)
    change, get = _lifecycle(State.PRIMARY_STATE_INACTIVE, change_ok=False)
    with pytest.raises(AssertionError, match='refused'):
        lifecycle_transition(change, get, Transition.TRANSITION_CONFIGURE, State.PRIMARY_STATE_INACTIVE,
                             10.0, clock.spin)


def test_a_lost_reply_of_a_transition_that_did_not_happen_times_out_naming_the_state(monkeypatch):
    clock = _Clock(monkeypatch)
    change, get = _lifecycle(State.PRIMARY_STATE_INACTIVE, lose_change=1)
    change.call_async = lambda req: (change.requests.append(req), _Future())[1]   # lost, and nothing ran
    with pytest.raises(TimeoutError, match="node state 'state1'"):
        lifecycle_transition(change, get, Transition.TRANSITION_CONFIGURE, State.PRIMARY_STATE_INACTIVE,
                             10.0, clock.spin)
    assert len(change.requests) == 1


def test_a_probe_with_its_own_executor_still_spins_its_node_after_rclpy_spin_once_took_it(rclpy_session):
    """GraphProbe.own: rclpy.spin_once(node) elsewhere (LockstepProbe on the ros_node fixture's node) moves
    the node to the global executor and then out of it; the probe's next spin must still run the node's
    callbacks (it did not, and two fault tests timed out waiting for a service response)."""
    from std_msgs.msg import Empty
    from wmm_test_support.graph_probe import GraphProbe, wait_until
    node = rclpy_session.create_node('wmm_test_probe_own_executor')
    probe = GraphProbe.own(node)
    try:
        got = []
        node.create_subscription(Empty, 'wmm_test_probe_own_executor', got.append, 10)
        pub = node.create_publisher(Empty, 'wmm_test_probe_own_executor', 10)
        rclpy_session.spin_once(node, timeout_sec=0.0)          # as LockstepProbe spins the same node
        assert node.executor is not probe.executor
        wait_until(lambda: pub.get_subscription_count() > 0, 10, probe.spin, 'the local match')
        pub.publish(Empty())
        wait_until(lambda: got, 10, probe.spin, 'the message through the probe\'s own executor')
        assert node.executor is probe.executor
    finally:
        probe.close()
