"""Start on boot: the generated systemd unit (install_service) and what it runs (robot_service, the
supervised launch). systemd itself cannot run in this container: the unit is checked with
`systemd-analyze verify` where available, and its command is run as systemd would run it, with a
stand-in `ros2` that behaves like `ros2 launch` (prints, waits for SIGINT)."""
import os
import queue
import re
import shlex
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from wmm_drivers import service, supervise

ROOT = Path(__file__).resolve().parents[2]
WS_SETUP = Path(os.environ.get('WMM_WS_INSTALL', ROOT / 'ros2_ws' / 'install')) / 'setup.bash'


def _robot_user():
    """A real user that is not systemd's 'special' nobody (which systemd-analyze rightly flags)."""
    import pwd
    for name in ('daemon', pwd.getpwuid(os.getuid()).pw_name):
        try:
            pwd.getpwnam(name)
            return name
        except KeyError:
            continue
    return 'root'


ROBOT_USER = _robot_user()

FAKE_LAUNCH = r'''
import signal, sys, os
mode = os.environ.get('FAKE_MODE', 'run')
def on(sig, frame):
    print(f'fake launch: got {signal.Signals(sig).name}', flush=True)
    if mode == 'stubborn' and sig == signal.SIGINT:
        return
    sys.exit(0)
signal.signal(signal.SIGINT, on)
signal.signal(signal.SIGTERM, on)
print('fake launch: argv ' + ' '.join(sys.argv[1:]), flush=True)
print('fake launch: ROS sourced=' + os.environ.get('WMM_TEST_ROS_SOURCED', 'no')
      + ' PYTHONUNBUFFERED=' + os.environ.get('PYTHONUNBUFFERED', '-'), flush=True)
if mode == 'die':
    print("[ERROR] [base_driver-3]: process has died [pid 4242, exit code 1, cmd 'base_driver']", flush=True)
print('fake launch: ready', flush=True)
while True:
    signal.pause()
'''


def parse_unit(text):
    """{section: [(key, value), ...]} of a unit file (systemd.syntax(7): no continuation lines here)."""
    out, section = {}, None
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line[0] in '#;':
            continue
        if line.startswith('['):
            assert line.endswith(']'), n
            section = line[1:-1]
            out.setdefault(section, [])
            continue
        assert section and '=' in line, f'line {n}: {line!r}'
        k, v = line.split('=', 1)
        assert re.fullmatch(r'[A-Za-z][A-Za-z0-9]*', k), f'line {n}: bad key {k!r}'
        out[section].append((k, v))
    return out


def systemd_words(value):
    """ExecStart= value split as systemd does (double quotes with backslash escapes; $$ -> $, %% -> %)."""
    words = shlex.split(value, posix=True)
    return [w.replace('$$', '$').replace('%%', '%') for w in words]


@pytest.fixture
def unit(tmp_path):
    ros_setup = tmp_path / 'ros' / 'setup.bash'
    ros_setup.parent.mkdir()
    ros_setup.write_text('export WMM_TEST_ROS_SOURCED=yes\n')
    cfg = ROOT / 'wmm_drivers' / 'config' / 'robot.yaml'
    assert WS_SETUP.is_file(), 'run make setup'
    rc = service.main(['--prefix', str(tmp_path / 'root'), '--user', ROBOT_USER, '--ros-setup', str(ros_setup),
                       '--workspace-setup', str(WS_SETUP), '--robot-config', str(cfg),
                       '--env', 'ROS_DOMAIN_ID=17'])
    assert rc == 0
    path = tmp_path / 'root' / 'etc' / 'systemd' / 'system' / 'wmm-robot.service'
    return path


def test_unit_restarts_with_back_off_stops_with_sigint_logs_to_journal(unit):
    u = parse_unit(unit.read_text())
    assert set(u) == {'Unit', 'Service', 'Install'}
    svc = dict(u['Service'])
    assert svc['Restart'] == 'on-failure'
    assert int(svc['RestartSec']) >= 1 and int(svc['RestartMaxDelaySec']) > int(svc['RestartSec'])
    assert int(svc['RestartSteps']) >= 1
    unit_keys = dict(u['Unit'])
    assert int(unit_keys['StartLimitBurst']) >= 3 and int(unit_keys['StartLimitIntervalSec']) > 0
    assert svc['KillSignal'] == 'SIGINT' and svc['KillMode'] == 'mixed'
    assert int(svc['TimeoutStopSec']) > service.SUPERVISOR_STOP_TIMEOUT_S + 5     # supervisor escalates first
    assert svc['StandardOutput'] == svc['StandardError'] == 'journal'
    assert svc['User'] == ROBOT_USER and svc['SupplementaryGroups'] == 'dialout'
    env = [systemd_words(v)[0] for k, v in u['Service'] if k == 'Environment']
    assert 'ROS_DOMAIN_ID=17' in env and 'PYTHONUNBUFFERED=1' in env
    assert dict(u['Install'])['WantedBy'] == 'multi-user.target'
    argv = systemd_words(svc['ExecStart'])
    assert argv[:2] == ['/bin/bash', '-c']
    assert subprocess.run(['bash', '-n', '-c', argv[2]]).returncode == 0
    assert f'source {WS_SETUP}' in argv[2]
    assert 'lib/wmm_drivers/robot_service --stop-timeout=15 profile:=production robot_config:=' in argv[2]


def test_systemd_analyze_verify(unit):
    tool = shutil.which('systemd-analyze')
    if not tool:
        pytest.skip('systemd-analyze is not installed (apt-get install systemd); the unit was parse-checked above')
    version = int(re.search(r'systemd (\d+)', subprocess.run([tool, '--version'], capture_output=True,
                                                              text=True).stdout).group(1))
    proc = subprocess.run([tool, 'verify', str(unit)], capture_output=True, text=True, timeout=120)
    complaints = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    if version < 254:      # RestartSteps / RestartMaxDelaySec came with systemd 254 (Ubuntu 24.04: 255)
        complaints = [ln for ln in complaints
                      if not re.search(r"Unknown key '(RestartSteps|RestartMaxDelaySec)'", ln)]
    assert proc.returncode == 0 and not complaints, '\n'.join(complaints)
    # and it does flag a broken unit (this test can fail)
    broken = unit.with_name('wmm-broken.service')
    broken.write_text(unit.read_text().replace('Restart=on-failure', 'Restart=on-falure'))
    proc = subprocess.run([tool, 'verify', str(broken)], capture_output=True, text=True, timeout=120)
    assert 'restart' in (proc.stdout + proc.stderr).lower()


def test_install_service_dry_run_and_uninstall(tmp_path, capsys, unit):
    assert service.main(['--dry-run', '--user', 'nobody', '--ros-setup', str(unit), '--workspace-setup',
                         str(WS_SETUP)]) == 0
    out = capsys.readouterr().out
    assert 'would write /etc/systemd/system/wmm-robot.service' in out
    assert 'would run: ' in out and 'systemctl daemon-reload' in out and 'systemctl enable wmm-robot.service' in out
    assert service.main(['--prefix', str(unit.parents[3]), '--uninstall']) == 0
    out = capsys.readouterr().out
    assert not unit.exists() and 'systemctl disable --now wmm-robot.service' in out
    if os.getuid() == 0 and not os.environ.get('SUDO_USER'):
        with pytest.raises(SystemExit):       # never as root unless asked by name
            service.main(['--dry-run', '--ros-setup', str(unit), '--workspace-setup', str(WS_SETUP)])


class Proc:
    """A process with its merged output read line by line in a thread."""

    def __init__(self, argv, env=None):
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        self.lines, self.q = [], queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stdout:
            self.q.put(line.rstrip('\n'))
        self.q.put(None)

    def wait_line(self, text, timeout=30):
        while True:
            line = self.q.get(timeout=timeout)
            if line is None:
                raise AssertionError(f'ended without {text!r}:\n' + '\n'.join(self.lines))
            self.lines.append(line)
            if text in line:
                return line

    def finish(self, timeout=60):
        rc = self.p.wait(timeout)
        while True:
            line = self.q.get(timeout=timeout)
            if line is None:
                return rc
            self.lines.append(line)


def _fake_ros2(tmp_path):
    """A `ros2` on PATH that acts as `ros2 launch`."""
    bindir = tmp_path / 'bin'
    bindir.mkdir()
    (tmp_path / 'fake_launch.py').write_text(FAKE_LAUNCH)
    ros2 = bindir / 'ros2'
    ros2.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} {tmp_path / "fake_launch.py"} "$@"\n')
    ros2.chmod(0o755)
    return bindir


def test_the_units_command_runs_the_supervised_launch_and_stops_it_with_sigint(unit, tmp_path):
    """ExecStart as systemd runs it (its Environment=, KillMode=mixed: the signal goes to the main
    process only): the ROS setup is sourced, the launch gets the robot's arguments, SIGINT reaches it."""
    u = parse_unit(unit.read_text())
    env = dict(os.environ, PATH=f'{_fake_ros2(tmp_path)}:{os.environ["PATH"]}')
    env.update(systemd_words(v)[0].split('=', 1) for k, v in u['Service'] if k == 'Environment')
    proc = Proc(systemd_words(dict(u['Service'])['ExecStart']), env=env)
    argv_line = proc.wait_line('fake launch: argv')
    assert argv_line.endswith('launch wmm_drivers robot.launch.py profile:=production robot_config:='
                              + str(ROOT / 'wmm_drivers' / 'config' / 'robot.yaml'))
    assert proc.wait_line('ROS sourced=').endswith('ROS sourced=yes PYTHONUNBUFFERED=1')
    proc.wait_line('fake launch: ready')
    proc.p.send_signal(signal.SIGINT)
    assert proc.finish() == 0, '\n'.join(proc.lines)
    assert 'fake launch: got SIGINT' in proc.lines
    assert 'robot_service: stopped' in proc.lines


def _supervisor(tmp_path, mode, *extra):
    from wmm_sim.process_graph import executable_path
    (tmp_path / 'fake_launch.py').write_text(FAKE_LAUNCH)
    launch = f'{shlex.quote(sys.executable)} {tmp_path / "fake_launch.py"}'
    return Proc([str(executable_path('wmm_drivers', 'robot_service')), '--launch-cmd', launch, *extra,
                 'profile:=production'], env=dict(os.environ, FAKE_MODE=mode))


def test_a_dead_node_stops_the_graph_and_fails_the_service(tmp_path):
    proc = _supervisor(tmp_path, 'die')
    assert proc.finish() == 1, '\n'.join(proc.lines)
    assert 'robot_service: base_driver-3 ended: stopping the robot graph; exit 1 so that systemd restarts it' \
        in proc.lines
    assert 'fake launch: got SIGINT' in proc.lines          # the graph was stopped, not left half alive


def test_sigterm_is_forwarded_as_sigint_and_escalates(tmp_path):
    proc = _supervisor(tmp_path, 'run')
    proc.wait_line('fake launch: ready')
    proc.p.send_signal(signal.SIGTERM)
    assert proc.finish() == 0, '\n'.join(proc.lines)
    assert 'fake launch: got SIGINT' in proc.lines and 'robot_service: stopped' in proc.lines
    # a launch that ignores SIGINT gets SIGTERM after --stop-timeout
    proc = _supervisor(tmp_path, 'stubborn', '--stop-timeout', '0.5')
    proc.wait_line('fake launch: ready')
    proc.p.send_signal(signal.SIGINT)
    assert proc.finish() == 0, '\n'.join(proc.lines)
    assert proc.lines.index('fake launch: got SIGINT') < proc.lines.index('fake launch: got SIGTERM')


def test_process_end_pattern_matches_launchs_wording():
    for line, name in (("[ERROR] [arm_driver-4]: process has died [pid 7, exit code -11, cmd '...'].", 'arm_driver-4'),
                       ('[INFO] [manipulator_controller-5]: process has finished cleanly [pid 9]', 'manipulator_controller-5')):
        assert supervise.PROCESS_END.search(line).group(1) == name
    assert not supervise.PROCESS_END.search('[INFO] [launch]: All log files can be found below /x')
