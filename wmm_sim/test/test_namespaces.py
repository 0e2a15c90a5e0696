"""Several robots in one ROS domain, each under its own namespace (issue 16, item 1).

- the name rules (wmm_control.topics: local, resolve, GLOBAL_TOPICS) and every graph builder
  (sim, robot, controllers, their launch files) put every node of a robot under its namespace;
- two simulated robots in one domain, each in its namespace, weld the same scenario in lockstep at the
  same time: both meet the production targets, their series are equal sample for sample (a message of
  the other robot would change them), every topic of the graph is global or under one of the two
  namespaces, and each robot's bag holds only its own topics;
- estop_reset reaches the controllers of the namespace it is given, and only those.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from wmm_control import topics
from wmm_control.graph_spec import NodeSpec
from wmm_sim import graph as G

ROOT = Path(__file__).resolve().parents[2]
DURATION = 20.0          # |e5| < 0.5 mm at the end needs ~20 s (0.24 mm; 0.88 mm at 12 s)
ROBOTS = ('wmm_a', 'wmm_b')


# ------------------------------------------------------------------------------------------ names
def test_name_rules():
    assert topics.local(topics.TRACKING_ERROR) == 'wmm/tracking_error'
    for g in (topics.DIAGNOSTICS, topics.CLOCK, topics.SHOP_ESTOP):
        assert topics.local(g) == g and topics.resolve(g, 'r1') == g
    assert topics.resolve(topics.TRACKING_ERROR, '') == '/wmm/tracking_error'
    assert topics.resolve(topics.TRACKING_ERROR, 'r1') == '/r1/wmm/tracking_error'
    assert topics.resolve(topics.ESTOP, '/shop/r1/') == '/shop/r1/wmm/estop'
    assert topics.normalize_namespace('/') == '' and topics.normalize_namespace('a/b') == '/a/b'
    for bad in ('1robot', 'a b', 'a//b', 'ä'):
        with pytest.raises(ValueError, match='invalid namespace'):
            topics.normalize_namespace(bad)
    assert topics.sim_clock_remap('') == {} and topics.sim_clock_remap('r1') == {'/clock': '/r1/clock'}
    assert topics.estop_reset_service(topics.PLATFORM_CONTROLLER, 'r1') == '/r1/platform_controller/estop_reset'


def test_node_spec_args_carry_the_namespace():
    args = NodeSpec('p', 'e', 'n', namespace='/r1', remaps={'/clock': '/r1/clock'}).ros_arguments()
    assert args[:5] == ['--ros-args', '-r', '__node:=n', '-r', '__ns:=/r1'] and '/clock:=/r1/clock' in args
    assert '__ns:=' not in ' '.join(NodeSpec('p', 'e', 'n').ros_arguments())


@pytest.mark.parametrize('opts', [G.SimOptions(namespace='r1'), G.SimOptions(namespace='r1', hil=True, bag_dir='/b')])
def test_sim_graph_lives_under_its_namespace(opts):
    specs = G.sim_graph(opts)
    assert G.check_graph(specs) == []
    assert {s.namespace for s in specs} == {'/r1'}
    assert all(s.remaps.get(topics.CLOCK) == '/r1/clock' for s in specs)
    root = G.sim_graph(G.SimOptions(hil=opts.hil, bag_dir=opts.bag_dir))
    assert {s.namespace for s in root} == {''} and all(topics.CLOCK not in s.remaps for s in root)


def test_robot_and_controller_graphs_take_a_namespace():
    from wmm_drivers.robot_graph import robot_specs
    specs = robot_specs(namespace='r2')
    assert len(specs) == len(robot_specs()) >= 6 and {s.namespace for s in specs} == {'/r2'}
    assert not any(s.remaps for s in specs)          # the robot's clock is the wall clock: no remap
    assert {s.namespace for s in robot_specs()} == {''}


@pytest.mark.parametrize('launch, expected', [
    ('wmm_sim/launch/sim.launch.py', lambda: G.sim_graph(G.SimOptions(namespace='r1', cycle=G.MAIN_JOB_CYCLE, exit_on_done=False))),
    ('wmm_drivers/launch/robot.launch.py', lambda: __import__('wmm_drivers.robot_graph', fromlist=['x']).robot_specs(namespace='r1', control_rate_hz=100.0)),
])
def test_launch_files_take_namespace(launch, expected):
    from wmm_test_support.launch_files import assert_launch_file_starts, load_launch_file
    mod = load_launch_file(ROOT / launch)
    args = {'namespace': 'r1'}
    if 'composed' in {a[0] for a in mod.ARGUMENTS}:
        args['composed'] = 'false'
    assert_launch_file_starts(mod, ((args, expected()),))


def test_a_composed_sim_process_keeps_each_node_in_the_namespace():
    """make sim's default (lockstep, composed): every node of the one process carries the namespace."""
    from wmm_sim.composed import deploy, spec_from_dict, spec_to_dict
    specs = G.sim_graph(G.SimOptions(namespace='r1'))
    assert [spec_from_dict(spec_to_dict(s)) for s in specs] == specs        # what the process gets
    launch = deploy(specs, True)
    assert len(launch) == 1 and '"namespace": "/r1"' in ' '.join(launch[0].arguments).replace('":"', '": "')


def test_the_robot_config_applies_in_any_namespace():
    """rcl matches a plain 'node:' key of a params file only in the root namespace."""
    import yaml
    from wmm_drivers.robot_graph import config_path
    keys = list(yaml.safe_load(config_path().read_text()))
    assert keys and all(k.startswith('/**/') for k in keys), keys


def test_make_sim_refuses_a_bad_namespace():
    from wmm_sim.run_sim import UsageError, parse_args
    with pytest.raises(UsageError, match='--namespace'):
        parse_args(['--namespace', '2robots'])
    assert parse_args(['--namespace', 'cell1/r1']).namespace == '/cell1/r1'


# ---------------------------------------------------------------------------------- two robots
def _start_robot(ros_graph, ns: str, tmp: Path):
    opts = G.SimOptions(duration_s=DURATION, namespace=ns, bag_dir=str(tmp / ns / 'bag'),
                        series_path=str(tmp / ns / 'series.npz'), stats_path=str(tmp / ns / 'stats.json'))
    (tmp / ns).mkdir()
    specs = G.sim_graph(opts)
    return specs, {s.name: ros_graph.start_spec(s) for s in specs}


@pytest.mark.graph
@pytest.mark.slow
def test_two_simulated_robots_in_one_domain(ros_graph, ros_node, tmp_path):
    import numpy as np
    from wmm_sim.bag import BagReader
    from wmm_sim.run_sim import report
    from wmm_sim.scenario import Scenario
    from wmm_sim.series import SIGNALS
    from wmm_sim.sim_core import load_series
    from wmm_test_support.graph_probe import wait_until
    robots = {ns: _start_robot(ros_graph, ns, tmp_path) for ns in ROBOTS}
    sims = [procs[topics.SIM] for _, procs in robots.values()]
    # while they run: every topic of the graph is global or under exactly one robot's namespace
    wait_until(lambda: all(f'/{ns}/wmm/tracking_error' in ros_node.topic_types() for ns in ROBOTS), 60,
               ros_node.spin, 'both robots\' E_T topics', on_timeout=ros_graph.report)
    infra = {'/parameter_events', '/rosout'}
    stray = [t for t in ros_node.topic_types() if t not in topics.GLOBAL_TOPICS and t not in infra
             and not any(t.startswith(f'/{ns}/') for ns in ROBOTS)]
    assert not stray, f'topics outside the robots\' namespaces: {stray}'
    for ns in ROBOTS:   # each robot's controllers read only their own robot's sensors
        pubs, _ = ros_node.wait_for_endpoints(f'/{ns}/wmm/tracking_error', publishers={topics.SIM},
                                              subscribers={topics.MANIPULATOR_CONTROLLER}, graph=ros_graph)
        infos = ros_node.node.get_publishers_info_by_topic(f'/{ns}/wmm/tracking_error')
        assert {i.node_namespace for i in infos} == {f'/{ns}'}
    wait_until(lambda: not any(p.alive() for p in sims), 300, ros_node.spin, 'both sims to finish',
               on_timeout=ros_graph.report)
    assert [p.popen.returncode for p in sims] == [0, 0], ros_graph.report()
    codes = ros_graph.stop_all(timeout=10)
    assert all(c == 0 for c in codes.values()), codes
    series = {}
    for ns in ROBOTS:
        run = tmp_path / ns
        stats = json.loads((run / 'stats.json').read_text())
        assert stats['completed'] and stats['steps'] == int(DURATION * 100) + 1
        series[ns] = load_series(run / 'series.npz')
        metrics = report(series[ns], Scenario(duration_s=DURATION), run, stats['wall_time_s'], plots=False,
                         out=lambda *_: None)
        failed = [r for r in metrics['claims'] if r['kind'] == 'production' and not r['pass']]
        assert not failed, f'{ns}: production targets missed: {failed}'
        bag_topics = set(BagReader(run / 'bag').topics)
        assert f'/{ns}/wmm/tracking_error' in bag_topics and f'/{ns}/clock' in bag_topics, bag_topics
        other = [t for t in bag_topics if t not in topics.GLOBAL_TOPICS and not t.startswith(f'/{ns}/')]
        assert not other, f'{ns} recorded topics of another robot: {other}'
    a, b = (series[ns] for ns in ROBOTS)
    differ = [k for k in SIGNALS if not np.array_equal(np.asarray(a[k]), np.asarray(b[k]))]
    assert not differ, f'the two robots ran the same scenario but differ in {differ}'


@pytest.mark.graph
def test_estop_reset_takes_the_robots_namespace(ros_graph, ros_node):
    from wmm_control.nodes.specs import controller_specs
    from wmm_control.graph_spec import in_namespace
    from wmm_sim.process_graph import executable_path
    for s in in_namespace(controller_specs(trigger='synced'), 'cell1/r1'):
        ros_graph.start_spec(s)
    exe = str(executable_path('wmm_control', 'estop_reset'))
    res = subprocess.run([exe, '--namespace', 'cell1/r1', '--timeout', '30'], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert f'{topics.MANIPULATOR_CONTROLLER}: ok' in res.stdout and f'{topics.PLATFORM_CONTROLLER}: ok' in res.stdout
    res = subprocess.run([exe, '--timeout', '2'], capture_output=True, text=True, timeout=60)   # root: none there
    assert res.returncode == 1 and 'no service /manipulator_controller/estop_reset' in res.stdout, res.stdout
    res = subprocess.run([exe, '--namespace', '9x'], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and 'invalid namespace' in res.stderr
