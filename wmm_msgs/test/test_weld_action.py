"""wmm_msgs/action/Weld: the contract of issue 13 item 1 (goal, feedback, result with its outcome
constants), generated for Python, and usable by rclpy's ActionServer/ActionClient (goal accepted,
feedback received, result returned)."""
import re
from pathlib import Path

import pytest

ACTION = Path(__file__).resolve().parents[1] / 'action' / 'Weld.action'
FIELD = re.compile(r'^(?P<type>[\w/]+(\[\d*\])?)\s+(?P<name>\w+)\s*(=\s*(?P<value>\S+))?\s*(#\s*(?P<comment>.*))?$')

GOAL = {'travel_speed': 'double', 'length': 'double', 'schedule': 'string'}
RESULT = {'outcome': 'uint8', 'reason': 'string', 'distance': 'double', 'duration': 'double',
          'e2_rms': 'double', 'verdict': 'string', 'heat_input_mean': 'double', 'record': 'string',
          'restarts': 'uint32', 'restart_lost_at': 'sequence<double>', 'restart_restruck_at': 'sequence<double>'}
FEEDBACK = {'phase': 'string', 'distance': 'double', 'travel_speed': 'double', 'e1': 'double',
            'e2': 'double', 'e3': 'double', 'arc_on': 'boolean'}


def _sections():
    """The three sections of the .action file as lists of (type, name, value, comment)."""
    out = [[]]
    for line in ACTION.read_text().splitlines():
        line = line.strip()
        if line == '---':
            out.append([])
            continue
        if not line or line.startswith('#'):
            continue
        m = FIELD.match(line)
        assert m, f'Weld.action: cannot parse {line!r}'
        out[-1].append((m['type'], m['name'], m['value'], m['comment'] or ''))
    return out


def test_action_file_has_goal_result_feedback_with_units():
    sections = _sections()
    assert len(sections) == 3
    for section in sections:
        for typ, name, value, comment in section:
            if typ.startswith(('float', 'int', 'uint')):
                assert comment, f'Weld.action: {name} has no comment with its unit/meaning'


def test_generated_classes_have_the_contract_fields():
    from wmm_msgs.action import Weld
    assert Weld.Goal.get_fields_and_field_types() == GOAL
    assert Weld.Result.get_fields_and_field_types() == RESULT
    assert Weld.Feedback.get_fields_and_field_types() == FEEDBACK


def test_outcome_constants():
    from wmm_msgs.action import Weld
    assert (Weld.Result.COMPLETED, Weld.Result.CANCELLED, Weld.Result.ABORTED) == (0, 1, 2)
    consts = {name: int(value) for typ, name, value, _ in _sections()[1] if value is not None}
    assert consts == {'COMPLETED': 0, 'CANCELLED': 1, 'ABORTED': 2}


def test_defaults_mean_profile_speed_seam_end_default_schedule():
    from wmm_msgs.action import Weld
    g = Weld.Goal()
    assert (g.travel_speed, g.length, g.schedule) == (0.0, 0.0, '')


def test_action_server_and_client_round_trip(rclpy_session):
    """An rclpy ActionServer and ActionClient over Weld: the goal is accepted, the client receives
    the feedback the server publishes, and the result arrives with its fields."""
    import rclpy
    from rclpy.action import ActionClient, ActionServer
    from rclpy.executors import SingleThreadedExecutor

    from wmm_test_support.graph_probe import wait_until
    from wmm_msgs.action import Weld

    server_node = rclpy.create_node('weld_action_test_server')
    client_node = rclpy.create_node('weld_action_test_client')
    executor = SingleThreadedExecutor()
    executor.add_node(server_node)
    executor.add_node(client_node)
    received_goals = []

    def execute(goal_handle):
        received_goals.append(goal_handle.request)
        fb = Weld.Feedback(phase='travel', distance=0.1, travel_speed=goal_handle.request.travel_speed,
                           e1=0.001, e2=-0.002, e3=0.01, arc_on=True)
        goal_handle.publish_feedback(fb)
        goal_handle.succeed()
        return Weld.Result(outcome=Weld.Result.COMPLETED, reason='completed', distance=0.4,
                           duration=60.0, e2_rms=0.0005)

    feedback = []
    server = ActionServer(server_node, Weld, '/wmm/weld', execute)
    client = ActionClient(client_node, Weld, '/wmm/weld')
    try:
        wait_until(client.server_is_ready, 20.0, lambda dt: executor.spin_once(timeout_sec=dt),
                   'the Weld action server')
        send = client.send_goal_async(Weld.Goal(travel_speed=0.0075, length=0.4, schedule='default'),
                                      feedback_callback=lambda m: feedback.append(m.feedback))
        wait_until(send.done, 20.0, lambda dt: executor.spin_once(timeout_sec=dt), 'goal response')
        handle = send.result()
        assert handle.accepted
        res = handle.get_result_async()
        wait_until(res.done, 20.0, lambda dt: executor.spin_once(timeout_sec=dt), 'the result')
        result = res.result().result
        assert result.outcome == Weld.Result.COMPLETED
        assert result.distance == pytest.approx(0.4)
        assert received_goals[0].length == pytest.approx(0.4)
        assert received_goals[0].schedule == 'default'
        wait_until(lambda: feedback, 10.0, lambda dt: executor.spin_once(timeout_sec=dt), 'feedback')
        assert feedback[0].phase == 'travel' and feedback[0].arc_on
        assert feedback[0].travel_speed == pytest.approx(0.0075)
    finally:
        server.destroy()
        client.destroy()
        executor.shutdown()
        server_node.destroy_node()
        client_node.destroy_node()


def test_the_cycle_uses_the_action_s_outcome_constants():
    from wmm_control import weld_cycle
    from wmm_msgs.action import Weld
    assert (weld_cycle.COMPLETED, weld_cycle.CANCELLED, weld_cycle.ABORTED) == \
        (Weld.Result.COMPLETED, Weld.Result.CANCELLED, Weld.Result.ABORTED)
