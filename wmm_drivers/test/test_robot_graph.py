"""robot.launch.py and robot_graph: the launch file compiles, and the graph agrees with the topic
contract, the installed executables and the parameters the nodes really declare."""
from pathlib import Path

import pytest
import yaml

from wmm_control import topics
from wmm_sim.process_graph import executable_path
from wmm_test_support.graph_probe import call_idempotent
from wmm_drivers import robot_graph

PKG = Path(__file__).resolve().parents[1]
LAUNCH = PKG / 'launch' / 'robot.launch.py'


def test_launch_file_starts_the_robot_graph_of_its_specs():
    from wmm_test_support.launch_files import assert_launch_file_starts, load_launch_file
    mod = load_launch_file(LAUNCH)
    assert {a[0] for a in mod.ARGUMENTS} == {'profile', 'robot_config', 'autostart', 'control_rate_hz', 'namespace'}
    assert_launch_file_starts(mod, (
        ({}, robot_graph.robot_specs(control_rate_hz=100.0)),
        ({'profile': 'paper', 'autostart': 'false', 'control_rate_hz': '200'},
         robot_graph.robot_specs(profile='paper', autostart=False, control_rate_hz=200.0))))


def test_graph_has_every_robot_node_once_and_they_are_installed():
    specs = robot_graph.robot_specs()
    names = [s.name for s in specs]
    assert sorted(names) == sorted([*robot_graph.DRIVERS, topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER,
                                    topics.WELD_SUPERVISOR])
    for s in specs:
        assert executable_path(s.package, s.executable).is_file()
        assert all(Path(f).is_file() for f in s.params_files)
    # every topic the contract says a driver publishes on the robot has that driver in the graph
    for t in topics.TOPICS:
        if t.sim_only:
            continue
        robot_pub = t.publisher.split(' (robot)')[0] if '(robot)' in t.publisher else t.publisher
        if robot_pub in (topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER, topics.WELD_SUPERVISOR) \
                or robot_pub.endswith('_driver'):
            assert robot_pub in names, t.name


def test_nothing_moves_on_the_robot_before_a_weld_goal():
    """robot.yaml gates both controllers by the weld supervisor's cycle; the supervisor steps per sample."""
    import yaml
    cfg = yaml.safe_load(robot_graph.config_path().read_text())
    for name in (topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER):
        assert robot_graph.config_entry(cfg, name)['require_cycle'] is True
    assert robot_graph.config_entry(cfg, topics.WELD_SUPERVISOR)['trigger'] == 'sample'


def test_base_driver_geometry_follows_the_profile():
    from wmm_control.params import load_profile
    g = load_profile('production').geometry
    base = next(s for s in robot_graph.robot_specs() if s.name == topics.BASE_DRIVER)
    assert base.parameters['calibration.wheel_radius'] == g.r
    assert base.parameters['calibration.half_track'] == g.b


def _flatten(d, prefix=''):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flatten(v, f'{prefix}{k}.')
        else:
            yield f'{prefix}{k}', v


@pytest.mark.graph
def test_every_robot_yaml_parameter_is_declared_by_its_node(ros_graph, ros_node, tmp_path):
    """A typo in robot.yaml would be ignored silently by ROS: check each key against the live node."""
    from rcl_interfaces.srv import ListParameters
    cfg = yaml.safe_load(robot_graph.config_path().read_text())
    specs = robot_graph.robot_specs(autostart=False)
    for s in specs:
        params = dict(s.parameters)
        if s.name in robot_graph.DRIVERS:
            params['port'] = str(tmp_path / 'no_board')       # the nodes must come up without boards
        ros_graph.start(s.package, s.executable, name=s.name, params=params, params_files=s.params_files)
    ros_node.wait_for_nodes([s.name for s in specs], graph=ros_graph)
    for s in specs:
        client = ros_node.node.create_client(ListParameters, f'/{s.name}/list_parameters')
        reply = call_idempotent(client, ListParameters.Request(), 20, ros_node.spin, client.srv_name, ros_graph.report)
        declared = set(reply.result.names)
        wanted = {k for k, _ in _flatten(robot_graph.config_entry(cfg, s.name))}
        assert wanted <= declared, f'{s.name}: robot.yaml sets undeclared {sorted(wanted - declared)}'
    ros_graph.assert_alive()
