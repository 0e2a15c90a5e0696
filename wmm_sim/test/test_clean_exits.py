"""Clean exits (issue 16, item 5): every executable the packages install exits 0 on SIGINT and on
SIGTERM after its clean shutdown, so ``ros2 launch`` reports it as finished cleanly, not ``process has
died [... exit code 130 ...]``.

The executables are listed from the packages' setup.py entry points (as tests/test_readme_nodes.py
does), so a new executable must be classified here: a NODE (started with parameters that let it come
up without hardware, checked), a ONE_SHOT command (ends by itself; interrupted mid-work it exits 0
too, with one line saying it was interrupted and what it wrote -- checked), or a TOOL (an installer,
a batch job without ROS, or a command whose own contract gives its interrupt another exit status:
the ``weld`` client exits 0 only for a COMPLETED weld, a cancelled one is 1).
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
# one-shot commands interrupted mid-work: argv after the executable given a tmp dir, env, and the log
# text that says the work is under way (then the signal comes)
ONE_SHOT = {
    # waiting for a controller that is not there
    ('wmm_control', 'estop_reset'): (lambda tmp: ['--timeout', '600'], {}, None),
    # replaying the committed bag (its first step replayed)
    ('wmm_sim', 'replay_check'): (lambda tmp: [str(SAMPLE_BAG), '--logs', str(tmp / 'replay_logs')], {},
                                  'replay_check: step 1/'),
    # a long weld, interrupted once it runs (the progress line shows the real-time factor); to the seam's
    # end (1 m, ~140 s of sim), not the default 0.35 m: at make sim's 36x that left ~1.5 s for the signal
    ('wmm_sim', 'run_sim'): (lambda tmp: ['--duration', '600', '--length', '0', '--out', str(tmp / 'runs'),
                                          '--no-plots'],
                             {'WMM_SIM_STARTUP_TIMEOUT_S': '60', 'PYTHONUNBUFFERED': '1'}, 'RTF'),
}
TOOLS = {
    ('wmm_sim', 'plot_bag'): '`make plot`, a batch job without ROS',
    ('wmm_sim', 'weld_report'): 'weld records from a bag, a batch job without ROS (test_weld_record_sim.py)',
    ('wmm_sim', 'composed_sim'): 'the nodes of make sim in one process, started by run_sim with --specs-json; '
                                 'its interrupt is tested both ways in test_run_sim.py',
    ('wmm_control', 'weld'): 'the operator client: SIGINT/SIGTERM cancel the goal, exit 1 (not COMPLETED: its '
                             'contract, test_weld_client.py)',
    ('wmm_drivers', 'check'): 'the pre-flight check, ends by itself (test_preflight.py)',
    ('wmm_drivers', 'install_udev'): 'an installer, ends by itself',
    ('wmm_drivers', 'install_service'): 'an installer, ends by itself',
    ('wmm_drivers', 'robot_service'): 'supervises ros2 launch; SIGTERM -> SIGINT to launch (test_service.py)',
}


def test_every_executable_is_classified():
    missing = [f'{p} {e}' for p, e in entry_points() if (p, e) not in {**NODES, **ONE_SHOT, **TOOLS}]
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
    from wmm_test_support.graph_probe import wait_exit, wait_until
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
    wait_exit(proc, 30, ros_node.spin, f'{name} to exit on {sig.name}')
    log = proc.log()
    assert proc.popen.returncode == 0, f'{name} exit {proc.popen.returncode} on {sig.name}:\n{log[-3000:]}'
    assert 'Traceback' not in log, log[-3000:]


@pytest.mark.graph
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('exe', sorted(ONE_SHOT), ids=[e for _, e in sorted(ONE_SHOT)])
def test_one_shot_command_interrupted_exits_0_and_says_so(ros_graph, ros_node, tmp_path, exe, sig):
    """Interrupted mid-work: exit 0 after its clean shutdown, no traceback, and the last line it prints
    says it was interrupted (what it wrote is checked per command in its own tests)."""
    from wmm_test_support.graph_probe import wait_exit, wait_until
    pkg, name = exe
    argv, env, ready = ONE_SHOT[exe]
    proc = ros_graph.start_command([str(executable_path(pkg, name)), *argv(tmp_path)], name, env=env)
    if ready is None:      # estop_reset: its node is on our domain, waiting for the reset service
        ros_node.wait_for_nodes([name], timeout=30, graph=ros_graph)
        wait_until(lambda: ros_node.node.get_client_names_and_types_by_node(name, '/'), 30, ros_node.spin,
                   f'{name} waiting for its service', on_timeout=ros_graph.report)
    else:                  # the others run on a private domain: their output says they are at work
        wait_until(lambda: ready in proc.log(), 120, ros_node.spin, f'{name} at work',
                   on_timeout=ros_graph.report)
    proc.signal(sig)
    wait_exit(proc, 60, ros_node.spin, f'{name} to exit on {sig.name}')
    log = proc.log()
    assert proc.popen.returncode == 0, f'{name} exit {proc.popen.returncode} on {sig.name}:\n{log[-3000:]}'
    assert 'Traceback' not in log, log[-3000:]
    last = [ln for ln in log.splitlines() if ln.strip()][-1]
    assert last.startswith(f'{name}: interrupted'), log[-3000:]
