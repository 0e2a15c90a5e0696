"""scripts/attach.sh (issue 16, item 2): a ROS tool joins a running `make sim` in its private network
namespace and domain; with no sim running it says so."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wmm_sim import attach

ROOT = Path(__file__).resolve().parents[2]
ATTACH = ROOT / 'scripts' / 'attach.sh'

PROBE = r'''
import os, sys, time, rclpy
from wmm_msgs.msg import TrackingError
rclpy.init()
node = rclpy.create_node('attach_probe')
got = []
node.create_subscription(TrackingError, '/wmm/tracking_error', got.append, 10)
end = time.monotonic() + 60
while not got and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.2)
print(f'probe: {len(got)} message(s), domain {os.environ.get("ROS_DOMAIN_ID")}, '
      f'{os.readlink("/proc/self/ns/net")}', flush=True)
sys.exit(0 if got else 1)
'''


def _dead_pid() -> int:
    p = subprocess.Popen(['true'])
    p.wait()
    return p.pid           # reaped: no such process now (pids are not reused this fast)


# ------------------------------------------------------------------------------------- ROS-free
def test_record_of_this_process_is_live(tmp_path):
    attach.write_record(tmp_path, 42)
    rec = attach.find_run(str(tmp_path), tmp_path)
    assert rec['pid'] == os.getpid() and rec['ros_domain_id'] == 42 and rec['netns'] == attach.netns_id()
    lines = attach.shell_exports(rec)
    assert 'export ROS_DOMAIN_ID=42' in lines and f'export WMM_ATTACH_PID={os.getpid()}' in lines


def test_stale_record_says_the_process_is_gone(tmp_path):
    pid = _dead_pid()
    attach.write_record(tmp_path, 7, pid=pid)
    with pytest.raises(attach.NoRunningSim, match=f'not running: its process \\(pid {pid}\\) is gone'):
        attach.find_run(str(tmp_path), tmp_path)


def test_reused_pid_in_another_namespace_is_not_the_run(tmp_path):
    attach.write_record(tmp_path, 7)
    attach.update_record(tmp_path, netns='net:[1]')
    with pytest.raises(attach.NoRunningSim, match='now another process'):
        attach.find_run(str(tmp_path), tmp_path)


def test_default_is_the_most_recent_running_run(tmp_path):
    old, new, ended = tmp_path / 'a', tmp_path / 'b', tmp_path / 'c'
    for d in (old, new, ended):
        d.mkdir()
    attach.write_record(old, 1)
    attach.write_record(new, 2)
    attach.write_record(ended, 3, pid=_dead_pid())
    now = time.time()
    os.utime(old / attach.RECORD, (now - 20, now - 20))
    os.utime(new / attach.RECORD, (now - 10, now - 10))
    (tmp_path / 'latest').symlink_to('c')     # the newest run has ended: the newest running one is b
    assert attach.find_run(None, tmp_path)['ros_domain_id'] == 2


def test_no_run_at_all(tmp_path):
    with pytest.raises(attach.NoRunningSim, match='no make sim is running'):
        attach.find_run(None, tmp_path)


def test_not_a_record(tmp_path):
    (tmp_path / attach.RECORD).write_text('{"pid": "x"}')
    with pytest.raises(attach.NoRunningSim, match='not an attach record'):
        attach.find_run(str(tmp_path), tmp_path)


# ------------------------------------------------------------------------------------- the script
def _attach(*args, runs_dir=None, timeout=120):
    env = dict(os.environ)
    if runs_dir is not None:
        env['WMM_RUNS_DIR'] = str(runs_dir)
    return subprocess.run(['bash', str(ATTACH), *map(str, args)], capture_output=True, text=True, env=env,
                          timeout=timeout)


def test_attach_with_no_sim_running_says_so(tmp_path):
    r = _attach('true', runs_dir=tmp_path)
    assert r.returncode == attach.EXIT_NO_SIM, r
    assert 'attach: no make sim is running' in r.stderr, r.stderr
    run = tmp_path / 'run1'
    run.mkdir()
    attach.write_record(run, 9, pid=_dead_pid())
    r = _attach('--run', run, 'true', runs_dir=tmp_path)
    assert r.returncode == attach.EXIT_NO_SIM, r
    assert f'the make sim of {run} is not running: its process' in r.stderr, r.stderr
    assert _attach(runs_dir=tmp_path).returncode == 2      # no command: usage


@pytest.mark.graph
def test_a_probe_through_attach_receives_the_running_sims_tracking_error(tmp_path):
    """run_sim in its OWN network namespace (localnet.sh, as `make sim` starts it) and on its own domain:
    only a probe that enters that namespace and domain can receive its /wmm/tracking_error.

    In real time (--realtime): the weld then lasts its minute of wall time whatever the machine's speed.
    In lockstep the run ended with its weld (the run ends when the cycle is done; --duration only caps
    it), which at 33x real time was 2 s after the progress line: the probe, started then, got 0
    messages (a fresh-clone make test)."""
    env = {k: v for k, v in os.environ.items() if k not in ('WMM_IN_LOCALNET', 'ROS_DOMAIN_ID')}
    env.update(WMM_SIM_STARTUP_TIMEOUT_S='60', PYTHONUNBUFFERED='1')
    proc = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'localnet.sh'), sys.executable, '-m', 'wmm_sim.run_sim',
                             '--realtime', '--out', str(tmp_path), '--no-plots'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    lines = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:     # the progress line shows the real-time factor once t_0 ran
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if 'RTF' in line:
                break
        out = ''.join(lines)
        assert 'RTF' in out, 'run_sim did not start the weld:\n' + out
        assert 'scripts/attach.sh --run' in out, out           # make sim prints the command
        run = (tmp_path / 'latest').resolve()
        rec = json.loads((run / attach.RECORD).read_text())
        if not rec['private_netns']:
            pytest.skip('network namespaces are not available here (localnet fallback)')
        assert rec['netns'] != attach.netns_id(), 'the sim should run in a namespace of its own'
        r = _attach('--run', run, 'python', '-c', PROBE, runs_dir=tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
        assert f'domain {rec["ros_domain_id"]}, {rec["netns"]}' in r.stdout, r.stdout
        # the default (no --run): the most recent running sim under the runs dir
        r = _attach('python', '-c', 'import os; print(os.readlink("/proc/self/ns/net"))', runs_dir=tmp_path)
        assert r.returncode == 0 and r.stdout.strip() == rec['netns'], r
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    # the run has ended: its record is stale now
    r = _attach('--run', run, 'true', runs_dir=tmp_path)
    assert r.returncode == attach.EXIT_NO_SIM and 'is not running' in r.stderr, r
