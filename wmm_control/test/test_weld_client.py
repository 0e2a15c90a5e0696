"""The operator client ``ros2 run wmm_control weld`` (graph test) against the real weld_supervisor node,
its inputs played by a scripted world in the test process (test_support/wmm_test_support/weld_world.py):

- a full cycle: exit 0, one progress line per phase (stdout is not a TTY), the COMPLETED result;
  with --bar the bar rewritten in place;
- SIGINT / SIGTERM in travel: the goal cancelled (the controlled stop), the CANCELLED result printed,
  exit 1, the supervisor back to idle;
- a goal rejected by a failing check: the check printed (read from /diagnostics), exit 1;
- a second client while one welds: rejected with the reason, exit 1;
- no action server: exit 3 within the timeout;
- --namespace NAME reaches /NAME/wmm/weld of a supervisor started under __ns:=/NAME (and only that one);
- bad usage: one line, exit 2.
"""
import re
import signal

import pytest

pytest.importorskip('rclpy')

from wmm_control import topics  # noqa: E402
from wmm_test_support.graph_probe import DiagnosticsWatch, wait_exit, wait_until  # noqa: E402
from wmm_test_support.weld_world import FAST, World  # noqa: E402

PHASES = ('acquire', 'pre_flow', 'arc_start', 'travel', 'ramp_down', 'crater_fill', 'post_flow')


def _start_supervisor(ros_graph, ros_node, tmp_path, ns=''):
    f = tmp_path / 'schedules.yaml'
    f.write_text(FAST)
    from wmm_control.nodes.specs import weld_supervisor_spec
    # The World publishes only while this test process spins; starting a client process between spins
    # took > 0.5 s under load and the running weld aborted "weld board lost" (a fresh-clone make test).
    # No test here is about stale streams (test_weld_fault_matrix.py is): 2 s.
    spec = weld_supervisor_spec(schedule_file=str(f), extra_parameters={
        'sensor_timeout_s': 2.0, 'command_timeout_s': 2.0, 'weld_state_timeout_s': 2.0})
    ros_graph.start(spec.package, spec.executable, spec.name, params=spec.parameters,
                    remaps={'__ns': ns} if ns else None)
    world = World(ros_node, ns=ns)
    diag = DiagnosticsWatch(ros_node, topics.WELD_SUPERVISOR)
    ros_node.wait_for_subscribers(world.name(topics.TRACKING_ERROR), 1, graph=ros_graph)
    ros_node.wait_for_publishers(world.name(topics.CYCLE), 1, graph=ros_graph)
    wait_until(lambda: world.cycles, 20, ros_node.spin, 'a first /wmm/cycle', on_timeout=ros_graph.report)
    return world, diag


@pytest.fixture
def supervisor(ros_graph, ros_node, tmp_path):
    world, diag = _start_supervisor(ros_graph, ros_node, tmp_path)
    world.board = True
    diag.wait(lambda s: diag.value(s, 'checks') == 'pass', 'every check passing', ros_graph)
    return world, diag


def _client(ros_graph, *args):
    return ros_graph.start('wmm_control', 'weld', extra_args=list(args), label='weld')


def _exit_code(proc, ros_node, ros_graph, timeout=60):
    wait_exit(proc, timeout, ros_node.spin, 'the client to exit')
    return proc.popen.returncode


def _assert_supervisor_alive(ros_graph):
    dead = [p for p in ros_graph.dead() if p.label != 'weld']
    assert not dead, ros_graph.report()


def _in_travel(world, ros_node, ros_graph):
    wait_until(lambda: world.cycles[-1].phase == 'travel' and world.cycles[-1].v_r > 0.003, 30, ros_node.spin,
               'travel at speed', on_timeout=ros_graph.report)


def test_a_full_cycle_exits_0_with_the_progress_lines(supervisor, ros_node, ros_graph):
    world, _ = supervisor
    proc = _client(ros_graph, '--speed', '7.5mm/s', '--length', '0.01', '--schedule', 'fast')
    assert _exit_code(proc, ros_node, ros_graph) == 0, proc.log()
    lines = proc.log().splitlines()
    seen = [ln.split()[0] for ln in lines if ln.split() and ln.split()[0] in PHASES]
    assert [p for i, p in enumerate(seen) if i == 0 or seen[i - 1] != p] == list(PHASES), proc.log()
    travel = [ln for ln in lines if ln.startswith('travel')]
    assert any('arc ON' in ln and 'e2' in ln and '/0.0100 m' in ln for ln in travel), proc.log()
    assert lines[-1].startswith('COMPLETED: '), proc.log()
    # the weld record's verdict, before the result line
    assert any(re.match(r'weld record .*: (PASS|FLAGGED|INCOMPLETE), mean heat input [0-9.]+ kJ/mm', ln)
               for ln in lines[:-1]), proc.log()
    welded = re.search(r'welded ([0-9.]+) m in [0-9.]+ s, e2_rms [0-9.]+ mm', lines[-1])
    assert welded and float(welded.group(1)) == pytest.approx(0.01, abs=0.003), lines[-1]
    assert any(c.enable and 0.0074 < c.v_r <= 0.0075 for c in world.cycles)     # the speed in m/s reached it
    _assert_supervisor_alive(ros_graph)


def test_the_progress_bar(supervisor, ros_node, ros_graph):
    proc = _client(ros_graph, '--speed', '7.5mm/s', '--length', '0.01', '--schedule', 'fast', '--bar')
    assert _exit_code(proc, ros_node, ros_graph) == 0, proc.log()
    log = proc.log()
    bars = [b for b in log.replace('\n', '\r').split('\r') if b.startswith('[')]
    assert any(b.startswith('[') and '%' in b and ' travel ' in b and 'arc ON' in b for b in bars), log
    assert any('] 100% ' in b for b in bars), log
    assert log.splitlines()[-1].startswith('COMPLETED: '), log


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_in_travel_cancels_and_waits_for_the_result(supervisor, ros_node, ros_graph, sig):
    world, diag = supervisor
    proc = _client(ros_graph, '--speed', '0.0075m/s', '--length', '0.5', '--schedule', 'fast')
    _in_travel(world, ros_node, ros_graph)
    n = len(world.cycles)
    proc.signal(sig)
    assert _exit_code(proc, ros_node, ros_graph) == 1, proc.log()
    log = proc.log()
    assert f'{sig.name}: cancelling the weld (controlled stop)' in log, log
    assert log.splitlines()[-1].startswith('CANCELLED: cancelled'), log
    phases = [c.phase for c in world.cycles[n:]]
    assert 'ramp_down' in phases and 'crater_fill' in phases and 'post_flow' in phases, phases
    wait_until(lambda: not world.cycles[-1].enable, 10, ros_node.spin, 'disabled after the cancel')
    assert not world.welds[-1].arc_on and not world.welds[-1].gas_on
    diag.wait(lambda s: s.message.startswith('idle (last weld CANCELLED'), 'the supervisor idle', ros_graph,
              since=0)
    _assert_supervisor_alive(ros_graph)


def test_a_rejected_goal_prints_the_failing_check(ros_graph, ros_node, tmp_path):
    world, diag = _start_supervisor(ros_graph, ros_node, tmp_path)       # no weld board
    diag.wait(lambda s: 'weld board' in (diag.value(s, 'checks') or ''), 'the failing check', ros_graph, since=0)
    proc = _client(ros_graph, '--speed', '7.5mm/s', '--length', '0.01', '--schedule', 'fast')
    assert _exit_code(proc, ros_node, ros_graph) == 1, proc.log()
    last = proc.log().splitlines()[-1]
    assert last.startswith('REJECTED: check failed') and 'weld board ready' in last, proc.log()
    # the same rejection again: the counter tells this one from the last (the reason is printed again)
    proc = _client(ros_graph, '--schedule', 'nope')
    assert _exit_code(proc, ros_node, ros_graph) == 1, proc.log()
    assert "REJECTED: " in proc.log() and "'nope'" in proc.log().splitlines()[-1], proc.log()
    assert not any(c.enable for c in world.cycles)


def test_a_second_client_while_one_welds_is_rejected_with_the_reason(supervisor, ros_node, ros_graph):
    world, _ = supervisor
    first = _client(ros_graph, '--speed', '7.5mm/s', '--length', '0.5', '--schedule', 'fast')
    _in_travel(world, ros_node, ros_graph)
    second = _client(ros_graph, '--schedule', 'fast')
    assert _exit_code(second, ros_node, ros_graph) == 1, second.log()
    last = second.log().splitlines()[-1]
    assert last.startswith('REJECTED: a weld is running') and 'phase travel' in last, second.log()
    assert first.alive() and world.cycles[-1].enable       # the first weld goes on
    first.signal(signal.SIGINT)
    assert _exit_code(first, ros_node, ros_graph) == 1, first.log()
    assert 'CANCELLED' in first.log().splitlines()[-1]


def test_no_action_server_exits_3_within_the_timeout(ros_graph, ros_node):
    proc = _client(ros_graph, '--timeout', '1')
    assert _exit_code(proc, ros_node, ros_graph, timeout=30) == 3, proc.log()
    assert 'no action server /wmm/weld within 1 s' in proc.log(), proc.log()


def test_the_namespace_reaches_that_robots_supervisor(ros_graph, ros_node, tmp_path):
    world, diag = _start_supervisor(ros_graph, ros_node, tmp_path, ns='/robot1')
    world.board = True
    diag.wait(lambda s: diag.value(s, 'checks') == 'pass' and diag.value(s, 'action') == '/robot1/wmm/weld',
              'robot1 ready', ros_graph)
    root = _client(ros_graph, '--timeout', '1', '--schedule', 'fast')           # /wmm/weld: nobody there
    assert _exit_code(root, ros_node, ros_graph, timeout=30) == 3, root.log()
    proc = _client(ros_graph, '--namespace', 'robot1', '--length', '0.005', '--schedule', 'fast')
    assert _exit_code(proc, ros_node, ros_graph) == 0, proc.log()
    assert 'weld: /robot1/wmm/weld' in proc.log() and 'COMPLETED' in proc.log().splitlines()[-1]
    remapped = ros_graph.start('wmm_control', 'weld', extra_args=['--length', '0.005', '--schedule', 'fast'],
                               remaps={'__ns': '/robot1'}, label='weld')
    assert _exit_code(remapped, ros_node, ros_graph) == 0, remapped.log()
    assert len({c.cycle_id for c in world.cycles if c.enable}) == 2


@pytest.mark.parametrize('args, words', [
    (['--speed', '7.5'], 'did you mean 7.5mm/s'), (['--speed', 'fast'], 'not a speed'),
    (['--length', '-1'], '--length'), (['--bogus'], 'unrecognized'),
])
def test_bad_usage_is_one_line_and_exit_2(ros_graph, ros_node, args, words):
    proc = _client(ros_graph, *args)
    assert _exit_code(proc, ros_node, ros_graph, timeout=30) == 2, proc.log()
    lines = [ln for ln in proc.log().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith('weld: error: ') and words in lines[0], proc.log()
