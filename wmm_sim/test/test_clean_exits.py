"""Clean exits (issue 16, item 5): every node executable the packages install exits 0 on SIGINT and on
SIGTERM after its clean shutdown, so ``ros2 launch`` reports it as finished cleanly, not ``process has
died [... exit code 130 ...]``.

The executables are listed from the packages' setup.py entry points (as tests/test_readme_nodes.py
does), so a new executable must be classified here: a NODE (started with parameters that let it come
up without hardware, checked) or a one-shot TOOL (a command run from a shell that ends by itself;
interrupted, it keeps the shell convention 130 so a script can tell "interrupted" from "done").
"""
import re
import signal
from pathlib import Path

import pytest

from wmm_control import topics as T
from wmm_sim.process_graph import executable_path

ROOT = Path(__file__).resolve().parents[2]
SAMPLE_BAG = ROOT / 'bags' / 'sample'


def entry_points():
    out = []
    for pkg in ('wmm_control', 'wmm_drivers', 'wmm_sim'):
        scripts = re.findall(r"'(\w+) = [\w.]+:\w+'", (ROOT / pkg / 'setup.py').read_text())
        assert scripts, pkg
        out += [(pkg, s) for s in scripts]
    return out


def _ros(**params):
    args = ['--ros-args']
    for k, v in params.items():
        args += ['-p', f'{k}:={v}']
    return args


# executable -> (node name to wait for, argv after the executable given a tmp dir)
NODES = {
    ('wmm_control', 'manipulator_controller'): (T.MANIPULATOR_CONTROLLER, lambda tmp: []),
    ('wmm_control', 'platform_controller'): (T.PLATFORM_CONTROLLER, lambda tmp: []),
    # no boards here: the drivers come up unconfigured (ports absent) and must still exit cleanly
    ('wmm_drivers', 'touch_sensor_driver'): (T.TOUCH_SENSOR_DRIVER, lambda tmp: _ros(port=str(tmp / 'none'))),
    ('wmm_drivers', 'joint_sensor_driver'): (T.JOINT_SENSOR_DRIVER, lambda tmp: _ros(port=str(tmp / 'none'))),
    ('wmm_drivers', 'base_driver'): (T.BASE_DRIVER, lambda tmp: _ros(port=str(tmp / 'none'))),
    ('wmm_drivers', 'arm_driver'): (T.ARM_DRIVER, lambda tmp: _ros(port=str(tmp / 'none'))),
    ('wmm_drivers', 'weld_driver'): (T.WELD_DRIVER, lambda tmp: _ros(port=str(tmp / 'none'))),
    # no sensors here: it serves the action and waits (idle)
    ('wmm_control', 'weld_supervisor'): (T.WELD_SUPERVISOR, lambda tmp: []),
    # the sim waits for its controllers (none here): interrupted before the weld
    ('wmm_sim', 'sim'): (T.SIM, lambda tmp: _ros(duration_s=5.0, series_path=str(tmp / 'series.npz'),
                                                  stats_path=str(tmp / 'stats.json'))),
    ('wmm_sim', 'board_emulators'): ('board_emulators', lambda tmp: _ros(
        touch_path=str(tmp / 'touch'), arm_joints_path=str(tmp / 'arm_joints'),
        arm_motors_path=str(tmp / 'arm_motors'), base_path=str(tmp / 'base'))),
    ('wmm_sim', 'foxglove_view'): ('wmm_foxglove_view', lambda tmp: _ros(port=0)),
    ('wmm_sim', 'recorder'): (T.RECORDER, lambda tmp: _ros(output=str(tmp / 'bag'))),
    # playing the committed bag slowly, in a loop: interrupted mid-play
    ('wmm_sim', 'player'): ('wmm_player', lambda tmp: [str(SAMPLE_BAG), '--rate', '0.2', '--loop',
                                                       '--topics', T.TRACKING_ERROR, '--clock', 'off',
                                                       '--wait-subscribers', '1']),
}
TOOLS = {
    ('wmm_control', 'estop_reset'): 'one service call per node, ends by itself',
    ('wmm_sim', 'run_sim'): '`make sim`; interrupted it shuts its graph down (test_run_sim.py)',
    ('wmm_sim', 'plot_bag'): '`make plot`, a batch job without ROS',
    ('wmm_sim', 'replay_check'): '`make replay`, a batch job',
    ('wmm_sim', 'composed_sim'): 'the nodes of make sim in one process, started by run_sim with --specs-json; '
                                 'its interrupt is tested both ways in test_run_sim.py',
    ('wmm_control', 'weld'): 'the operator client: SIGINT/SIGTERM cancel the goal (test_weld_client.py)',
    ('wmm_drivers', 'check'): 'the pre-flight check, ends by itself (test_preflight.py)',
    ('wmm_drivers', 'install_udev'): 'an installer, ends by itself',
    ('wmm_drivers', 'install_service'): 'an installer, ends by itself',
    ('wmm_drivers', 'robot_service'): 'supervises ros2 launch; SIGTERM -> SIGINT to launch (test_service.py)',
}


def test_every_executable_is_classified():
    missing = [f'{p} {e}' for p, e in entry_points() if (p, e) not in NODES and (p, e) not in TOOLS]
    assert not missing, f'classify these executables in {Path(__file__).name}: {missing}'


def _wait_spinning(probe, node_name, graph):
    """Until the node answers its list_parameters service: constructed and spinning (a signal during
    construction is a different case from the shutdown of a running node)."""
    from rcl_interfaces.srv import ListParameters
    from wmm_test_support.graph_probe import call_idempotent
    probe.wait_for_nodes([node_name], timeout=30, graph=graph)
    client = probe.node.create_client(ListParameters, f'/{node_name}/list_parameters')
    try:
        call_idempotent(client, ListParameters.Request(), 30, probe.spin, f'{node_name} list_parameters',
                        on_timeout=graph.report)
    finally:
        probe.node.destroy_client(client)


@pytest.mark.graph
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('exe', sorted(NODES), ids=[e for _, e in sorted(NODES)])
def test_node_exits_0_on_signal(ros_graph, ros_node, tmp_path, exe, sig):
    from wmm_test_support.graph_probe import wait_until
    pkg, name = exe
    node_name, argv = NODES[exe]
    if name == 'player':     # it plays between spins (no service answers): wait for what it plays
        from wmm_msgs.msg import TrackingError
        ros_node.collect(T.TRACKING_ERROR, TrackingError)
    proc = ros_graph.start_command([str(executable_path(pkg, name)), *argv(tmp_path)], name)
    if name == 'player':
        ros_node.wait_for_messages(T.TRACKING_ERROR, 1, timeout=30, graph=ros_graph)
    else:
        _wait_spinning(ros_node, node_name, ros_graph)
    proc.signal(sig)
    wait_until(lambda: not proc.alive(), 30, ros_node.spin, f'{name} to exit on {sig.name}',
               on_timeout=ros_graph.report)
    log = proc.log()
    assert proc.popen.returncode == 0, f'{name} exit {proc.popen.returncode} on {sig.name}:\n{log[-3000:]}'
    assert 'Traceback' not in log, log[-3000:]


@pytest.mark.graph
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_one_shot_tool_interrupted_says_130(ros_graph, ros_node, sig):
    """estop_reset waiting for a controller that is not there: interrupted, 130 and no traceback."""
    from wmm_test_support.graph_probe import wait_until
    proc = ros_graph.start_command([str(executable_path('wmm_control', 'estop_reset')), '--timeout', '600'],
                                   'estop_reset')
    ros_node.wait_for_nodes(['estop_reset'], timeout=30, graph=ros_graph)
    wait_until(lambda: ros_node.node.get_client_names_and_types_by_node('estop_reset', '/'), 30, ros_node.spin,
               'estop_reset waiting for its service', on_timeout=ros_graph.report)
    proc.signal(sig)
    wait_until(lambda: not proc.alive(), 30, ros_node.spin, f'estop_reset to exit on {sig.name}',
               on_timeout=ros_graph.report)
    assert proc.popen.returncode == 130, proc.log()[-3000:]
    assert 'Traceback' not in proc.log(), proc.log()[-3000:]
