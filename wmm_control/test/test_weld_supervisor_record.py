"""The weld supervisor's weld record (graph test, the scripted world of test_weld_supervisor): the
setpoints go out with every weld command; a completed cycle's record is in records_dir, PASS, announced
latched on /wmm/weld/record and summarised in the result; the record is on disk while the weld runs,
and an aborted weld's record is INCOMPLETE and keeps what was welded."""
import json
import time

import pytest

pytest.importorskip('rclpy')

from wmm_control import topics  # noqa: E402
from wmm_test_support.graph_probe import DiagnosticsWatch, wait_until  # noqa: E402
from wmm_test_support.weld_world import FAST, World  # noqa: E402
from wmm_control.nodes.weld_client import send_goal, watch_goal_status  # noqa: E402


@pytest.fixture
def supervisor(ros_graph, ros_node, tmp_path):
    f = tmp_path / 'schedules.yaml'
    f.write_text(FAST)
    records = tmp_path / 'records'
    from wmm_control.nodes.specs import weld_supervisor_spec
    spec = weld_supervisor_spec(schedule_file=str(f), extra_parameters={
        'sensor_timeout_s': 0.5, 'command_timeout_s': 0.5, 'weld_state_timeout_s': 0.5,
        'records_dir': str(records), 'record_write_period_s': 0.2})
    ros_graph.start(spec.package, spec.executable, spec.name, params=spec.parameters)
    from rclpy.action import ActionClient
    from wmm_msgs.action import Weld
    world = World(ros_node)
    world.board = True
    diag = DiagnosticsWatch(ros_node, topics.WELD_SUPERVISOR)
    client = ActionClient(ros_node.node, Weld, topics.WELD_ACTION)
    wait_until(client.server_is_ready, 30, ros_node.spin, 'the weld action server', on_timeout=ros_graph.report)
    diag.wait(lambda s: diag.value(s, 'checks') == 'pass', 'every check passing', ros_graph)
    yield world, client, records
    client.destroy()


def _goal(probe, client, graph, **goal):
    from wmm_msgs.action import Weld
    status = watch_goal_status(probe.node, topics.WELD_ACTION)
    deadline = time.monotonic() + 20
    handle = send_goal(client, Weld, Weld.Goal(**goal), status, probe.spin, lambda: time.monotonic() > deadline)
    assert handle is not None and handle.accepted, graph.report()
    return handle


def _result(probe, handle, graph):
    fut = handle.get_result_async()
    wait_until(fut.done, 60, probe.spin, 'the weld result', on_timeout=graph.report)
    return fut.result().result


def _read(path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):     # not there yet (never half a file: it is renamed into place)
        return None


def test_the_record_of_a_completed_and_of_an_aborted_weld(supervisor, ros_node, ros_graph):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from wmm_msgs.action import Weld
    from wmm_msgs.msg import WeldRecordInfo
    world, client, records = supervisor
    res = _result(ros_node, _goal(ros_node, client, ros_graph, travel_speed=0.0075, length=0.01, schedule='fast'),
                  ros_graph)
    assert res.outcome == Weld.Result.COMPLETED, res.reason
    # the procedure's setpoints went with the weld commands of the cycle (the default's, 160 A, 22 V)
    arcs = [w for w in world.welds if w.arc_on]
    assert arcs and all((w.current_setpoint, w.voltage_setpoint) == (160.0, 22.0) for w in arcs)
    # the result's summary: PASS (the world reads back the setpoints), 0.8 * 22 V * 160 A / 7.5 mm/s
    assert res.verdict == 'PASS' and res.record.startswith('weld_wmm_') and res.record.endswith('_c1.json')
    assert res.heat_input_mean == pytest.approx(0.8 * 22 * 160 / 0.0075 * 1e-6, rel=0.02)
    d = json.loads((records / res.record).read_text())
    assert d['verdict'] == 'PASS' and d['outcome'] == 'COMPLETED' and d['cycle_id'] == 1
    assert d['summary']['length_m'] == pytest.approx(0.01, abs=0.003) and 6 <= len(d['rows']) <= 14
    # announced latched: a subscriber that comes after the weld gets the final announcement
    got = []
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ros_node.node.create_subscription(WeldRecordInfo, topics.WELD_RECORD, got.append, qos)
    wait_until(lambda: got, 20, ros_node.spin, 'the latched weld record announcement', on_timeout=ros_graph.report)
    m = got[-1]
    assert m.done and m.name == res.record and m.verdict == 'PASS' and m.outcome == 'COMPLETED'
    assert m.path == str(records / res.record) and list(m.flagged_quantity) == []
    assert json.loads(m.procedure)['current_setpoint_a'] == 160.0 and m.travel_speed == 0.0075

    # a long weld: its record is on disk while it runs (INCOMPLETE, growing); an e-stop aborts it and the
    # record keeps what was welded
    handle = _goal(ros_node, client, ros_graph, travel_speed=0.0075, length=0.5, schedule='fast')
    wait_until(lambda: any(m.cycle_id == 2 and not m.done for m in got), 20, ros_node.spin, 'the second record opened')
    path = records / next(m.name for m in got if m.cycle_id == 2)
    wait_until(lambda: (_read(path) or {}).get('summary', {}).get('welded_mm', 0) >= 5, 60, ros_node.spin,
               '5 mm welded in the record on disk', on_timeout=ros_graph.report)
    running = _read(path)
    assert running['verdict'] == 'INCOMPLETE' and running['outcome'] == ''
    assert 'not finished' in running['verdict_reason']
    world.estop(True)
    res = _result(ros_node, handle, ros_graph)
    assert res.outcome == Weld.Result.ABORTED and res.verdict == 'INCOMPLETE'
    final = json.loads(path.read_text())
    assert final['verdict'] == 'INCOMPLETE' and final['outcome'] == 'ABORTED' and 'e-stop' in final['reason']
    assert len(final['rows']) >= len(running['rows']) and final['rows'][:len(running['rows']) - 1] == \
        running['rows'][:len(running['rows']) - 1]      # (the last row of the running one was still open)
    wait_until(lambda: any(m.cycle_id == 2 and m.done for m in got), 20, ros_node.spin, 'the final announcement')
    world.estop(False)
