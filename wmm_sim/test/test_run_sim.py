"""make sim's command line (one sentence + valid values, exit 2), run directories and the --sweep."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest

from wmm_sim import run_sim


@pytest.mark.parametrize('argv, words', [
    (['--sensors', 'perfect'], ['--sensors', "'perfect'", 'ideal, quantised, delayed']),
    (['--profile', 'fast'], ['--profile', 'paper, production']),
    (['--ic', 'table3'], ['--ic', 'table2, text']),
    (['--seam', 'zigzag'], ['--seam', 'straight_arc_1m']),
    (['--disturbance', 'wind'], ['--disturbance', 'none', 'sinusoid']),
    (['--rate', '20'], ['--rate', '50', '1000']),
    (['--rate', 'fast'], ['--rate', "invalid float value: 'fast'"]),
    (['--duration', '-1'], ['--duration', '0.1']),
    (['--duration'], ['--duration needs a value']),
    (['--velocity', '3'], ['unknown option --velocity 3', '--duration', '--sweep', '--cycle']),
    (['--cycle', 'tig'], ['--cycle', "'tig'", 'weld, none']),
    (['--speed', '3'], ['--speed', 'above the largest travel speed']),
    (['--sweep', '--realtime'], ['--sweep', '--realtime']),
])
def test_bad_option_is_one_sentence_with_the_valid_values(argv, words):
    with pytest.raises(run_sim.UsageError) as exc:
        run_sim.parse_args(argv)
    text = str(exc.value)
    assert '\n' not in text
    for w in words:
        assert w in text, text


def test_defaults_are_the_documented_ones():
    a = run_sim.parse_args([])
    assert (a.profile, a.ic, a.rate, a.sensors, a.realtime, a.hil, a.sweep) == \
        ('production', 'table2', 100.0, 'quantised', False, False, False)
    # no --duration: the run lasts what the goal needs
    assert not a.duration_given and a.duration == a.plan['duration_s'] == a.scenario.duration_s
    # the main job welds through the action: one goal of 0.35 m (about a minute of simulated time)
    assert (a.cycle, a.length, a.schedule, a.speed) == ('weld', 0.35, '', 0.0)
    assert a.plots and not run_sim.parse_args(['--no-plots']).plots
    assert a.scenario.control_rate_hz == 100.0 and a.scenario.disturbance == 'none'


def test_cli_exit_code_2_and_the_sentence_on_stderr(tmp_path):
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, '-m', 'wmm_sim.run_sim', '--sensors', 'perfect', '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert err.count('\n') == 0 and 'ideal, quantised, delayed' in err, err
    assert not any(tmp_path.iterdir()), 'a bad option must not create a run directory'


def test_run_dir_and_latest_symlink(tmp_path):
    from datetime import datetime
    now = datetime(2026, 1, 2, 3, 4, 5)
    a = run_sim.make_run_dir(str(tmp_path), now)
    b = run_sim.make_run_dir(str(tmp_path), now)
    assert a.name == '20260102-030405' and b.name == '20260102-030405-2'
    assert (tmp_path / 'latest').resolve() == b.resolve()


def test_sweep_welds_every_case_over_the_pool_and_writes_one_summary(tmp_path, capsys):
    """--sweep --quick: the weld cycle for every case of QUICK_AXES (speeds x disturbances) in a process
    pool, each measured against its own goal; sweep.md has one summary table (per row: counts, the worst
    case) and a line per case; sweep.json every case's verdict; exit 0 when every case is ok."""
    from wmm_sim import sweep as S
    code = run_sim.main(['--sweep', '--quick', '--length', '0.03', '--jobs', '2', '--out', str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    run = (tmp_path / 'latest').resolve()
    data = json.loads((run / 'sweep.json').read_text())
    names = [c['name'] for c in data['cases']]
    assert names == [c.name for c in S.make_cases(S.QUICK_AXES)] and len(names) == 4
    assert all(c['code'] == 0 and c['outcome'] == 'COMPLETED' for c in data['cases'])
    fast = next(c for c in data['cases'] if c['case']['speed_mm_s'] == 10.0)
    speed = next(r for r in fast['rows'] if r['key'] == 'speed_production')
    assert speed['paper'] == '9.5..10.5 mm/s' and speed['result'] == 'PASS'     # its own goal's speed
    md = (run / 'sweep.md').read_text()
    assert "| torch speed p5..p95 within the goal's +- the schedule's tolerance | production |" in md
    assert md.count('\n| straight_arc_1m ') == 4 and 'Verdict: exit 0' in md
    by = {s['key']: s for s in data['summary']}
    assert by['cycle_weld_outcome']['PASS'] == 4
    assert by['e5_production']['n/a'] == 4            # 0.03 m welds: E_mb cannot have converged
    assert out.strip().splitlines()[-1].startswith('run_sweep: 4 welds, wall ')


def test_sweep_names_the_failing_cases_and_exits_with_the_worst_verdict(tmp_path):
    """A case cut by its duration and one whose target is missed: the summary names them under their rows,
    and the sweep's exit status is the worst case's (cut over target missed over ok)."""
    from wmm_sim import sweep as S
    ok = S.make_cases(dict(S.QUICK_AXES, speed_mm_s=(7.5,), disturbance=('none',)), length_m=0.03)[0]
    cut = S.Case(**dict(ok.__dict__, duration_s=4.0))
    results = S.run_cases([ok, cut], jobs=2)
    assert [r['code'] for r in results] == [run_sim.EXIT_OK, run_sim.EXIT_CUT]
    assert results[1]['status'].startswith('cut by its duration 4 s in phase ')
    missed = dict(results[0], name='a missed target', code=run_sim.EXIT_TARGET_MISSED,
                  rows=[dict(r, result='FAIL') if r['key'] == 'posture_production' else r for r in results[0]['rows']])
    assert S.sweep_code([results[0], missed]) == run_sim.EXIT_TARGET_MISSED
    assert S.sweep_code([results[0], missed, results[1]]) == run_sim.EXIT_CUT
    by = {s['key']: s for s in S.summarise([results[0], missed, results[1]])}
    assert by['posture_production']['failing'] == ['a missed target']
    assert by['posture_production']['worst'][1] == 'a missed target'    # a FAIL is the worst case
    assert cut.name in by['cycle_weld_outcome']['failing']
    md = S.summary_markdown([results[0], missed, results[1]], 't', 1.0, 'here')
    assert 'Verdict: exit 5 (cut)' in md and '| a missed target | 3 |' in md


def test_interrupted_sweep_keeps_the_welds_done_and_exits_0(tmp_path, capsys, monkeypatch):
    from wmm_sim import sweep as S
    real = S.run_cases

    def interrupt_after_two(cases, **kw):
        shown = kw['on_result']

        def on_result(r, n, total):
            shown(r, n, total)
            if n == 2:
                raise KeyboardInterrupt
        return real(cases, **dict(kw, on_result=on_result))
    monkeypatch.setattr(S, 'run_cases', interrupt_after_two)
    code = run_sim.main(['--sweep', '--quick', '--length', '0.03', '--jobs', '1', '--out', str(tmp_path)])
    assert code == 0
    run = (tmp_path / 'latest').resolve()
    assert len(json.loads((run / 'sweep.json').read_text())['cases']) == 2
    assert (run / 'sweep.md').read_text().count('\n| straight_arc_1m ') == 2
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith('run_sweep: interrupted after 2 of 4 welds: written ') and 'sweep.json' in last, last


def test_cluster_sends_the_same_cases_and_gives_the_same_summary(tmp_path):
    """--cluster ADDRESS: the cases go to a Dask distributed scheduler (a local cluster of worker
    processes on 127.0.0.1 here) and the summary is the process pool's, case for case."""
    import distributed      # requirements/sweep.txt: make test installs it
    from wmm_sim import sweep as S
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host='127.0.0.1',
                                  dashboard_address=None) as cluster:
        assert run_sim.main(['--sweep', '--quick', '--length', '0.03', '--cluster', cluster.scheduler_address,
                             '--out', str(tmp_path / 'cluster')]) == 0
    assert run_sim.main(['--sweep', '--quick', '--length', '0.03', '--jobs', '2', '--out', str(tmp_path / 'pool')]) == 0
    on = {k: json.loads(((tmp_path / k / 'latest').resolve() / 'sweep.json').read_text()) for k in ('cluster', 'pool')}
    assert 'Dask scheduler tcp://127.0.0.1:' in on['cluster']['where']
    strip = lambda cases: [{k: v for k, v in c.items() if k != 'wall_s'} for c in cases]
    assert strip(on['cluster']['cases']) == strip(on['pool']['cases'])
    assert on['cluster']['summary'] == on['pool']['summary']
    table = lambda k: [l for l in ((tmp_path / k / 'latest').resolve() / 'sweep.md').read_text().splitlines()
                       if l.startswith('| ') and 'wall' not in l and not l.startswith('| straight_arc_1m')]
    assert table('cluster') == table('pool')


def test_cluster_without_a_scheduler_is_one_sentence(tmp_path, capsys):
    code = run_sim.main(['--sweep', '--quick', '--length', '0.03', '--cluster', 'tcp://127.0.0.1:9',
                         '--out', str(tmp_path)])
    assert code == run_sim.EXIT_USAGE
    assert 'no Dask scheduler answered' in capsys.readouterr().out


def _children(pid: int):
    """(pid, argv) of the direct children of ``pid`` (the node processes run_sim started)."""
    from pathlib import Path
    out = []
    for p in Path('/proc').iterdir():
        if not p.name.isdigit():
            continue
        try:
            ppid = int((p / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            if ppid == pid:
                out.append((int(p.name), (p / 'cmdline').read_bytes().split(b'\0')))
        except (OSError, IndexError, ValueError):
            continue
    return out


def _start_long_run(tmp_path, processes: bool = True):
    import time
    env = dict(os.environ, WMM_SIM_STARTUP_TIMEOUT_S='60', PYTHONUNBUFFERED='1')
    extra = ['--processes'] if processes else []      # default of make sim: composed in one process
    # to the seam's end (1 m, ~140 s of sim), not the default 0.35 m that a fast machine could finish
    # between the progress line and the signal (~1.5 s at make sim's 36x)
    proc = subprocess.Popen([sys.executable, '-m', 'wmm_sim.run_sim', '--duration', '600', '--length', '0',
                             '--out', str(tmp_path), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    lines = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:      # the progress line shows the real-time factor once t_0 ran
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        # the weld is running: sim time has moved (the default run holds at t_1 until its goal executes)
        m = re.search(r't = +([0-9.]+) /', line)
        if 'RTF' in line and m and float(m.group(1)) >= 0.5:
            return proc, lines
    proc.kill()
    raise AssertionError('run_sim did not start the weld:\n' + ''.join(lines))


@pytest.mark.graph
@pytest.mark.parametrize('processes', [True, False], ids=['processes', 'composed'])
def test_interrupt_shuts_the_graph_down(tmp_path, processes):
    import signal
    proc, _ = _start_long_run(tmp_path, processes)
    kids = [pid for pid, _ in _children(proc.pid)]
    # sim, both controllers, recorder, weld supervisor: one process each, or the one composed process
    assert (len(kids) >= 5) if processes else (len(kids) == 1), kids
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out          # a requested, clean shutdown (issue 16)
    last = out.strip().splitlines()[-1]
    assert last.startswith('run_sim: interrupted (NOT completed) at sim t = ') and 'results in' in last, out
    assert all(w in last for w in ('bag', 'series.npz', 'metrics.json', 'plots', 'logs')), last   # what was written
    alive = [pid for pid in kids if os.path.exists(f'/proc/{pid}') and
             open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()[0] != 'Z']
    assert not alive, f'node processes left running: {alive}'
    # what was simulated until the interrupt is still reported
    run = (tmp_path / 'latest').resolve()
    assert (run / 'bag').is_dir() and (run / 'logs').is_dir()
    metrics = json.loads((run / 'metrics.json').read_text())
    assert metrics['completed'] is False and 0 < metrics['sim_time_s'] < 600
    assert 'NOT completed' in out


@pytest.mark.graph
def test_a_dying_controller_breaks_the_run_with_exit_1(tmp_path):
    import signal
    proc, _ = _start_long_run(tmp_path)
    victim = [pid for pid, argv in _children(proc.pid) if any(a.endswith(b'/platform_controller') for a in argv[:2])]
    assert victim, _children(proc.pid)
    os.kill(victim[0], signal.SIGKILL)
    out, _ = proc.communicate(timeout=90)
    assert proc.returncode == 1, out
    assert 'died' in out and 'platform_controller' in out


def test_unwritable_output_dir_is_one_sentence(tmp_path, capsys):
    blocker = tmp_path / 'file'
    blocker.write_text('not a directory')
    assert run_sim.main(['--duration', '1', '--out', str(blocker / 'runs')]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('make sim: cannot create the output directory') and '\n' not in err


def test_the_run_lasts_what_its_goal_needs():
    """Without --duration the sim's duration is the goal's: the cycle's phases (open-ended ones at their
    timeouts), length / speed with the ramps, a margin; --duration caps it; --cycle none: 60 s."""
    from wmm_control.weld_schedule import SCHEDULES
    s = SCHEDULES['default']
    a = run_sim.parse_args([])
    travel = 0.35 / 0.0075 + 0.0075 / (2 * s.acceleration)
    need = (s.checks_timeout_s + s.acquire_timeout_s + s.pre_flow_s + s.arc_establish_timeout_s + travel
            + 0.0075 / s.deceleration + s.stop_timeout_s + s.crater_fill_s + s.post_flow_s)
    assert a.duration == pytest.approx(need + max(5.0, 0.1 * need))
    slow = run_sim.parse_args(['--speed', '5mm/s'])
    assert slow.goal['speed_mm_s'] == pytest.approx(5.0)
    assert slow.plan['travel'] == pytest.approx(0.35 / 0.005 + 0.005 / (2 * s.acceleration))
    assert slow.duration > 0.35 / 0.005 + s.acquire_timeout_s      # the 5 mm/s weld fits
    to_end = run_sim.parse_args(['--seam', 's_curve', '--length', '0'])
    from wmm_sim.seams import make_seam
    seam = make_seam('s_curve')
    assert to_end.goal['travel_m'] == pytest.approx(seam.length - seam.s_start)
    assert to_end.duration > (seam.length - seam.s_start) / 0.0075
    thin = run_sim.parse_args(['--schedule', 'thin_sheet'])
    assert thin.plan['post_flow'] == SCHEDULES['thin_sheet'].post_flow_s
    capped = run_sim.parse_args(['--duration', '20'])
    assert capped.duration_given and capped.duration == 20.0 == capped.scenario.duration_s
    assert run_sim.parse_args(['--cycle', 'none']).duration == 60.0
    for argv, words in ((['--speed', '30mm/s'], 'above the schedule'), (['--schedule', 'nope'], 'thin_sheet'),
                        (['--speed', '0.05mm/s', '--length', '0'], 'more than the 3600 s')):
        with pytest.raises(run_sim.UsageError, match=words):
            run_sim.parse_args(argv)


def test_the_exit_status_is_the_verdict():
    """0 completed and every applicable row passed; 3 a row FAILed (named); 4 ABORTED/CANCELLED; 5 cut by
    the duration; an n/a row never fails."""
    ok = {'claim': 'a', 'pass': True, 'result': 'PASS'}
    na = {'claim': 'b', 'pass': None, 'result': 'n/a', 'why': 'too short'}
    bad = {'claim': 'torch speed', 'pass': False, 'result': 'FAIL'}
    done = {'outcome': 'COMPLETED', 'reason': 'completed: length 0.35 m reached'}
    assert run_sim.verdict(True, [ok, na], done, False) == (run_sim.EXIT_OK, 'completed')
    assert run_sim.verdict(True, [ok, na], None, False)[0] == run_sim.EXIT_OK        # --cycle none
    code, text = run_sim.verdict(True, [ok, bad, na], done, False)
    assert code == run_sim.EXIT_TARGET_MISSED == 3 and 'torch speed' in text and 'b' not in text.split(': ', 1)[1]
    code, text = run_sim.verdict(True, [ok], {'outcome': 'ABORTED', 'reason': 'arc lost'}, False)
    assert code == run_sim.EXIT_WELD_FAILED == 4 and 'ABORTED: arc lost' in text
    assert run_sim.verdict(True, [ok], {'outcome': 'CANCELLED', 'reason': 'x'}, False)[0] == 4
    assert run_sim.verdict(True, [ok], {'outcome': None, 'reason': None}, True)[0] == run_sim.EXIT_CUT == 5
    assert len({run_sim.EXIT_OK, run_sim.EXIT_BROKEN, run_sim.EXIT_USAGE, run_sim.EXIT_TARGET_MISSED,
                run_sim.EXIT_WELD_FAILED, run_sim.EXIT_CUT}) == 6


def test_cluster_without_the_optional_packages_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, 'distributed', None)       # import distributed -> ImportError
    code = run_sim.main(['--sweep', '--quick', '--cluster', 'tcp://127.0.0.1:8786', '--out', str(tmp_path)])
    assert code == run_sim.EXIT_USAGE
    assert 'pip install -r requirements/sweep.txt' in capsys.readouterr().out


def test_the_sweep_is_ros_free():
    """scripts/sim.sh runs --sweep outside the private network namespace (so --cluster reaches its
    scheduler): nothing of it may bring in rclpy, hence DDS."""
    code = ('import sys\nfrom wmm_sim import run_sim, sweep, weld_loop\n'
            'from wmm_sim.sweep import run_case, make_cases, QUICK_AXES\nfrom dataclasses import asdict\n'
            'r = run_case(asdict(make_cases(QUICK_AXES, length_m=0.01, duration_s=0.5)[0]))\n'
            'assert r["code"] == run_sim.EXIT_CUT, r\nassert "rclpy" not in sys.modules\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
