"""Replay never reaches an output of the robot: the player's default plays the sensor and state topics of
the topic contract only (never a command topic, never a topic the contract does not know); a command
topic takes --play-commands and is refused while a driver of the robot is in the graph."""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from wmm_control import topics as T
from wmm_sim.bag import BagError, BagReader, BagWriter, default_qos_dict
from wmm_sim.nodes.player import GraphWatch, drivers_in_graph, plan
from wmm_sim.process_graph import executable_path
from wmm_test_support.graph_probe import wait_exit

REPO = Path(__file__).resolve().parents[2]
STEP_NS = 10_000_000
UNKNOWN = '/plc/output_enable'           # a topic of the bag the contract does not know


def write_bag(path, topics_types, n: int = 5, base_ns: int = 1_700_000_000_000_000_000):
    """A bag with ``n`` default messages (header stamp k * 10 ms where there is a header) per topic."""
    from rclpy.serialization import serialize_message
    with BagWriter(path) as w:
        for topic, type_name in topics_types.items():
            w.add_topic(topic, type_name, [default_qos_dict()])
        for k in range(n):
            for j, (topic, type_name) in enumerate(topics_types.items()):
                msg = T.message_class(type_name)()
                stamp = msg.clock if topic == T.CLOCK else getattr(getattr(msg, 'header', None), 'stamp', None)
                if stamp is not None:
                    stamp.sec, stamp.nanosec = divmod((k + 1) * STEP_NS, 1_000_000_000)
                w.write(topic, base_ns + (k + 1) * STEP_NS + j * 1000, serialize_message(msg))
    return path


@pytest.fixture
def contract_bag(tmp_path):
    """Every topic of the contract (what a make sim bag records, and more), plus an unknown one."""
    return write_bag(tmp_path / 'all', {**{t.name: t.type for t in T.TOPICS}, UNKNOWN: 'std_msgs/msg/Bool'})


def run_player(*args, timeout=90):
    exe = str(executable_path('wmm_sim', 'player'))
    return subprocess.run([exe, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def _error_line(text):
    errors = [ln for ln in text.splitlines() if ln.startswith('player: error:')]
    assert len(errors) == 1, text
    return errors[0]


# ---------------------------------------------------------------- plan (ROS-free)
def test_default_plan_of_a_bag_of_every_topic_plays_the_sensor_and_state_topics_only(contract_bag):
    p = plan(BagReader(contract_bag))
    expected = {t.name for t in T.TOPICS if not t.command}
    assert set(p.counts) == expected and set(p.types) == expected
    assert not any(T.is_command_topic(t) for t in p.counts) and not p.commands
    assert p.left_out == {**{t: 'command' for t in T.COMMAND_TOPICS}, UNKNOWN: 'unknown'}


def test_default_plan_of_the_committed_sample_bag_holds_none_of_its_command_topics():
    reader = BagReader(REPO / 'bags' / 'sample')
    recorded = [t for t in reader.topics if T.is_command_topic(t)]
    assert recorded                                      # it holds some: the motor commands, the motion
    p = plan(reader)
    assert not set(recorded) & set(p.types) and {p.left_out[t] for t in recorded} == {'command'}
    assert set(p.types) == set(reader.topics) - set(recorded)


def test_default_plan_leaves_the_command_topics_of_a_namespaced_robot_out(tmp_path):
    bag = write_bag(tmp_path / 'ns', {'/r1' + T.WELD_COMMAND: 'wmm_msgs/msg/WeldCommand',
                                      '/r1' + T.CYCLE: 'wmm_msgs/msg/CycleCommand',
                                      '/r1' + T.JOINT_STATES: 'sensor_msgs/msg/JointState',
                                      '/r1' + T.CLOCK: 'rosgraph_msgs/msg/Clock'})
    reader = BagReader(bag)
    assert set(plan(reader).counts) == {'/r1' + T.JOINT_STATES, '/r1' + T.CLOCK}
    with pytest.raises(BagError, match='--play-commands'):
        plan(reader, ['/r1' + T.WELD_COMMAND])


def test_unknown_topics_are_left_out_by_default_and_played_when_named(contract_bag):
    reader = BagReader(contract_bag)
    assert UNKNOWN not in plan(reader).counts
    assert UNKNOWN not in plan(reader, play_commands=True).counts
    assert plan(reader, [UNKNOWN], clock='off').counts == {UNKNOWN: 5}


@pytest.mark.parametrize('topic', T.COMMAND_TOPICS)
def test_a_command_topic_named_or_remapped_onto_takes_the_explicit_option(contract_bag, topic):
    reader = BagReader(contract_bag)
    for topics, remaps in (([topic], None), ([T.TRACKING_ERROR], {T.TRACKING_ERROR: topic})):
        with pytest.raises(BagError, match='--play-commands') as err:
            plan(reader, topics, remaps=remaps)
        assert topic in str(err.value)
    with pytest.raises(BagError, match='--play-commands'):
        plan(reader, [T.TRACKING_ERROR, topic])
    # by default a topic remapped onto a command topic is left out like one
    p = plan(reader, remaps={T.TRACKING_ERROR: topic})
    assert p.left_out[T.TRACKING_ERROR] == 'command' and T.TRACKING_ERROR not in p.topics
    p = plan(reader, [topic], clock='off', play_commands=True)
    assert p.counts == {topic: 5} and p.commands == [topic]
    # remapped off the command topic, it reaches no output: no option needed
    assert plan(reader, [topic], remaps={topic: '/replayed'}, clock='off').commands == []


def test_play_commands_alone_adds_the_bags_command_topics_of_the_contract(contract_bag):
    p = plan(BagReader(contract_bag), play_commands=True)
    assert set(p.commands) == set(T.COMMAND_TOPICS) and UNKNOWN in p.left_out
    assert set(p.counts) == {t.name for t in T.TOPICS}


def test_drivers_in_graph_names_the_robots_drivers_in_any_namespace():
    nodes = [('wmm_player', '/'), (T.WELD_DRIVER, '/'), (T.ARM_DRIVER, '/r2'), ('weld_driver_x', '/'),
             (T.MANIPULATOR_CONTROLLER, '/'), (T.BASE_DRIVER, '/a/b')]
    assert drivers_in_graph(nodes) == ['/a/b/base_driver', '/r2/arm_driver', '/weld_driver']
    assert drivers_in_graph([('wmm_player', '/'), (T.WELD_SUPERVISOR, '/')]) == []
    for name in T.ROBOT_DRIVERS:
        assert drivers_in_graph([(name, '/x')]) == [f'/x/{name}']


def test_graph_watch_clears_once_the_graph_settled_and_refuses_a_driver():
    me, other = ('wmm_player', '/'), ('recorder', '/')
    w = GraphWatch(settle_s=3.0, timeout_s=10.0)
    assert w.observe(0.0, [me]) == ([], False)
    assert w.observe(2.0, [me, other]) == ([], False)      # a node discovered: settling starts again
    assert w.observe(4.9, [me, other]) == ([], False)
    assert w.observe(5.0, [me, other]) == ([], True)
    w = GraphWatch(settle_s=3.0, timeout_s=10.0)
    w.observe(0.0, [me])
    assert w.observe(1.0, [me, (T.WELD_DRIVER, '/r1')]) == (['/r1/weld_driver'], True)
    w = GraphWatch(settle_s=3.0, timeout_s=10.0)           # a graph that keeps changing: the limit
    done = [w.observe(float(k), [me] + [(f'n{k}', '/')])[1] for k in range(12)]
    assert done.index(True) == 10


def test_player_refuses_a_named_command_topic_without_the_option(contract_bag):
    res = run_player(contract_bag, '--topics', T.WELD_COMMAND)
    assert res.returncode == 2 and 'Traceback' not in res.stderr + res.stdout
    err = _error_line(res.stderr)
    assert T.WELD_COMMAND in err and '--play-commands' in err and 'published' not in res.stdout


def test_player_refuses_a_command_topic_remapped_by_ros_args_without_the_option(contract_bag):
    res = run_player(contract_bag, '--topics', T.TRACKING_ERROR, '--clock', 'off', '--ros-args', '-r',
                     f'{T.TRACKING_ERROR}:={T.ESTOP}')
    assert res.returncode == 2 and 'Traceback' not in res.stderr + res.stdout
    err = _error_line(res.stderr)
    assert T.ESTOP in err and '--play-commands' in err and 'published' not in res.stdout


# ---------------------------------------------------------------- into the graph
N = 40


@pytest.fixture
def weld_bag(tmp_path):
    return write_bag(tmp_path / 'weld', {T.WELD_COMMAND: 'wmm_msgs/msg/WeldCommand'}, n=N)


def _weld_player(ros_graph, bag, *extra):
    return ros_graph.start_command([str(executable_path('wmm_sim', 'player')), str(bag), '--play-commands',
                                    '--topics', T.WELD_COMMAND, '--clock', 'off', '--wait-subscribers', '1',
                                    *extra], 'player')


@pytest.mark.graph
@pytest.mark.parametrize('namespace', ['', '/r7'], ids=['root', 'namespaced'])
def test_player_refuses_commands_while_a_driver_is_in_the_graph(ros_graph, ros_node, rclpy_session, weld_bag,
                                                                 namespace):
    from wmm_msgs.msg import WeldCommand
    got = ros_node.collect(T.WELD_COMMAND, WeldCommand, qos=1000)
    driver = rclpy_session.create_node(T.WELD_DRIVER, namespace=namespace or None)   # a plain node of that name
    try:
        proc = _weld_player(ros_graph, weld_bag)
        wait_exit(proc, 60, ros_node.spin, 'player to refuse')
        ros_node.spin_for(0.5)
    finally:
        driver.destroy_node()
    log = proc.log()
    assert proc.popen.returncode == 2 and 'Traceback' not in log, log
    err = _error_line(log)
    assert f'{namespace}/{T.WELD_DRIVER}' in err and T.WELD_COMMAND in err, err
    assert got == [] and 'player: published' not in log


@pytest.mark.graph
def test_player_plays_commands_into_a_graph_without_drivers(ros_graph, ros_node, weld_bag):
    from wmm_msgs.msg import WeldCommand
    got = ros_node.collect(T.WELD_COMMAND, WeldCommand, qos=1000)
    proc = _weld_player(ros_graph, weld_bag, '--rate', '5')
    ros_node.wait_for_messages(T.WELD_COMMAND, N, timeout=60, graph=ros_graph)
    wait_exit(proc, 30, ros_node.spin, 'player to finish')
    assert proc.popen.returncode == 0, proc.log()
    assert len(got) == N and f'published {N} message(s)' in proc.log()


@pytest.mark.graph
def test_player_stops_playing_commands_when_a_driver_appears(ros_graph, ros_node, rclpy_session, weld_bag):
    from wmm_msgs.msg import WeldCommand
    got = ros_node.collect(T.WELD_COMMAND, WeldCommand, qos=1000)
    proc = _weld_player(ros_graph, weld_bag, '--rate', '0.01')       # one message a second
    ros_node.wait_for_messages(T.WELD_COMMAND, 1, timeout=60, graph=ros_graph)
    driver = rclpy_session.create_node(T.ARM_DRIVER)
    try:
        wait_exit(proc, 60, ros_node.spin, 'player to stop')
        ros_node.spin_for(0.5)
    finally:
        driver.destroy_node()
    log = proc.log()
    assert proc.popen.returncode == 2 and 'Traceback' not in log, log
    err = _error_line(log)
    assert f'/{T.ARM_DRIVER}' in err and 'stopped' in err, err
    assert 1 <= len(got) < N
