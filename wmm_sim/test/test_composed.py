"""Composed lockstep (wmm_sim.composed, issue 15): the sim graph's nodes in one process.

- the composed deployment carries the very NodeSpecs of sim_graph (names, parameters, params files),
  only lockstep composes (real time / --hil: one process per node), an unknown node is refused;
- sim.launch.py gives the choice as the launch argument ``composed`` (default true; false and real
  time: one launch_ros Node per node), checked with the launch stand-ins;
- a short weld of every seam gives the same series composed (its default loop, the in-process bus) and
  as separate processes, every sample equal (lockstep is deterministic whatever the deployment), and so
  does the composed loop that sends every message through DDS (``wait``);
- with the bus, a reader outside the process (``ros2 topic echo``) still gets every sample from t_0;
- in the composed process each node keeps its name, parameters and services.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from wmm_control import topics
from wmm_sim import graph as G
from wmm_sim import composed as C

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'sim.launch.py'
SHORT_WELD_S = 2.0


# ---------------------------------------------------------------------------------------------- specs
def test_composed_spec_carries_the_graphs_node_specs():
    specs = G.sim_graph(G.SimOptions(bag_dir='/tmp/b', series_path='/tmp/s.npz'))
    one = C.composed_spec(specs)
    assert (one.package, one.executable) == ('wmm_sim', 'composed_sim')
    assert one.name == '' and one.parameters == {} and one.params_files == ()   # nothing process-wide
    assert C.member_specs(one) == specs
    assert C.deploy(specs, composed=False) == specs
    assert C.deploy(specs, composed=True) == [one]


@pytest.mark.parametrize('opts', [G.SimOptions(realtime=True), G.SimOptions(hil=True)], ids=['realtime', 'hil'])
def test_only_lockstep_composes(opts):
    with pytest.raises(C.ComposeError, match='lockstep only'):
        C.composed_spec(G.sim_graph(opts))


def test_an_unknown_node_is_refused_by_the_process_and_deployed_beside_it():
    from wmm_control.graph_spec import NodeSpec
    extra = NodeSpec('wmm_drivers', 'base_driver', 'base_driver')
    graph = G.sim_graph(G.SimOptions())
    with pytest.raises(C.ComposeError, match='base_driver'):
        C.composed_spec(graph + [extra])
    assert C.deploy(graph + [extra], composed=True) == [C.composed_spec(graph), extra]
    rec = G.sim_graph(G.SimOptions(bag_dir='/tmp/b'))
    assert C.deploy(rec, composed=True, recorder_apart=True) == [C.composed_spec(rec[:-1]), rec[-1]]


def test_composed_sim_refuses_bad_arguments():
    import subprocess
    from wmm_sim.process_graph import executable_path
    exe = executable_path('wmm_sim', 'composed_sim')
    p = subprocess.run([str(exe), '--specs-json', '[{"package": "wmm_sim"}]'], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and 'composed_sim: --specs-json' in p.stderr, p.stderr


def test_launch_file_offers_the_composed_deployment():
    from wmm_test_support.launch_files import assert_launch_file_starts, load_launch_file
    mod = load_launch_file(LAUNCH_FILE)
    assert {'composed', 'loop'} <= {name for name, _, _ in mod.ARGUMENTS}
    weld = G.MAIN_JOB_CYCLE
    up = dict(exit_on_done=False)          # launched, the simulated robot stays up
    graph = G.sim_graph(G.SimOptions(cycle=weld, **up))
    assert_launch_file_starts(mod, (
        ({}, [C.composed_spec(graph)]),      # the weld supervisor in the process too
        ({'cycle': 'none'}, [C.composed_spec(G.sim_graph(G.SimOptions(**up)))]),
        ({'composed': 'false'}, graph),
        ({'loop': 'wait'}, [C.composed_spec(graph, 'wait')]),
        ({'bag': '/tmp/wmm_bag', 'cycle': 'none'},
         [C.composed_spec(G.sim_graph(G.SimOptions(bag_dir='/tmp/wmm_bag', **up)))]),
        # real time and --hil are one process per node whatever 'composed' says
        ({'realtime': 'true'}, G.sim_graph(G.SimOptions(realtime=True, cycle=weld, **up))),
        ({'hil': 'true', 'composed': 'true'}, G.sim_graph(G.SimOptions(hil=True, cycle=weld, **up)))))
    assert [s.executable for s in C.deploy(graph, True)] == [C.EXECUTABLE]
    assert C.member_specs(C.composed_spec(graph)) == graph and C.DEFAULT_LOOP == 'bus'
    values = {name: default for name, default, _ in mod.ARGUMENTS}
    with pytest.raises(ValueError, match="loop 'events'"):
        mod.specs_from(dict(values, loop='events'))     # the benchmark's loops are not offered


# ---------------------------------------------------------------------------------------------- graph
def _weld(tmp: Path, seam: str, composed: bool, timeout_s: float = 180.0, loop: str = C.DEFAULT_LOOP) -> dict:
    """Run one short lockstep weld of ``seam`` (composed: with ``loop``); its series (numpy arrays) and
    run statistics."""
    from wmm_sim.process_graph import RosGraph
    from wmm_sim.sim_core import load_series
    tmp.mkdir(parents=True, exist_ok=True)
    opts = G.SimOptions(seam=seam, duration_s=SHORT_WELD_S, series_path=str(tmp / 'series.npz'),
                        stats_path=str(tmp / 'stats.json'))
    launch = C.deploy(G.sim_graph(opts), composed, loop=loop)
    with RosGraph(tmp / 'logs') as graph:
        procs = [graph.start(s.package, s.executable, name=s.name, params=s.parameters,
                             params_files=s.params_files, remaps=s.remaps, extra_args=s.arguments,
                             label=s.name or s.executable) for s in launch]
        try:
            procs[0].wait(timeout_s)       # the sim (or the composed process) ends the weld
        except TimeoutError:
            pytest.fail(f'the {"composed" if composed else "per-process"} weld of {seam} did not finish within '
                        f'{timeout_s:.0f} s\n{graph.report(30)}')
        assert procs[0].popen.returncode == 0, graph.report(30)
        assert all(p.alive() for p in procs[1:]), graph.report(30)   # per process: the controllers still up
    stats = json.loads((tmp / 'stats.json').read_text())
    return {'series': load_series(tmp / 'series.npz'), 'stats': stats}


@pytest.mark.graph
@pytest.mark.parametrize('seam', ['straight_arc_1m', 'arc_0p5m', 's_curve', 'long_spline'])
def test_composed_and_per_process_welds_give_the_same_series(tmp_path, seam):
    import numpy as np
    runs = {'per process': _weld(tmp_path / 'processes', seam, composed=False),
            'composed (bus)': _weld(tmp_path / 'composed', seam, composed=True)}
    if seam == 'straight_arc_1m':       # every message through DDS: the same series too
        runs['composed (wait)'] = _weld(tmp_path / 'composed_wait', seam, composed=True, loop='wait')
    for run in runs.values():
        assert run['stats']['completed'] and run['stats']['steps'] == int(SHORT_WELD_S * 100) + 1
        assert run['stats']['stalls'] == 0 and run['stats']['command_faults'] == 0
    a = runs['per process']
    for name, b in runs.items():
        assert set(a['series']) == set(b['series'])
        differ = {}
        for k in sorted(a['series']):
            x, y = np.asarray(a['series'][k]), np.asarray(b['series'][k])
            if x.shape != y.shape or not np.array_equal(x, y, equal_nan=True):
                i = int(np.argmax(x != y)) if x.shape == y.shape else -1
                differ[k] = f'shape {x.shape} vs {y.shape}' if i < 0 else f'row {i}: {x[i]!r} vs {y[i]!r}'
        assert not differ, f'{seam}: {name} and per-process series differ: {differ}'
        assert np.abs(np.asarray(b['series']['tau_rw'])).max() > 0, f'{name}: no command reached the plant'


@pytest.mark.graph
def test_a_reader_outside_the_composed_process_gets_every_sample_of_a_bus_fed_topic(ros_graph, ros_node, tmp_path):
    """With the in-process bus the controllers get /wmm/tracking_error from the bus, and the sim still writes
    it to DDS for a reader outside the process (here the test's probe, as ``ros2 topic echo``): every step's
    sample, from t_0 to the last, in order. The sim waits for the probe as a third subscriber before t_0."""
    from dataclasses import replace
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from wmm_msgs.msg import TrackingError
    from wmm_test_support.graph_probe import wait_exit, wait_until
    got = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)   # holds the whole weld
    ros_node.node.create_subscription(TrackingError, topics.TRACKING_ERROR,
                                      lambda m: got.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), qos)
    specs = G.sim_graph(G.SimOptions(duration_s=SHORT_WELD_S, stats_path=str(tmp_path / 'stats.json')))
    sim = specs[0]
    expect = [e if not e.startswith(topics.TRACKING_ERROR + '=') else f'{topics.TRACKING_ERROR}=3'
              for e in sim.parameters['expect_subscribers']]
    assert expect != list(sim.parameters['expect_subscribers'])
    specs[0] = replace(sim, parameters=dict(sim.parameters, expect_subscribers=expect))
    one = C.composed_spec(specs)
    assert one.arguments[one.arguments.index('--loop') + 1] == 'bus'
    proc = ros_graph.start(one.package, one.executable, extra_args=one.arguments, label='composed')
    steps = int(SHORT_WELD_S * 100) + 1
    wait_until(lambda: len(got) >= steps or not proc.alive(), 120, ros_node.spin, f'{steps} tracking errors',
               on_timeout=lambda: f'{len(got)} received\n' + ros_graph.report())
    ros_node.spin_for(0.2)                      # anything after the last step would show here
    stats = json.loads((tmp_path / 'stats.json').read_text())
    assert stats['completed'] and stats['steps'] == steps, ros_graph.report()
    period = 10**9 // 100
    assert got == [k * period for k in range(steps)], (f'{len(got)} samples: first {got[:3]}, last {got[-3:]}\n'
                                                        + ros_graph.report())
    # the copies DDS brought the process's own (bus-fed) readers of that topic were taken off their queues,
    # where each would have cost an executor turn ahead of the services
    wait_exit(proc, 30, ros_node.spin, 'the composed process to exit')
    import re
    line = re.search(r'in-process bus: (\d+) deliveries, (\d+) publishes also written to DDS .*?, '
                     r'(\d+) DDS copies discarded', proc.log())
    assert line, proc.log()
    delivered, to_dds, discarded = map(int, line.groups())
    assert to_dds >= steps and 0 < discarded <= 2 * to_dds and delivered > 0, line.group(0)


@pytest.mark.graph
def test_composed_nodes_keep_their_names_parameters_and_services(ros_graph, ros_node, tmp_path):
    """The composed process, kept up after a short weld: every node of the graph is there under its own
    name, with its own parameters (the controllers' trigger, the sim's seam, the recorder's bag writer in a
    child process: composed.IN_PROCESS_PARAMETERS) and its e-stop service."""
    from rcl_interfaces.srv import GetParameters
    from std_srvs.srv import Trigger
    from wmm_test_support.graph_probe import call_idempotent, wait_until
    specs = G.sim_graph(G.SimOptions(duration_s=0.5, seam='arc_0p5m', exit_on_done=False,
                                     bag_dir=str(tmp_path / 'bag')))
    rec = next(s for s in specs if s.executable == 'recorder')
    assert 'writer_process' not in rec.parameters        # one process per node: the recorder writes itself
    one = C.composed_spec(specs)
    ros_graph.start(one.package, one.executable, extra_args=one.arguments, label='composed')
    names = {s.name for s in specs}
    wait_until(lambda: names <= set(ros_node.node.get_node_names()), 60, ros_node.spin, 'the composed nodes',
               on_timeout=ros_graph.report)

    def param(node: str, name: str):
        client = ros_node.node.create_client(GetParameters, f'/{node}/get_parameters')
        try:
            resp = call_idempotent(client, GetParameters.Request(names=[name]), 30, ros_node.spin,
                                   f'{node} get_parameters', on_timeout=ros_graph.report)
        finally:
            ros_node.node.destroy_client(client)
        return resp.values[0]
    assert param(topics.MANIPULATOR_CONTROLLER, 'trigger').string_value == 'synced'
    assert param(topics.PLATFORM_CONTROLLER, 'profile').string_value == 'production'
    assert param(topics.SIM, 'seam').string_value == 'arc_0p5m'
    assert param(topics.RECORDER, 'writer_process').bool_value is True
    for node in (topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER):
        client = ros_node.node.create_client(Trigger, f'/{node}/' + topics.ESTOP_RESET.split('/', 1)[1])
        try:
            resp = call_idempotent(client, Trigger.Request(), 30, ros_node.spin, f'{node} estop_reset',
                                   on_timeout=ros_graph.report)
        finally:
            ros_node.node.destroy_client(client)
        assert resp.success and 'not latched' in resp.message


@pytest.mark.graph
def test_a_destroyed_composed_graph_leaves_no_endpoint_behind(ros_node, tmp_path):
    """Destroying a ComposedGraph ends its nodes' DDS endpoints, also when the executor's last turn ran a
    waitable (here the Weld action client's goal response): rclpy 7.1 then holds every entity handle in a
    suspended wait-set generator, and without the executor's shutdown the publishers stayed alive, heard
    by the next composed graph of the process (the bench runs several welds in one process)."""
    import rclpy
    from rclpy.action import ActionClient
    from rclpy.context import Context
    from wmm_msgs.action import Weld
    from wmm_test_support.graph_probe import wait_until
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        specs = G.sim_graph(G.SimOptions(duration_s=SHORT_WELD_S, cycle='weld',
                                         stats_path=str(tmp_path / 'stats.json')))
        graph = C.ComposedGraph(specs, context=ctx)
        try:
            node = rclpy.create_node('wmm_test_weld_client', context=ctx)
            graph.executor.add_node(node)
            graph.nodes[node.get_name()] = node           # destroyed with the graph
            client = ActionClient(node, Weld, topics.WELD_ACTION)
            spin = lambda dt: graph.executor.spin_once(timeout_sec=dt)  # noqa: E731
            wait_until(client.server_is_ready, 30, spin, f'{topics.WELD_ACTION} server')
            answer = client.send_goal_async(Weld.Goal(length=0.01))
            wait_until(answer.done, 30, spin, 'the goal response')    # the executor's last turn: the waitable
            wait_until(lambda: ros_node.node.count_publishers(topics.CYCLE) >= 1, 30, ros_node.spin,
                       f'the composed publisher of {topics.CYCLE} seen from outside')
        finally:
            graph.destroy()
    finally:
        rclpy.try_shutdown(context=ctx)
    wait_until(lambda: ros_node.node.count_publishers(topics.CYCLE) == 0, 20, ros_node.spin,
               f'no publisher left on {topics.CYCLE} after destroy',
               on_timeout=lambda: f'{ros_node.node.count_publishers(topics.CYCLE)} left')
