"""The operator's commands on the real ``ros2`` CLI and ``launch`` (wmm_test_support.ros2_cli): every
launch file started by ``ros2 launch`` and ended by Ctrl-C as a terminal sends it (SIGINT to the whole
process group, which the launch forwards again), during start-up and while running; every process
"finished cleanly", no FATAL, no traceback. On the way: ``ros2 lifecycle`` on the drivers, ``ros2 param
set`` refusals, ``ros2 topic echo/hz``."""
import re

import pytest
import yaml

from wmm_control import topics as T
from wmm_drivers import robot_graph
from wmm_test_support.ros2_cli import Ros2, assert_all_finished_cleanly, run, wait_entry_points_running

pytestmark = [pytest.mark.ros2_cli, pytest.mark.graph, pytest.mark.slow]

START_S = 90.0      # a graph's start on a loaded 2-core machine (discovery, imports)
END_S = 40.0        # its end after Ctrl-C (the launch's own escalation to SIGTERM comes at 5 s)
CLI_S = 60.0        # one short ros2 command


@pytest.fixture
def launch(ros2_exe, tmp_path):
    """``launch('launch', 'pkg', 'file.launch.py', ...)``: a ros2 command in its own process group;
    whatever is left of each is stopped at teardown."""
    made = []

    def start(*args, name='launch'):
        p = Ros2(ros2_exe, args, tmp_path / f'{name}-{len(made)}.log', env={'ROS_LOG_DIR': str(tmp_path / 'ros_log')})
        made.append(p)
        return p
    yield start
    for p in made:
        p.kill()


def ctrl_c(p: Ros2) -> None:
    p.interrupt()
    p.wait(END_S)


@pytest.mark.parametrize('composed', ['true', 'false'])
def test_sim_launch_ctrl_c_while_running(launch, composed):
    sim = launch('launch', 'wmm_sim', 'sim.launch.py', f'composed:={composed}')
    sim.wait_for(r'holding at t = .* until a weld goal', START_S)
    if composed == 'false':      # the controllers' supervisors have run (their 1 Hz diagnostics)
        sim.wait_for(r'\[platform_controller\]: idle', START_S)
    ctrl_c(sim)
    assert_all_finished_cleanly(sim, expected=1 if composed == 'true' else 4)


def test_sim_launch_ctrl_c_during_start_up(launch):
    """Ctrl-C as soon as every process runs its entry point (importing rclpy, building its node,
    discovering the others)."""
    sim = launch('launch', 'wmm_sim', 'sim.launch.py', 'composed:=false', 'realtime:=true')
    wait_entry_points_running(sim, 4, START_S)
    ctrl_c(sim)
    assert_all_finished_cleanly(sim, expected=4)


def test_controllers_launch_param_refusal_echo_hz_and_ctrl_c(launch, ros2_exe, tmp_path):
    ctl = launch('launch', 'wmm_control', 'controllers.launch.py')
    ctl.wait_for(r'\[manipulator_controller\]: .*(no message|idle)', START_S)
    # out of its declared range: refused, the node says why, the value is unchanged
    rc, out = run(ros2_exe, ['param', 'set', '--no-daemon', '--spin-time', '5', f'/{T.MANIPULATOR_CONTROLLER}',
                             'control_rate_hz', '5000.0'], tmp_path / 'param.log', CLI_S)
    assert 'Setting parameter failed' in out, out
    rc, out = run(ros2_exe, ['param', 'get', '--no-daemon', '--spin-time', '5', f'/{T.MANIPULATOR_CONTROLLER}',
                             'control_rate_hz'], tmp_path / 'get.log', CLI_S)
    assert re.search(r'value is: 100(\.0)?\b', out), out
    rc, out = run(ros2_exe, ['topic', 'echo', '--no-daemon', '--spin-time', '5', '--once', T.DIAGNOSTICS,
                             'diagnostic_msgs/msg/DiagnosticArray'], tmp_path / 'echo.log', CLI_S)
    assert rc == 0 and 'controller' in out, out
    hz = launch('topic', 'hz', T.DIAGNOSTICS, name='hz')
    hz.wait_for(r'average rate: \d', CLI_S)
    ctrl_c(hz)
    ctrl_c(ctl)
    assert_all_finished_cleanly(ctl, expected=2)


def _board_emulators(launch, tmp_path):
    """``ros2 run wmm_sim board_emulators`` (the five boards on ptys); it and each driver's port."""
    hil = tmp_path / 'hil'
    boards = {'touch': T.TOUCH_SENSOR_DRIVER, 'arm_joints': T.JOINT_SENSOR_DRIVER, 'base': T.BASE_DRIVER,
              'arm_motors': T.ARM_DRIVER, 'weld': T.WELD_DRIVER}
    emu = launch('run', 'wmm_sim', 'board_emulators', '--ros-args',
                 *[a for board in boards for a in ('-p', f'{board}_path:={hil / board}')], name='emulators')
    emu.wait_for(r'board', START_S)
    return emu, {driver: str(hil / board) for board, driver in boards.items()}


def _robot_config(tmp_path, ports: dict, manual: str):
    """robot.yaml with the emulators' ports; the driver ``manual`` waits for the lifecycle services."""
    cfg = yaml.safe_load(robot_graph.config_path().read_text())
    for key, entry in cfg.items():
        prm = entry['ros__parameters']
        name = key.split('/')[-1]
        if 'port' in prm:
            prm['port'] = ports[name]
            prm['autostart'] = name != manual
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_robot_launch_on_emulated_boards_lifecycle_refusal_and_ctrl_c(launch, ros2_exe, tmp_path):
    """The robot graph on the board emulators (ptys): the drivers configure and activate themselves but
    one, which waits unconfigured until ``ros2 lifecycle set`` configures and activates it; a read-only
    parameter is refused; Ctrl-C once everything runs."""
    manual = T.BASE_DRIVER
    emu, ports = _board_emulators(launch, tmp_path)
    robot = launch('launch', 'wmm_drivers', 'robot.launch.py',
                   f'robot_config:={_robot_config(tmp_path, ports, manual)}', name='robot')
    robot.wait_for(r'\[weld_supervisor\]: serving', START_S)
    cli = ['--no-daemon', '--spin-time', '5']
    rc, out = run(ros2_exe, ['lifecycle', 'get', *cli, f'/{manual}'], tmp_path / 'get0.log', CLI_S)
    assert out.startswith('unconfigured'), out
    for transition in ('configure', 'activate'):
        rc, out = run(ros2_exe, ['lifecycle', 'set', *cli, f'/{manual}', transition],
                      tmp_path / f'{transition}.log', CLI_S)
        assert rc == 0 and 'Transitioning successful' in out, (transition, out)
    rc, out = run(ros2_exe, ['lifecycle', 'get', *cli, f'/{manual}'], tmp_path / 'get1.log', CLI_S)
    assert out.startswith('active'), out
    rc, out = run(ros2_exe, ['param', 'set', *cli, f'/{manual}', 'command_timeout_s', '5.0'],
                  tmp_path / 'param.log', CLI_S)
    assert 'Setting parameter failed' in out, out
    rc, out = run(ros2_exe, ['topic', 'echo', *cli, '--once', T.TRACKING_ERROR], tmp_path / 'echo.log', CLI_S)
    assert rc == 0 and 'e2:' in out, out
    ctrl_c(robot)
    assert_all_finished_cleanly(robot, expected=len(robot_graph.robot_specs()))
    ctrl_c(emu)
    assert emu.proc.returncode == 0, emu.tail()


def test_robot_service_stopped_as_systemd_stops_it(launch, ros2_exe, tmp_path):
    """``systemctl stop wmm-robot``: SIGTERM to the unit's main process only (KillMode=mixed), the
    supervisor, which stops the real ``ros2 launch`` of the robot on the board emulators with SIGINT:
    every node finished cleanly, the supervisor exits 0."""
    import signal
    from wmm_sim.process_graph import executable_path
    emu, ports = _board_emulators(launch, tmp_path)
    service = Ros2(str(executable_path('wmm_drivers', 'robot_service')),
                   [f'robot_config:={_robot_config(tmp_path, ports, manual="")}'], tmp_path / 'service.log',
                   env={'ROS_LOG_DIR': str(tmp_path / 'ros_log')})
    try:
        service.wait_for(r'\[weld_supervisor\]: serving', START_S)
        service.wait_for(r'\[base_driver\]: .* on .*: firmware', START_S)
        service.proc.send_signal(signal.SIGTERM)
        assert service.wait(END_S) == 0, service.tail()
        assert_all_finished_cleanly(service, expected=len(robot_graph.robot_specs()))
        assert 'robot_service: stopped' in service.text()
    finally:
        service.kill()
    ctrl_c(emu)


def test_colcon_build_on_the_sourced_ros_and_ros2_pkg_executables(ros2_exe, tmp_path):
    """The robot PC's build: ``colcon build`` of ros2_ws against the sourced ROS 2 Jazzy, then ``ros2 pkg
    executables`` lists every console script of the packages from that install."""
    import os
    import shutil
    import subprocess
    from pathlib import Path
    if os.environ.get('ROS_DISTRO') != 'jazzy' or not Path('/opt/ros/jazzy/setup.bash').is_file():
        pytest.skip('colcon build on a sourced ROS 2 Jazzy (/opt/ros/jazzy) is the robot PC\'s; here the '
                    'workspace is built against the ROS wheels (tests/test_colcon_build.py)')
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([shutil.which('colcon'), '--log-base', str(tmp_path / 'log'), 'build', '--base-paths',
                        str(root / 'ros2_ws' / 'src'), '--build-base', str(tmp_path / 'build'),
                        '--install-base', str(tmp_path / 'install'), '--cmake-args', '-DBUILD_TESTING=OFF'],
                       capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    script = (f'source {tmp_path / "install" / "setup.bash"} && {ros2_exe} pkg executables wmm_control && '
              f'{ros2_exe} pkg executables wmm_drivers && {ros2_exe} pkg executables wmm_sim')
    out = subprocess.run(['bash', '-c', script], capture_output=True, text=True, timeout=120).stdout
    for pkg in ('wmm_control', 'wmm_drivers', 'wmm_sim'):
        declared = re.findall(r"'(\w+) = [\w.]+:\w+'", (root / pkg / 'setup.py').read_text())
        assert declared and all(f'{pkg} {exe}' in out for exe in declared), (pkg, out)
