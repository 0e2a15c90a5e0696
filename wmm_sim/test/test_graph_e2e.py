"""The whole sim graph (sim, both controllers, recorder) in lockstep, as make sim runs it.

- graph.py's graph is consistent with the topic contract (every topic has its publisher), in every
  mode; sim.launch.py compiles and builds the same graph;
- a 12 s weld with the installed executables: converges, no process dies, every contract topic the
  sim graph carries is there with its type, metrics.json has every key;
- ``make sim``'s CLI on the same scenario completes (exit 0) with the run directory, and gives the
  same metrics as the first run (lockstep is deterministic).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wmm_control import topics
from wmm_sim import graph as G

DURATION = 12.0
LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'sim.launch.py'
RUN_KEYS = {'wall_time_s', 'real_time_factor'}


# ---------------------------------------------------------------------------------------------- graph
@pytest.mark.parametrize('opts', [G.SimOptions(), G.SimOptions(bag_dir='/tmp/b', series_path='/tmp/s.npz'),
                                  G.SimOptions(realtime=True), G.SimOptions(hil=True, bag_dir='/tmp/b'),
                                  G.SimOptions(ic='text', profile='paper', hil=True), G.SimOptions(cycle='weld'),
                                  G.SimOptions(cycle='weld', realtime=True), G.SimOptions(cycle='weld', hil=True)],
                         ids=['lockstep', 'lockstep+recorder', 'realtime', 'hil+recorder', 'hil-text-paper',
                              'weld', 'weld-realtime', 'weld-hil'])
def test_every_contract_topic_has_its_publisher(opts):
    specs = G.sim_graph(opts)
    assert G.check_graph(specs) == []
    published = G.graph_topics(specs)
    # without the weld supervisor its two topics are external inputs, like the operator's e-stop
    outside = G.EXTERNAL_INPUTS + (() if opts.cycle == 'weld' else G.CYCLE_INPUTS)
    expected = {t.name for t in topics.TOPICS if t.name not in outside}
    assert set(published) == expected
    sup = [s for s in specs if s.executable == topics.WELD_SUPERVISOR]
    assert len(sup) == (opts.cycle == 'weld')
    if sup:
        assert sup[0].parameters['trigger'] == ('sample' if opts.mode == 'realtime' else 'synced')
        sim = specs[0]
        assert sim.parameters['weld_cycle'] is True
        assert f'{topics.CYCLE}=1' in sim.parameters['expect_publishers']
    names = [s.name for s in specs]
    assert names[:3] == [topics.SIM, topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER]
    ctrl = [s for s in specs if s.package == 'wmm_control']
    ctrl = [s for s in ctrl if s.executable != topics.WELD_SUPERVISOR]
    for s in ctrl:
        assert s.parameters.get('require_cycle', False) is (opts.cycle == 'weld')
        assert s.parameters['trigger'] == ('timer' if opts.mode == 'realtime' else 'synced')
        assert s.parameters['use_sim_time'] is True and s.parameters['profile'] == opts.profile
        assert s.params_files and s.params_files[0].endswith(f'{opts.profile}.yaml')
    if opts.hil:
        drivers = {s.name: s for s in specs if s.package == 'wmm_drivers'}
        assert set(drivers) == {topics.TOUCH_SENSOR_DRIVER, topics.JOINT_SENSOR_DRIVER, topics.BASE_DRIVER,
                                topics.ARM_DRIVER, topics.WELD_DRIVER}
        (emu,) = [s for s in specs if s.executable == 'board_emulators']     # hosts the weld board only
        assert emu.parameters == {'boards': ['weld'], 'weld_path': G.hil_paths(opts.hil_dir)['weld']}
        assert {d.parameters['port'] for d in drivers.values()} == set(G.hil_paths(opts.hil_dir).values())
        r_r = drivers[topics.TOUCH_SENSOR_DRIVER].parameters['calibration.roller_radius']
        assert r_r == pytest.approx({'table2': 0.015455, 'text': 0.023182}[opts.ic], abs=1e-5)


def test_a_graph_without_the_sim_is_reported():
    specs = G.sim_graph(G.SimOptions())[1:]
    problems = ' '.join(G.check_graph(specs))
    assert topics.TRACKING_ERROR in problems and 'no publisher' in problems


def test_sim_waits_for_every_subscriber_of_its_topics():
    sim = G.sim_graph(G.SimOptions(bag_dir='/tmp/b', series_path='/tmp/s.npz'))[0]
    subs = dict(item.rsplit('=', 1) for item in sim.parameters['expect_subscribers'])
    # both controllers + recorder read E_T and the joints; the platform controller + recorder the encoders
    assert subs[topics.TRACKING_ERROR] == '3' and subs[topics.JOINT_STATES] == '3'
    assert subs[topics.WHEEL_ENCODERS] == '2' and subs[topics.CLOCK] == '3'
    # feedback between the controllers: the other controller + recorder + the sim's series
    assert subs[topics.ARM_JOINT_VELOCITY_CMD] == '3' and subs[topics.PLATFORM_MOTION] == '3'
    pubs = dict(item.rsplit('=', 1) for item in sim.parameters['expect_publishers'])
    assert pubs == {topics.ARM_JOINT_VELOCITY_CMD: '1', topics.BASE_WHEEL_TORQUE_CMD: '1',
                    topics.PLATFORM_MOTION: '1'}


def test_recorder_topic_list_matches_the_graph_table():
    from wmm_sim.nodes.recorder import DEFAULT_TOPICS
    # relative: a recorder in a robot's namespace records that robot's topics
    assert tuple(DEFAULT_TOPICS) == tuple(topics.local(t) for t in G.RECORDED_TOPICS)
    assert all(not t.startswith('/') for t in DEFAULT_TOPICS if t not in topics.GLOBAL_TOPICS)


def test_launch_file_starts_the_graph_make_sim_starts():
    from wmm_test_support.launch_files import assert_launch_file_starts, load_launch_file
    mod = load_launch_file(LAUNCH_FILE)
    values = {name: default for name, default, _ in mod.ARGUMENTS}
    # the launch file's defaults are make sim's, but that the launched robot stays up, weld after weld
    main = G.SimOptions(cycle=G.MAIN_JOB_CYCLE, exit_on_done=False)
    assert G.sim_graph(mod.options_from(values)) == G.sim_graph(main)
    o = mod.options_from(dict(values, realtime='true', rate='200', bag='/tmp/bag'))
    assert o.mode == 'realtime' and o.control_rate_hz == 200.0 and o.bag_dir == '/tmp/bag'
    with pytest.raises(ValueError, match='bad argument'):
        mod.options_from(dict(values, rate='fast'))
    assert_launch_file_starts(mod, (
        ({'composed': 'false'}, G.sim_graph(main)),     # composed (default): test_composed.py
        ({'realtime': 'true', 'rate': '200', 'bag': '/tmp/wmm_bag', 'seam': 'arc_0p5m'},
         G.sim_graph(G.SimOptions(realtime=True, control_rate_hz=200.0, bag_dir='/tmp/wmm_bag', seam='arc_0p5m',
                                  cycle=G.MAIN_JOB_CYCLE, exit_on_done=False))),
        ({'hil': 'true', 'cycle': 'none'}, G.sim_graph(G.SimOptions(hil=True, exit_on_done=False)))))


# ---------------------------------------------------------------------------------------------- e2e
def _comparable(metrics: dict) -> dict:
    from wmm_sim.metrics import METRIC_KEYS
    return {k: v for k, v in metrics.items() if k in METRIC_KEYS}


@pytest.fixture(scope='module')
def in_process():
    """(series, metrics) of the same scenario through wmm_sim.closed_loop (no ROS)."""
    from wmm_sim.closed_loop import run_with_metrics
    from wmm_sim.scenario import Scenario
    return run_with_metrics(Scenario(duration_s=DURATION))


@pytest.mark.graph
def _check_subscribers_column(ros_node, ros_graph, node_names):
    """The topic table's subscribers column (wmm_control.topics) is what the live graph subscribes."""
    import re
    from wmm_test_support.graph_probe import wait_until
    names = set(node_names) - {topics.RECORDER}          # the recorder takes everything (not listed)
    checked = [t for t in topics.TOPICS if t.name != topics.CLOCK]   # /clock: every use_sim_time node
    expected = {(t.name, n) for t in checked for n in names
                if re.search(rf'(?<![\w/]){re.escape(n)}(?![\w/])', ' '.join(t.subscribers))}

    def live():
        return {(t.name, i.node_name) for t in checked
                for i in ros_node.node.get_subscriptions_info_by_topic(t.name) if i.node_name in names}
    wait_until(lambda: expected <= live(), 30, ros_node.spin, 'the listed subscribers',
               on_timeout=lambda: f'missing {sorted(expected - live())}\n' + ros_graph.report())
    assert live() == expected, f'subscribed but not in the table: {sorted(live() - expected)}'


def test_lockstep_weld_of_the_whole_graph(ros_graph, ros_node, tmp_path, in_process, request):
    from wmm_sim.metrics import METRIC_KEYS
    from wmm_sim.run_sim import report
    from wmm_sim.scenario import Scenario
    from wmm_sim.sim_core import load_series
    opts = G.SimOptions(duration_s=DURATION, bag_dir=str(tmp_path / 'bag'), series_path=str(tmp_path / 'series.npz'),
                        stats_path=str(tmp_path / 'stats.json'))
    specs = G.sim_graph(opts)
    procs = {s.name: ros_graph.start(s.package, s.executable, name=s.name, params=s.parameters,
                                     params_files=s.params_files, remaps=s.remaps, extra_args=s.arguments)
             for s in specs}
    ros_node.wait_for_topics(G.graph_topics(specs), timeout=60, graph=ros_graph)
    sim = procs[topics.SIM]
    from wmm_test_support.graph_probe import wait_exit, wait_until
    _check_subscribers_column(ros_node, ros_graph, {s.name for s in specs})
    wait_exit(sim, 180, ros_node.spin, 'the sim to finish the weld')
    assert sim.popen.returncode == 0, ros_graph.report()
    others = [n for n, p in procs.items() if n != topics.SIM and not p.alive()]
    assert not others, f'died during the weld: {others}\n{ros_graph.report()}'
    codes = ros_graph.stop_all(timeout=10)
    assert all(c == 0 for c in codes.values()), codes

    stats = json.loads((tmp_path / 'stats.json').read_text())
    assert stats['completed'] and stats['steps'] == int(DURATION * 100) + 1
    series = load_series(tmp_path / 'series.npz')
    metrics = report(series, Scenario(duration_s=DURATION), tmp_path, stats['wall_time_s'], plots=False,
                     out=lambda *_: None)
    on_disk = json.loads((tmp_path / 'metrics.json').read_text())
    assert set(METRIC_KEYS) | RUN_KEYS <= set(on_disk)
    assert on_disk['claims'] and all({'claim', 'paper', 'measured', 'pass'} <= set(r) for r in on_disk['claims'])
    # the recorder saw the run: one E_T sample per step at least on the controllers' input
    from wmm_sim.bag import BagReader
    reader = BagReader(tmp_path / 'bag')
    reader.require_topics([topics.TRACKING_ERROR, topics.ARM_JOINT_VELOCITY_CMD, topics.CLOCK])
    request.config.cache_metrics = metrics
    in_process_series, in_process_metrics = in_process
    assert metrics['converge_time_s'] is not None, (
        f'the graph did not converge in {DURATION} s (final e4 {metrics["e4_final_mm"]:.2f} mm, e5 '
        f'{metrics["e5_final_mm"]:.2f} mm); the in-process closed loop of the same scenario converges at '
        f'{in_process_metrics["converge_time_s"]} s (e4 {in_process_metrics["e4_final_mm"]:.2f}, e5 '
        f'{in_process_metrics["e5_final_mm"]:.2f} mm)')
    # the ROS graph is the in-process closed loop, step for step: same maths, same one-step feedback
    # delay, float64 on the wire; any difference is a node doing something the maths does not
    import numpy as np
    from wmm_sim.series import SIGNALS
    differ = {}
    for k in SIGNALS:
        a, b = np.asarray(in_process_series[k], float), np.asarray(series[k], float)
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-9, atol=1e-12, equal_nan=False):
            i = int(np.argmax(~np.isclose(a, b, rtol=1e-9, atol=1e-12))) if a.shape == b.shape else -1
            differ[k] = (f'first at row {i}: in-process {a[i] if i >= 0 else a.shape} vs graph '
                         f'{b[i] if i >= 0 else b.shape}')
    assert not differ, f'graph and in-process closed loop differ: {differ}'


@pytest.mark.graph
def test_make_sim_cli_completes_and_repeats_the_metrics(tmp_path, request):
    first = getattr(request.config, 'cache_metrics', None)
    env = dict(os.environ)
    env['WMM_SIM_STARTUP_TIMEOUT_S'] = '60'
    proc = subprocess.run([sys.executable, '-m', 'wmm_sim.run_sim', '--cycle', 'none', '--duration', str(DURATION), '--out',
                           str(tmp_path)], capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    run = (tmp_path / 'latest').resolve()
    for name in ('metrics.json', 'series.npz', 'sim_stats.json', 'bag', 'logs', 'plots'):
        assert (run / name).exists(), f'{name} missing in {run}'
    assert list((run / 'plots').glob('*.png'))
    assert 'PASS' in proc.stdout or 'FAIL' in proc.stdout      # the claims table was printed
    metrics = json.loads((run / 'metrics.json').read_text())
    assert metrics['completed'] is True and metrics['real_time_factor'] > 0
    if first is None:
        pytest.skip('the first graph run did not produce metrics to compare with')
    assert _comparable(metrics) == _comparable(json.loads(json.dumps(first))), 'two lockstep runs differ'


@pytest.mark.graph
@pytest.mark.parametrize('mode', ['realtime', 'hil'])
def test_real_time_and_hil_graphs_close_the_loop(tmp_path, mode):
    """Wall-clock pacing with timer-triggered controllers (and, with --hil, the four drivers against
    the emulated boards): the run completes and the commands reach the plant."""
    import numpy as np
    from wmm_sim.sim_core import load_series
    env = dict(os.environ, WMM_SIM_STARTUP_TIMEOUT_S='60')
    # --hil at 50 Hz, as the suite's --hil weld (wmm_sim.graph, HIL_INPUT_TIMEOUT_S): ten processes at
    # 100 Hz need more than the two cores at t_0 (measured: the controllers first stepped 0.3 s late
    # and one run in eight latched 'stale feedback /wmm/platform/motion (age 0.310 s)'; at 50 Hz the
    # wheels got their first torque 0.12-0.22 s after t_0 in ten of ten runs)
    rate = 50 if mode == 'hil' else 100
    proc = subprocess.run([sys.executable, '-m', 'wmm_sim.run_sim', '--cycle', 'none', '--duration', '3', f'--{mode}',
                           '--rate', str(rate), '--out', str(tmp_path), '--no-plots'], capture_output=True, text=True,
                          timeout=240, env=env)
    # completed (3 s are too short for the results table's targets: exit 3 says which were missed)
    from wmm_sim.run_sim import EXIT_OK, EXIT_TARGET_MISSED
    assert proc.returncode in (EXIT_OK, EXIT_TARGET_MISSED), proc.stdout[-4000:] + proc.stderr[-4000:]
    run = (tmp_path / 'latest').resolve()
    metrics = json.loads((run / 'metrics.json').read_text())
    assert metrics['mode'] == 'realtime' and metrics['completed']
    stats = metrics['sim_stats']
    assert stats['command_latency']['n'] > 0
    series = load_series(run / 'series.npz')
    assert len(series['t']) == 3 * rate + 1
    moving = np.abs(series['th1_dot']) > 0
    assert moving.any() and np.abs(series['tau_rw']).max() > 0, 'no command reached the plant'
    # the arm corrects the initial e1 = 4 mm
    assert abs(series['e1_true'][-1]) < abs(series['e1_true'][0])
    if mode == 'hil':
        logs = {p.name.split('-')[0] for p in (run / 'logs').iterdir()}
        assert {topics.TOUCH_SENSOR_DRIVER, topics.BASE_DRIVER, topics.ARM_DRIVER, topics.JOINT_SENSOR_DRIVER} <= logs
