"""`ros2 run wmm_drivers check` against the emulated boards on ptys: ready, and each failure mode
(no port, permission denied, no answer to hello, wrong protocol version, no motor watchdog)."""
import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from wmm_drivers import preflight
from wmm_drivers import protocol as P
from wmm_sim import emulators as E

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def boards(tmp_path):
    """The robot's four interfaces on ptys; yields the --port arguments for them."""
    touch = E.TouchBoardEmulator(str(tmp_path / 'touch')).start()
    arm = E.ArmBoardEmulator(str(tmp_path / 'arm_j'), str(tmp_path / 'arm_m')).start()
    base = E.BaseBoardEmulator(str(tmp_path / 'base')).start()
    yield {'touch': str(tmp_path / 'touch'), 'arm_joints': str(tmp_path / 'arm_j'),
           'arm_motors': str(tmp_path / 'arm_m'), 'base': str(tmp_path / 'base')}
    for emu in (touch, arm, base):
        emu.stop()


def run(ports, *extra):
    argv = [a for k, v in ports.items() for a in ('--port', f'{k}={v}')] + ['--sample-time', '0.3', *extra]
    return preflight.main(argv)


def test_all_boards_pass_exit_0(boards, capsys):
    assert run(boards) == 0
    out = capsys.readouterr().out
    assert out.strip().endswith('check: ready: all 4 boards passed'), out
    for step in preflight.STEPS:
        assert out.count(f'  {step}') == 4, (step, out)
    assert 'FAIL' not in out and 'skip' not in out
    assert f'firmware      ok   1.0.0, protocol {P.PROTOCOL_VERSION}' in out
    assert 'watchdog      ok   200 ms, outputs at zero without commands' in out     # base board
    assert 'none needed (sensor board)' in out


def _board_block(out, name):
    lines = out.splitlines()
    i = next(n for n, ln in enumerate(lines) if ln.startswith(name))
    return '\n'.join(lines[i:i + 1 + len(preflight.STEPS)])


def test_no_port(boards, tmp_path, capsys):
    boards['base'] = str(tmp_path / 'unplugged')
    assert run(boards) == 1
    out = capsys.readouterr().out
    block = _board_block(out, 'base board')
    assert f'port present  FAIL {tmp_path / "unplugged"} does not exist' in block
    assert block.count('skip') == len(preflight.STEPS) - 1
    assert 'the robot cannot run: 1 of 4 boards failed (base board: port present' in out


def test_dangling_symlink_says_unplugged(boards, tmp_path, capsys):
    os.symlink('/dev/pts/nonexistent-wmm', tmp_path / 'gone')
    boards['touch'] = str(tmp_path / 'gone')
    assert run(boards, '--only', 'touch') == 1
    assert 'which is gone: the board was unplugged or lost power' in capsys.readouterr().out


def test_no_answer_to_hello(boards, tmp_path, capsys):
    silent = E.EmulatedPort(str(tmp_path / 'silent'), 115200)      # a tty nobody answers on
    try:
        boards['arm_joints'] = silent.path
        assert run(boards, '--only', 'arm_joints') == 1
    finally:
        silent.close()
    block = _board_block(capsys.readouterr().out, 'arm board (joint sensors)')
    assert 'handshake     FAIL no arm board (joint sensors) answered on' in block
    assert 'board not powered' in block


def test_wrong_board_on_a_port(boards, capsys):
    boards['base'], boards['touch'] = boards['touch'], boards['base']
    assert run(boards, '--only', 'base') == 1
    assert 'is the touch-sensor board, not the base board: check the port parameter' in capsys.readouterr().out


class _OldFirmware(E.BaseBoardEmulator):
    def _send(self, port, msg, fault=None):
        if isinstance(msg, P.Hello):
            msg = dataclasses.replace(msg, protocol_version=P.PROTOCOL_VERSION + 1)
        super()._send(port, msg, fault)


class _NoWatchdog(E.BaseBoardEmulator):
    def _hello_fields(self, kind):
        return super()._hello_fields(kind)[0], 0


@pytest.mark.parametrize('cls, step, text', [
    (_OldFirmware, 'firmware', f'speaks protocol version {P.PROTOCOL_VERSION + 1}, this driver needs '
                               f'{P.PROTOCOL_VERSION}: update its firmware'),
    (_NoWatchdog, 'watchdog', 'reports no motor watchdog (watchdog_ms 0)'),
])
def test_wrong_protocol_and_missing_watchdog(boards, tmp_path, capsys, cls, step, text):
    emu = cls(str(tmp_path / 'odd_base')).start()
    try:
        boards['base'] = emu.path
        assert run(boards) == 1
    finally:
        emu.stop()
    out = capsys.readouterr().out
    block = _board_block(out, 'base board')
    assert f'{step:<13} FAIL' in block and text in block, block
    assert 'handshake     ok' in block
    assert 'the robot cannot run: 1 of 4 boards failed' in out


def _unprivileged():
    """argv prefix that runs a command as a user who may not open root's ptys, or None.

    The user keeps CAP_DAC_READ_SEARCH (read and search only, never write): this interpreter may be one
    that `nobody` cannot load (a pyenv build under /root, whose libpython its runpath names), and the
    check needs write access to the port, which the capability never grants."""
    if os.getuid() != 0:
        return []
    setpriv = shutil.which('setpriv')
    if not setpriv:
        return None
    argv = [setpriv, '--reuid=65534', '--regid=65534', '--clear-groups',
            '--inh-caps=+dac_read_search', '--ambient-caps=+dac_read_search']
    return argv if subprocess.run(argv + ['true'], capture_output=True).returncode == 0 else None


@pytest.mark.parametrize('mode', [0o600, 0o660])
def test_permission_denied_names_the_rule_or_the_group(boards, mode):
    """The device itself (a pty: what the udev symlink points to) is not ours: the check says whether
    the rule's mode is missing (no group read/write) or the user is not in the device's group."""
    prefix = _unprivileged()
    if prefix is None:
        pytest.skip('running as root without a setpriv that keeps ambient capabilities: no way to be denied a pty')
    if prefix == [] and mode == 0o660:
        pytest.skip('not root: a pty of ours with group access stays ours (our own group)')
    target = os.path.realpath(boards['base'])
    os.chmod(target, mode)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), PYTHONDONTWRITEBYTECODE='1')
    proc = subprocess.run(prefix + [sys.executable, '-m', 'wmm_drivers.preflight', '--only', 'base',
                                    '--port', f'base={target}', '--sample-time', '0.3'],
                          capture_output=True, text=True, env=env, cwd='/', timeout=60)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert 'permissions   FAIL permission denied:' in proc.stdout, out
    assert f'{target} is ' in proc.stdout, out
    if mode == 0o600:
        assert 'no group read/write: the WMM udev rule (GROUP="dialout", MODE="0660") is not applied' in out
    else:
        import grp
        import pwd
        group = grp.getgrgid(os.stat(target).st_gid).gr_name
        user = pwd.getpwuid(65534).pw_name
        assert f'user {user} is not in the group {group}: sudo usermod -aG {group} {user}' in out, out


def test_bad_arguments_exit_2(boards):
    with pytest.raises(SystemExit) as exc:
        preflight.main(['--port', 'wheel=/dev/null'])
    assert exc.value.code == 2
