"""weld_supervisor in its own process (trigger: sample): a drain of its wait set takes each input's
whole queue in turn, the touch sensor's first. Each touch sample's step must see the other inputs
stamped by then, not the state before the drain: a backlog stepped as it was taken saw the weld
board's state as old as the backlog (a --hil weld aborted "weld board lost in post_flow" after a
scheduling pause, fresh-clone make test 2026-12-19). Fed through the subscriptions' own callbacks in
DirectWait's order, so the order is the test's, not the DDS's."""
import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from wmm_msgs.msg import TrackingError, WeldState  # noqa: E402

from wmm_control import topics  # noqa: E402

MS = 1_000_000


def _stamp(ms):
    return Time(sec=ms // 1000, nanosec=(ms % 1000) * MS)


def _backlog(node, ms_list):
    """Every input queue of one drain: touch samples and weld states stamped ms_list, taken sub by sub."""
    queued = {topics.local(topics.TRACKING_ERROR): [], topics.local(topics.WELD_STATE): []}
    for ms in ms_list:
        te = TrackingError(valid=True)
        te.header.stamp = _stamp(ms)
        queued[topics.local(topics.TRACKING_ERROR)].append(te)
        ws = WeldState(valid=True)
        ws.header.stamp = _stamp(ms)
        queued[topics.local(topics.WELD_STATE)].append(ws)
    for sub in node._input_subs:                    # DirectWait.wait: queue after queue
        for msg in queued.get(sub.topic_name.lstrip('/'), []):
            sub.callback(msg)


@pytest.fixture
def supervisor(rclpy_session):
    from wmm_control.nodes.weld_supervisor import WeldSupervisorNode
    node = WeldSupervisorNode()
    seen = []
    step = node._step

    def recording_step(t, stamp):
        seen.append((round(t * 1000), round(node.monitor._weld_stamp * 1000)
                     if node.monitor._weld_stamp is not None else None))
        step(t, stamp)
    node._step = recording_step
    yield node, seen
    node.destroy_node()


def test_each_step_of_a_drain_sees_the_weld_state_of_its_stamp(supervisor):
    node, seen = supervisor
    assert node.trigger == 'sample'
    node.direct_inputs()
    _backlog(node, [1000, 1020, 1040, 1060])
    assert seen == []                               # nothing stepped before the drain is complete
    node._apply_batch()
    assert seen == [(1000, 1000), (1020, 1020), (1040, 1040), (1060, 1060)]


def test_stepped_as_taken_a_backlog_sees_the_state_before_it(supervisor):
    """The premise, on the per-message path (the supervisor spun by an executor, WMM_SPIN_LOOP=executor):
    each touch sample stepped as it is taken, the steps of that backlog see none of its weld states."""
    node, seen = supervisor
    _backlog(node, [1000, 1020, 1040, 1060])
    assert seen == [(1000, None), (1020, None), (1040, None), (1060, None)]
