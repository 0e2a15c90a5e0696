"""weld_supervisor node (graph test): the Weld action over the weld cycle against a scripted world in
the test process (sensors, both controllers' commands, the platform's motion following v_R, a weld
board whose arc establishes when commanded).

- a goal is REJECTED when a check fails (the check named on /diagnostics);
- a full cycle: accepted, every phase in the feedback, a second goal rejected while it runs, arc on
  only in arc_start..crater_fill, /wmm/cycle enabled only during the goal, result COMPLETED;
- cancel during travel: the controlled stop, result CANCELLED;
- a goal while the touch sensor is silent: rejected with the stale sensor named; the touch sensor
  vanishing during travel: ABORTED (sensor stale) through the watchdog;
- e-stop during travel: ABORTED with the reason, the arc off.
"""
import time

import pytest

pytest.importorskip('rclpy')

from wmm_control import topics  # noqa: E402
from wmm_test_support.graph_probe import DiagnosticsWatch, wait_exit, wait_until  # noqa: E402
from wmm_test_support.weld_world import FAST, World  # noqa: E402
from wmm_control.nodes.weld_client import send_goal, watch_goal_status  # noqa: E402


@pytest.fixture
def supervisor(ros_graph, ros_node, tmp_path):
    f = tmp_path / 'schedules.yaml'
    f.write_text(FAST)
    from wmm_control.nodes.specs import weld_supervisor_spec
    spec = weld_supervisor_spec(schedule_file=str(f), extra_parameters={
        'sensor_timeout_s': 0.5, 'command_timeout_s': 0.5, 'weld_state_timeout_s': 0.5})
    ros_graph.start(spec.package, spec.executable, spec.name, params=spec.parameters)
    from rclpy.action import ActionClient
    from wmm_msgs.action import Weld
    world = World(ros_node)
    diag = DiagnosticsWatch(ros_node, topics.WELD_SUPERVISOR)
    client = ActionClient(ros_node.node, Weld, topics.WELD_ACTION)
    wait_until(client.server_is_ready, 30, ros_node.spin, 'the weld action server',
               on_timeout=ros_graph.report)
    ros_node.wait_for_subscribers(topics.TRACKING_ERROR, 1, graph=ros_graph)
    ros_node.wait_for_publishers(topics.CYCLE, 1, graph=ros_graph)
    wait_until(lambda: world.cycles, 20, ros_node.spin, 'a first /wmm/cycle', on_timeout=ros_graph.report)
    yield world, client, diag
    client.destroy()


def _send(probe, client, graph, feedback=None, **goal):
    from wmm_msgs.action import Weld
    if not hasattr(client, 'wmm_goal_status'):
        client.wmm_goal_status = watch_goal_status(probe.node, topics.WELD_ACTION)
    deadline = time.monotonic() + 20
    handle = send_goal(client, Weld, Weld.Goal(**goal), client.wmm_goal_status, probe.spin,
                       lambda: time.monotonic() > deadline, feedback_callback=(
                           (lambda m: feedback.append(m.feedback)) if feedback is not None else None))
    assert handle is not None, 'no goal response within 20 s\n' + graph.report()
    return handle


def _result(probe, handle, graph):
    fut = handle.get_result_async()
    wait_until(fut.done, 60, probe.spin, 'the weld result', on_timeout=graph.report)
    return fut.result()


def test_weld_action_reject_complete_cancel_abort(supervisor, ros_node, ros_graph):
    from action_msgs.msg import GoalStatus
    from wmm_msgs.action import Weld
    world, client, diag = supervisor
    # before any goal: disabled, no gas, no arc
    assert not any(c.enable for c in world.cycles) and not any(w.gas_on or w.arc_on for w in world.welds)

    # 1. no weld board: the goal is rejected, the check named on /diagnostics
    handle = _send(ros_node, client, ros_graph, travel_speed=0.0075, length=0.01, schedule='fast')
    assert not handle.accepted
    st = diag.wait(lambda s: 'weld board ready' in (diag.value(s, 'last_rejection') or ''),
                   'the rejection on /diagnostics', ros_graph, since=0)
    assert 'check failed' in st.message

    # 2. unknown schedule: rejected
    world.board = True
    diag.wait(lambda s: diag.value(s, 'checks') == 'pass', 'every check passing', ros_graph)
    handle = _send(ros_node, client, ros_graph, schedule='nope')
    assert not handle.accepted

    # 3. a full cycle; a second goal while it runs is rejected
    feedback = []
    n_cycles = len(world.cycles)
    handle = _send(ros_node, client, ros_graph, feedback, travel_speed=0.0075, length=0.01, schedule='fast')
    assert handle.accepted, ros_graph.report()
    second = _send(ros_node, client, ros_graph, schedule='fast')
    assert not second.accepted
    res = _result(ros_node, handle, ros_graph)
    assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.reason
    assert res.result.outcome == Weld.Result.COMPLETED
    assert res.result.distance == pytest.approx(0.01, abs=0.003)
    seen = []
    for fb in feedback:
        if not seen or seen[-1] != fb.phase:
            seen.append(fb.phase)
    assert seen[:2] == ['checks', 'acquire'] or seen[0] == 'acquire'
    for ph in ('pre_flow', 'arc_start', 'travel', 'ramp_down', 'crater_fill', 'post_flow'):
        assert ph in seen, seen
    during = world.cycles[n_cycles:]
    assert any(c.enable and c.v_r > 0 for c in during)
    assert len({c.cycle_id for c in during if c.enable}) == 1
    assert all(not w.arc_on or w.gas_on for w in world.welds)
    wait_until(lambda: not world.cycles[-1].enable, 10, ros_node.spin, 'disabled after the weld')

    # 4. cancel in travel: the controlled stop
    handle = _send(ros_node, client, ros_graph, feedback, travel_speed=0.0075, length=0.5, schedule='fast')
    assert handle.accepted
    wait_until(lambda: world.cycles[-1].phase == 'travel' and world.cycles[-1].v_r > 0.003, 30, ros_node.spin,
               'travel at speed', on_timeout=ros_graph.report)
    cancel = handle.cancel_goal_async()
    wait_until(cancel.done, 20, ros_node.spin, 'the cancel response')
    res = _result(ros_node, handle, ros_graph)
    assert res.status == GoalStatus.STATUS_CANCELED
    assert res.result.outcome == Weld.Result.CANCELLED and 'cancelled' in res.result.reason
    phases_after = [c.phase for c in world.cycles[-200:]]
    assert 'ramp_down' in phases_after and 'crater_fill' in phases_after

    # 5. the touch sensor goes silent while idle: the checks see it stale (by the clock, not by its
    #    last stamp) and a goal is rejected with the stale sensor named
    world.touch = False
    diag.wait(lambda s: 'touch sensor stale' in (diag.value(s, 'checks') or ''), 'the stale check', ros_graph)
    handle = _send(ros_node, client, ros_graph, schedule='fast')
    assert not handle.accepted
    diag.wait(lambda s: 'touch sensor stale' in (diag.value(s, 'last_rejection') or ''), 'the stale rejection',
              ros_graph, since=0)
    world.touch = True
    diag.wait(lambda s: diag.value(s, 'checks') == 'pass', 'every check passing again', ros_graph)

    # 6. the touch sensor vanishes in travel: the watchdog aborts (sensor stale), the arc goes off
    handle = _send(ros_node, client, ros_graph, travel_speed=0.0075, length=0.5, schedule='fast')
    assert handle.accepted
    wait_until(lambda: world.cycles[-1].phase == 'travel', 30, ros_node.spin, 'travel', on_timeout=ros_graph.report)
    world.touch = False
    res = _result(ros_node, handle, ros_graph)
    assert res.result.outcome == Weld.Result.ABORTED and 'sensor stale in travel: touch sensor' in res.result.reason
    assert not world.welds[-1].arc_on
    world.touch = True
    diag.wait(lambda s: diag.value(s, 'checks') == 'pass', 'every check passing again', ros_graph)

    # 7. e-stop in travel: abort, arc off
    handle = _send(ros_node, client, ros_graph, travel_speed=0.0075, length=0.5, schedule='fast')
    assert handle.accepted
    wait_until(lambda: world.cycles[-1].phase == 'travel', 30, ros_node.spin, 'travel', on_timeout=ros_graph.report)
    world.estop(True)
    res = _result(ros_node, handle, ros_graph)
    assert res.status == GoalStatus.STATUS_ABORTED
    assert res.result.outcome == Weld.Result.ABORTED and 'e-stop in travel' in res.result.reason
    wait_until(lambda: not world.welds[-1].arc_on and not world.welds[-1].gas_on, 10, ros_node.spin, 'all off')
    diag.wait(lambda s: 'aborted' in s.message, 'the abort on /diagnostics', ros_graph, since=0)
    ros_graph.assert_alive()


@pytest.mark.parametrize('params, words', [
    ({'schedule_file': 'BAD'}, "schedule 'default': post_flow_s"),
    ({'schedule_file': '/nonexistent/s.yaml'}, 'cannot read'),
    ({'sensor_timeout_s': 100.0}, 'sensor_timeout_s'),
    ({'profile': 'nope'}, 'unknown control profile'),
])
def test_bad_configuration_is_one_line_and_exit_2(ros_graph, tmp_path, params, words):
    if params.get('schedule_file') == 'BAD':
        bad = tmp_path / 'bad.yaml'
        bad.write_text('schedules:\n  default:\n    post_flow_s: 99\n')
        params = {'schedule_file': str(bad)}
    proc = ros_graph.start('wmm_control', 'weld_supervisor', params=params)
    wait_exit(proc, 30, None, 'the supervisor to exit')
    assert proc.popen.returncode == 2, proc.log()
    lines = [ln for ln in proc.log().splitlines() if ln.strip()]
    assert len(lines) == 1 and words in lines[0], proc.log()


def test_a_goal_on_a_graph_whose_clock_stands_still_is_rejected(ros_graph, ros_node, tmp_path):
    """A sim that stopped stepping: /clock frozen, no sensor set. Every stamp looks fresh on the frozen
    ROS clock, so only the steady clock can tell; the goal is rejected with the reason, not accepted to
    hang with no phase."""
    from rclpy.action import ActionClient
    from rosgraph_msgs.msg import Clock
    from wmm_msgs.action import Weld
    from wmm_control.nodes.specs import weld_supervisor_spec
    f = tmp_path / 'schedules.yaml'
    f.write_text(FAST)
    spec = weld_supervisor_spec(use_sim_time=True, schedule_file=str(f), extra_parameters={
        'sensor_timeout_s': 0.5, 'command_timeout_s': 0.5, 'weld_state_timeout_s': 0.5, 'stalled_after_s': 1.0})
    ros_graph.start(spec.package, spec.executable, spec.name, params=spec.parameters)
    clock_pub = ros_node.node.create_publisher(Clock, topics.CLOCK, 10)
    # /clock = the probe's wall clock, which the world stamps its messages with
    ticking = ros_node.node.create_timer(
        0.01, lambda: clock_pub.publish(Clock(clock=ros_node.node.get_clock().now().to_msg())))
    world = World(ros_node)
    world.board = True
    diag = DiagnosticsWatch(ros_node, topics.WELD_SUPERVISOR)
    client = ActionClient(ros_node.node, Weld, topics.WELD_ACTION)
    wait_until(client.server_is_ready, 30, ros_node.spin, 'the weld action server', on_timeout=ros_graph.report)
    diag.wait(lambda s: diag.value(s, 'checks') == 'pass', 'every check passing', ros_graph, timeout=30)
    # the sim stops stepping: no sensor set, /clock stands still
    world.paused = True
    ticking.cancel()
    ros_node.spin_for(1.5)                                  # longer than stalled_after_s
    handle = _send(ros_node, client, ros_graph, travel_speed=0.0075, length=0.01, schedule='fast')
    assert not handle.accepted
    st = diag.wait(lambda s: 'stands still' in (diag.value(s, 'last_rejection') or ''), 'the rejection named',
                   ros_graph, since=0)
    assert 'stalled_after_s' in diag.value(st, 'last_rejection')
    # the graph steps again: a goal is accepted
    world.paused = False
    ticking.reset()
    diag.wait(lambda s: diag.value(s, 'checks') == 'pass', 'every check passing again', ros_graph)
    handle = _send(ros_node, client, ros_graph, travel_speed=0.0075, length=0.01, schedule='fast')
    assert handle.accepted
    client.destroy()
