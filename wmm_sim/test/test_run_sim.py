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
    assert (a.profile, a.ic, a.rate, a.sensors, a.duration, a.realtime, a.hil, a.sweep) == \
        ('production', 'table2', 100.0, 'quantised', 60.0, False, False, False)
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


def test_sweep_writes_one_row_per_combination(tmp_path, capsys):
    code = run_sim.main(['--sweep', '--duration', '0.3', '--out', str(tmp_path)])
    assert code == 0
    run = (tmp_path / 'latest').resolve()
    results = json.loads((run / 'sweep.json').read_text())
    combos = {(r['profile'], r['rate_hz'], r['sensors']) for r in results}
    assert combos == {(p, r, s) for p in run_sim.SWEEP_PROFILES for r in run_sim.SWEEP_RATES
                      for s in run_sim.SWEEP_SENSORS}
    md = (run / 'sweep.md').read_text()
    assert md.count('\n| paper |') == 12 and md.count('\n| production |') == 12
    assert 'in-process' in capsys.readouterr().out


def test_interrupted_sweep_keeps_the_runs_done_and_exits_0(tmp_path, capsys, monkeypatch):
    from wmm_sim import closed_loop
    real, calls = closed_loop.run_with_metrics, []

    def run_then_interrupt(sc):
        calls.append(sc)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(sc)
    monkeypatch.setattr(closed_loop, 'run_with_metrics', run_then_interrupt)
    code = run_sim.main(['--sweep', '--duration', '0.3', '--out', str(tmp_path)])
    assert code == 0
    run = (tmp_path / 'latest').resolve()
    assert len(json.loads((run / 'sweep.json').read_text())) == 2
    assert (run / 'sweep.md').read_text().count('\n| paper |') == 2
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith('run_sweep: interrupted after 2 of 24 runs: written ') and 'sweep.json' in last, last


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
