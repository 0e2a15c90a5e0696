#!/usr/bin/env python3
"""Composed lockstep (issue 15): the floor of one step with the three nodes in ONE process, and the
composed sim graph (``wmm_sim.composed``) at 100 and 500 Hz, with the accounting of a step.

- ``dds_floor_rtf``: the three-process floor of the contract's message pattern (bench_dds_floor.py),
  measured in this run so that every number below has its ceiling beside it;
- ``composed_floor_rtf``: the same pattern (4 messages out, 3 back, 12 deliveries, no work, reliable
  keep-last-10) by three rclpy nodes in one process, stepped by an rclpy ``SingleThreadedExecutor``,
  ``rclpy.experimental.EventsExecutor`` or one wait set of our own (``wait``: the composed graph's
  loop wait, wmm_control/nodes/direct_wait.py); and with no DDS at all (``bus_*``: every delivery a
  Python call through a queue, the premise of the in-process bus, with and without its copies);
- ``composed_lockstep_rtf``: the composed graph (sim + both controllers, no recorder) at 100 and 500 Hz
  with its default loop (``bus``, wmm_sim.inprocess_bus), beside it ``composed_lockstep_wait`` (every
  message through DDS); ``composed_with_recorder``: at 100 Hz with the recorder in the process
  (``--cycle none``, 60 s);
- ``make_sim_default``: ``make sim`` itself, the README's main job (the weld cycle: the weld supervisor
  composed with the rest, the recorder, one 0.35 m goal), run as a command; ``make_sim_wait``: with
  ``--loop wait``;
- ``step_accounting_us``: where a 100 Hz composed step's wall time goes, each part measured in one
  instrumented run (wrappers around the plant, the sensor model, the controllers' maths, every publish,
  every subscription callback, the wait set and the executor turns): plant, sensors, controller maths,
  node glue (callbacks minus what they call), messaging (publish + wait/take), executor turns; per loop.

    scripts/localnet.sh python bench/bench_composed.py --out /tmp/composed.json [--quick]

Runs the graph in this process (rclpy initialised and shut down per weld). Through scripts/localnet.sh.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from bench_common import composed_weld

NS = 1_000_000_000
FLOOR_LOOPS = ('single', 'events', 'wait')
# The premise of in-process delivery (what rclcpp's intra-process comms does; rclpy has none): the same
# pattern with every delivery a Python call through a queue, no DDS. 'bus_nocopy': the published object
# itself (ownership passes to the subscribers; the nodes would have to stop reusing their messages);
# 'bus_copy': one field-by-field copy per publish, shared by the local subscribers (what a publisher that
# reuses its message needs); 'bus_copy_cdr': that plus one CDR serialisation per publish, what a recorder
# in the process needs for the bag (it stores CDR bytes; today it takes them from DDS as they are)
BUS_LOOPS = ('bus_nocopy', 'bus_copy', 'bus_copy_cdr')
# the composed graph's loops measured side by side (wmm_sim.composed: bus, the default, and wait)
COMPOSED_LOOPS = ('bus', 'wait')
# make sim default, median of; and the pairs of the weld cycle with the bag written in this process / in a
# child process. 5, not 3: within one hour this machine's runs of the same code spread 11-14x, and 3
# pairs gave the child writer 1.10x in one run and 0.90x in the next (2026-12-22)
MAKE_SIM_RUNS = 5
WRITER_PAIRS = 5


# ---------------------------------------------------------------------------------- composed floor
def composed_floor(loop: str, steps: int, warmup: int = 50) -> dict:
    """The contract's step pattern by three nodes in this process (no maths), stepped by ``loop``."""
    import rclpy
    from bench_dds_floor import _qos, _set_stamp, _stamp_of, _topics
    from wmm_control.nodes.direct_wait import DirectWait
    rclpy.init()
    try:
        p = _topics()['contract']
        q = _qos('reliable')
        nodes = [rclpy.create_node(f'bench_cfloor_{r}') for r in ('sim', 'manip', 'platform')]
        sim = nodes[0]
        pubs = [(sim.create_publisher(cls, topic, q), cls()) for topic, cls in p['out']]
        for _, m in pubs:
            if hasattr(m, 'name'):
                m.name = ['joint_1', 'joint_2', 'joint_3']
                m.position = [0.1, 0.2, 0.3]
                m.velocity = [0.0, 0.0, 0.0]
        answered = {}
        subs = []
        subs += [sim.create_subscription(cls, topic, (lambda tp: lambda m: answered.setdefault(tp, set()).add(
            _stamp_of(m)))(topic), q) for topic, cls in p['waits']]
        subs += [sim.create_subscription(cls, topic, lambda m: None, q) for topic, cls in p['extra']]
        out_cls = dict(p['out'])
        for node, role in zip(nodes[1:], ('manip', 'platform')):
            need, others, outs = p[role]
            opubs = [(node.create_publisher(cls, topic, q), cls()) for topic, cls in outs]
            for _, m in opubs:
                if hasattr(m, 'velocity') and not isinstance(m.velocity, float):
                    m.velocity = [0.0, 0.0, 0.0]
            got = {}

            def on_input(topic, need=need, got=got, opubs=opubs):
                def cb(msg):
                    t = _stamp_of(msg)
                    s = got.setdefault(t, set())
                    s.add(topic)
                    if len(s) == len(need):
                        del got[t]
                        for pub, m in opubs:
                            _set_stamp(m, t // NS, t % NS)
                            send(pub, m)
                return cb
            subs += [node.create_subscription(out_cls[t], t, on_input(t), q) for t in need]
            subs += [node.create_subscription(cls, t, lambda m: None, q) for t, cls in others]
        send = lambda pub, m: pub.publish(m)  # noqa: E731
        queue = None
        if loop in BUS_LOOPS:
            from collections import deque
            from rclpy.serialization import serialize_message
            local = {}
            for s_ in subs:
                local.setdefault(s_.topic_name, []).append(s_.callback)
            from wmm_sim.inprocess_bus import copy_message
            queue = deque()
            copy, cdr = loop != 'bus_nocopy', loop == 'bus_copy_cdr'
            bag = []

            def send(pub, m):  # noqa: F811 - the bus's publish: queued for the local subscribers, FIFO
                if copy:
                    m = copy_message(m)
                if cdr:
                    bag.append(serialize_message(m))
                    if len(bag) > 1000:
                        bag.clear()
                for cb in local.get(pub.topic_name, ()):
                    queue.append((cb, m))
        if loop == 'events':
            from rclpy.experimental import EventsExecutor
            ex = EventsExecutor()
        else:
            from rclpy.executors import SingleThreadedExecutor
            ex = SingleThreadedExecutor()
        for n in nodes:
            ex.add_node(n)
        waiter = DirectWait(sim, subs) if loop == 'wait' else None
        deadline = time.monotonic() + 30
        while not (all(pub.get_subscription_count() >= 1 for pub, _ in pubs)
                   and all(s.get_publisher_count() >= 1 for s in subs)):
            ex.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                raise RuntimeError('the composed floor nodes did not match within 30 s')
        waits = [t for t, _ in p['waits']]
        stalls = 0

        def step(k):
            nonlocal stalls
            t = (k + 1) * NS // 100
            for pub, m in pubs:
                _set_stamp(m, t // NS, t % NS)
            t0 = time.perf_counter()
            for pub, m in pubs:
                send(pub, m)
            while not all(t in answered.get(w, ()) for w in waits):
                if queue is not None:
                    while queue:
                        cb, m = queue.popleft()
                        cb(m)
                    if not all(t in answered.get(w, ()) for w in waits):
                        raise RuntimeError(f'composed floor ({loop}): the bus ran dry before step {k} was answered')
                elif waiter is not None:
                    waiter.wait(0.1)
                else:
                    ex.spin_once(timeout_sec=0.1)
                if time.perf_counter() - t0 > 2.0:
                    stalls += 1
                    raise RuntimeError(f'composed floor ({loop}): no answer for step {k} within 2 s')
            answered.clear()
            return time.perf_counter() - t0

        for k in range(warmup):
            step(k)
        rts = []
        t_start = time.perf_counter()
        for k in range(warmup, warmup + steps):
            rts.append(step(k))
        wall = time.perf_counter() - t_start
        rts.sort()
        for n in nodes:
            n.destroy_node()
        return {'loop': loop, 'steps': steps, 'per_step_ms': 1e3 * wall / steps,
                'rtf_at_100hz': steps / wall / 100.0, 'round_trip_p50_ms': 1e3 * rts[len(rts) // 2],
                'round_trip_p99_ms': 1e3 * rts[int(len(rts) * 0.99)]}
    finally:
        rclpy.try_shutdown()


def process_weld(tmp: Path, duration_s: float, rate_hz: float, composed: bool, recorder_apart: bool = False,
                 timeout_s: float = 600.0) -> dict:
    """One lockstep weld with the recorder, started as make sim starts it (wmm_sim.composed.deploy):
    composed with the recorder inside or as a process of its own, or one process per node."""
    from wmm_sim.composed import deploy
    from wmm_sim.graph import SimOptions, sim_graph
    from wmm_sim.process_graph import RosGraph
    tag = f'p-{time.monotonic_ns()}'
    opts = SimOptions(duration_s=duration_s, control_rate_hz=rate_hz, stats_path=str(tmp / f'stats-{tag}.json'),
                      bag_dir=str(tmp / f'bag-{tag}'))
    launch = deploy(sim_graph(opts), composed, recorder_apart=recorder_apart)
    with RosGraph(tmp / f'logs-{tag}') as graph:
        procs = [graph.start(s.package, s.executable, name=s.name, params=s.parameters, params_files=s.params_files,
                             remaps=s.remaps, extra_args=s.arguments, label=s.name or s.executable) for s in launch]
        procs[0].wait(timeout_s)
        if procs[0].popen.returncode != 0:
            raise RuntimeError(f'the weld exited with {procs[0].popen.returncode}\n' + graph.report(20))
    return json.loads((tmp / f'stats-{tag}.json').read_text())


def make_sim_default(tmp: Path, args=(), timeout_s: float = 900.0) -> dict:
    """``make sim`` as the README runs it (run_sim with no options: the weld cycle, composed with the
    weld supervisor, the recorder, one Weld goal of 0.35 m): its metrics' real-time factor (sim time
    over the sim's wall time from t_0) and the whole command's wall time (start-up and report too)."""
    import subprocess
    out = tmp / ('make-sim-default' + ''.join(args).replace('-', '_'))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, '-m', 'wmm_sim.run_sim', '--out', str(out), *args], capture_output=True,
                          text=True, timeout=timeout_s)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f'make sim default exited {proc.returncode}: {proc.stdout[-2000:]}{proc.stderr[-2000:]}')
    m = json.loads(((out / 'latest').resolve() / 'metrics.json').read_text())
    st = m.get('sim_stats') or {}
    return {'args': list(args), 'real_time_factor': m['real_time_factor'], 'sim_time_s': m['sim_time_s'],
            # the sim holds at t_1 until the operator's goal executes: that wait is in the RTF's wall time
            'held_wall_s': st.get('held_wall_s'), 'stepping_real_time_factor': st.get('stepping_real_time_factor'),
            'sim_wall_time_s': m['wall_time_s'], 'command_wall_time_s': wall,
            'outcome': (m.get('weld') or {}).get('outcome'), 'cycle': m.get('cycle')}


PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
GOAL_WAIT_RUNS = 5


def stock_announcements_profile(tmp: Path) -> Path:
    """The repo's loopback Fast DDS profile without its <discovery_config> (Fast DDS's default participant
    announcements: 5 initial ones, then one every 3 s): the baseline of :func:`goal_accept_wait`."""
    import re
    from wmm_sim.dds_isolation import profile_path
    text = profile_path().read_text()
    stock, n = re.subn(r'\s*<!--[^>]*?announcements.*?-->\s*<discovery_config>.*?</discovery_config>', '',
                       text, flags=re.S)
    if n != 1:
        stock, n = re.subn(r'\s*<discovery_config>.*?</discovery_config>', '', text, flags=re.S)
    if n != 1:
        raise RuntimeError('the loopback profile has no <discovery_config> to take out')
    path = tmp / 'fastdds_stock_announcements.xml'
    path.write_text(stock)
    return path


def goal_accept_wait(tmp: Path, profile: Path, runs: int = GOAL_WAIT_RUNS) -> dict:
    """The start of make sim's weld, as run_sim does it, with the Fast DDS profile ``profile`` in this
    process and the composed one: this process's node and run_sim's operator first, then the composed
    process (weld cycle); per run the wall time from starting the composed process to the Weld goal
    accepted. The lockstep sim holds at t_1 meanwhile: what varies is how soon the operator's action
    client discovers the composed process's action server."""
    import types
    import rclpy
    from wmm_sim.composed import deploy
    from wmm_sim.graph import SimOptions, sim_graph
    from wmm_sim.process_graph import RosGraph
    from unittest import mock
    from rclpy.executors import SingleThreadedExecutor
    from wmm_sim.run_sim import DEFAULT_LENGTH_M, _Operator
    waits = []
    with mock.patch.dict(os.environ, {k: str(profile) for k in PROFILE_VARS}):
        for i in range(runs):
            tag = f'goal-{profile.stem}-{i}-{time.monotonic_ns()}'
            rclpy.init()
            # an executor of this run's own, shut down before the node is destroyed: after the goal
            # response (a waitable) rclpy 7.1 keeps the node's handles, and the next run would meet this
            # run's operator still in the graph (see wmm_sim.composed.ComposedGraph.destroy)
            executor = SingleThreadedExecutor()
            node = None
            try:
                node = rclpy.create_node('wmm_run_sim')
                executor.add_node(node)
                op = _Operator(node, types.SimpleNamespace(speed=0.0, length=DEFAULT_LENGTH_M, schedule=''), out=lambda *_: None)
                spec, = deploy(sim_graph(SimOptions(cycle='weld', bag_dir=str(tmp / f'bag-{tag}'))), composed=True)
                with RosGraph(tmp / f'logs-{tag}') as graph:
                    t0 = time.monotonic()
                    proc = graph.start_spec(spec, label='composed')
                    spin = lambda dt: executor.spin_once(timeout_sec=dt)  # noqa: E731
                    while op.handle is None:
                        if not proc.alive() or time.monotonic() - t0 > 60 or not op.step(spin):
                            raise RuntimeError('the goal was not accepted\n' + graph.report(20))
                        spin(0.01)
                    waits.append(time.monotonic() - t0)
            finally:
                executor.shutdown(timeout_sec=0)
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
    return {'profile': profile.name, 'start_to_accepted_s': waits, 'median_s': statistics.median(waits),
            'max_s': max(waits)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True, help='JSON output path')
    ap.add_argument('--quick', action='store_true', help='short runs')
    ap.add_argument('--duration', type=float, default=20.0, help='sim seconds of the 100 Hz welds (500 Hz: a quarter)')
    ap.add_argument('--recorder-duration', type=float, default=60.0, help="sim seconds of the make sim default run")
    ap.add_argument('--floor-steps', type=int, default=3000)
    ap.add_argument('--skip-dds-floor', action='store_true', help='no three-process floor')
    a = ap.parse_args(argv)
    from wmm_sim.dds_isolation import apply_local_dds_env
    apply_local_dds_env()
    ls = 4.0 if a.quick else a.duration
    reps = 1 if a.quick else 2
    reps_100 = 1 if a.quick else 5
    floor_steps = 500 if a.quick else a.floor_steps
    out = {'composed_floor': {}, 'composed_lockstep': {}, 'load_average_at_start': os.getloadavg()}
    if not a.skip_dds_floor:
        from bench_dds_floor import measure
        f = measure('contract', floor_steps, 'events', 'reliable')
        out['dds_floor_rtf'] = f['rtf_at_100hz']
        out['dds_floor'] = f
        print(f'three-process floor (contract)     : {f["rtf_at_100hz"]:6.2f}x at 100 Hz, '
              f'{1e3 / (100 * f["rtf_at_100hz"]):.3f} ms per step', flush=True)
    for loop in FLOOR_LOOPS + BUS_LOOPS:
        f = out['composed_floor'][loop] = composed_floor(loop, floor_steps)
        print(f'composed floor, {loop:7s}            : {f["rtf_at_100hz"]:6.2f}x at 100 Hz, '
              f'{f["per_step_ms"]:.3f} ms per step', flush=True)
    out['composed_floor_rtf'] = out['composed_floor']['wait']['rtf_at_100hz']
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        from wmm_sim.composed import DEFAULT_LOOP
        # the default loop (the in-process bus) and, as its baseline in this run, every message through DDS,
        # interleaved run by run (the machine's speed drifts by 10-20 % within minutes); the 100 Hz figure
        # is the issue's target: more runs for its median
        for rate, dur, n in (('100', ls, reps_100), ('500', ls / 4, reps)):
            by_loop = {loop: [] for loop in COMPOSED_LOOPS}
            for _ in range(n):
                for loop in COMPOSED_LOOPS:
                    by_loop[loop].append(composed_weld(tmp, dur, float(rate), loop=loop))
            for loop, runs in by_loop.items():
                key = 'composed_lockstep' if loop == DEFAULT_LOOP else f'composed_lockstep_{loop}'
                out.setdefault(key, {})
                rtfs = [r['real_time_factor'] for r in runs]
                cpu_rtf = [r['cpu_bound_rtf'] for r in runs]
                out[key][rate] = {'loop': loop, 'median': statistics.median(rtfs), 'runs': rtfs, 'sim_time_s': dur,
                                  'cpu_ms_per_step': statistics.median(r['cpu_ms_per_step'] for r in runs),
                                  'cpu_bound_rtf': statistics.median(cpu_rtf),
                                  'stalls': sum(r['stalls'] for r in runs),
                                  'round_trip_ms': runs[-1]['lockstep_round_trip']}
                print(f'composed graph {rate:>4} Hz, loop {loop}, no recorder: RTF {statistics.median(rtfs):6.2f} '
                      f'{rtfs}; CPU {out[key][rate]["cpu_ms_per_step"]:.3f} ms per step = '
                      f'{statistics.median(cpu_rtf):.1f}x on a free core', flush=True)
        out['composed_lockstep_rtf'] = out['composed_lockstep']['100']['median']
        rd = 4.0 if a.quick else a.recorder_duration
        for loop in COMPOSED_LOOPS:
            key = 'composed_with_recorder' if loop == DEFAULT_LOOP else f'composed_with_recorder_{loop}'
            r = composed_weld(tmp, rd, 100.0, recorder=True, loop=loop)
            out[key] = {'loop': loop, '100': r['real_time_factor'], 'sim_time_s': rd, 'stalls': r['stalls'],
                        'cpu_ms_per_step': r['cpu_ms_per_step'], 'cpu_bound_rtf': r['cpu_bound_rtf']}
            print(f'composed graph  100 Hz, loop {loop}, + recorder ({rd:g} s, --cycle none): RTF '
                  f'{r["real_time_factor"]:6.2f}; CPU {r["cpu_ms_per_step"]:.3f} ms per step = '
                  f'{r["cpu_bound_rtf"]:.1f}x on a free core', flush=True)
        if not a.quick:
            for loop in COMPOSED_LOOPS:
                key = 'make_sim_default' if loop == DEFAULT_LOOP else f'make_sim_{loop}'
                # the default MAKE_SIM_RUNS times: its runs spread with the machine's load
                runs = [make_sim_default(tmp, () if loop == DEFAULT_LOOP else ('--loop', loop))
                        for _ in range(MAKE_SIM_RUNS if loop == DEFAULT_LOOP else 1)]
                d = out[key] = dict(sorted(runs, key=lambda x: x['real_time_factor'])[len(runs) // 2])
                d['runs'] = [{k: x[k] for k in ('real_time_factor', 'held_wall_s', 'stepping_real_time_factor')}
                             for x in runs]
                print(f'make sim {"default" if loop == DEFAULT_LOOP else "--loop " + loop} (weld cycle, composed + '
                      f'supervisor + recorder): RTF {d["real_time_factor"]:6.2f} ({d["sim_time_s"]:.1f} s sim in '
                      f'{d["sim_wall_time_s"]:.1f} s, {d["held_wall_s"] or 0:.1f} s of it held for the goal: '
                      f'{d["stepping_real_time_factor"] or 0:.2f}x stepping; the command '
                      f'{d["command_wall_time_s"]:.1f} s, {d["outcome"]})', flush=True)
        # the repo profile's participant announcements against Fast DDS's defaults, alternating
        from wmm_sim.dds_isolation import profile_path
        stock = stock_announcements_profile(tmp)
        n = 2 if a.quick else GOAL_WAIT_RUNS
        per = {'repo': [], 'stock': []}
        for _ in range(n):
            for key, prof in (('stock', stock), ('repo', profile_path())):
                per[key] += goal_accept_wait(tmp, prof, 1)['start_to_accepted_s']
        out['goal_accept_wait_s'] = {k: {'runs': v, 'median': statistics.median(v), 'max': max(v)} for k, v in per.items()}
        print('make sim weld start -> goal accepted [s]: ' + '; '.join(
            f"{k} announcements median {d['median']:.2f}, max {d['max']:.2f} ({', '.join(f'{x:.2f}' for x in d['runs'])})"
            for k, d in out['goal_accept_wait_s'].items()), flush=True)
        # where the recorder pays: inside the composed process (make sim's default) or beside it
        out['recorder_placement_rtf'] = {}
        for key, composed, apart in (('composed_recorder_inside', True, False),
                                     ('composed_recorder_process', True, True), ('processes', False, False)):
            st = process_weld(tmp, ls, 100.0, composed, apart)
            out['recorder_placement_rtf'][key] = st['real_time_factor']
            print(f'100 Hz + recorder, {key:26s}: RTF {st["real_time_factor"]:6.2f}', flush=True)
        for loop in COMPOSED_LOOPS:
            suffix = '' if loop == DEFAULT_LOOP else f'_{loop}'
            acc = composed_weld(tmp, ls, 100.0, loop=loop, account=True)['accounting']
            out[f'step_accounting{suffix}_us'] = acc
            print(f'accounting of a 100 Hz composed step, loop {loop} [us]: ' + ', '.join(
                f'{k} {v:.1f}' for k, v in acc.items() if isinstance(v, float)), flush=True)
            acc = composed_weld(tmp, ls, 100.0, recorder=True, loop=loop, account=True)['accounting']
            out[f'step_accounting_with_recorder{suffix}_us'] = acc
            print('... with the recorder [us]: ' + ', '.join(
                f'{k} {v:.1f}' for k, v in acc.items() if isinstance(v, float)), flush=True)
        # make sim's own step: the weld cycle (supervisor + operator's goal) and the recorder, default loop
        from wmm_sim.run_sim import DEFAULT_LENGTH_M
        weld_s, weld_m = (10.0, 0.03) if a.quick else (60.0, DEFAULT_LENGTH_M)
        st = composed_weld(tmp, weld_s, 100.0, recorder=True, account=True, weld_length_m=weld_m)
        out['step_accounting_weld_cycle_us'] = acc = st['accounting']
        print('accounting of a make sim step (weld cycle + recorder, loop bus) [us]: ' + ', '.join(
            f'{k} {v:.1f}' for k, v in acc.items() if isinstance(v, float)), flush=True)
        # the same weld in this process, not instrumented, with and without the recorder: its share
        out['weld_cycle_stepping_rtf'] = {}
        for rec in (True, False):
            st = composed_weld(tmp, weld_s, 100.0, recorder=rec, weld_length_m=weld_m)
            out['weld_cycle_stepping_rtf']['recorder' if rec else 'no_recorder'] = st['stepping_real_time_factor']
        print('weld cycle in this process, stepping RTF: ' + ', '.join(
            f'{k} {v:.2f}x' for k, v in out['weld_cycle_stepping_rtf'].items()), flush=True)
        # where the recorder's bag writing runs: in this process (BagWriter) or in a child process
        # (wmm_sim.bag.writer_process, the composed default), interleaved pair by pair
        by = {'in_process': [], 'child_process': []}
        for _ in range(1 if a.quick else WRITER_PAIRS):
            for key, wp in (('in_process', False), ('child_process', True)):
                st = composed_weld(tmp, weld_s, 100.0, recorder=True, weld_length_m=weld_m, writer_process=wp)
                by[key].append(st['stepping_real_time_factor'])
        out['weld_cycle_writer_rtf'] = {k: {'median': statistics.median(v), 'runs': v} for k, v in by.items()}
        print('weld cycle in this process, stepping RTF, the bag written ' + '; '.join(
            f'{k.replace("_", " ")}: median {d["median"]:.2f}x {[round(x, 2) for x in d["runs"]]}'
            for k, d in out['weld_cycle_writer_rtf'].items()), flush=True)
    out['notes'] = ('composed_floor: the contract step pattern, three rclpy nodes in one process, per loop '
                    '(single/events: that rclpy executor spins all three; wait: one wait set, callbacks run '
                    'directly; bus_*: every delivery a Python call through a queue, no DDS). composed_lockstep: '
                    'wmm_sim.composed with its default loop (bus: wmm_sim.inprocess_bus), sim + 2 controllers; '
                    '*_wait: the same with every message through DDS (loop wait, the default before the bus), '
                    'run by run interleaved with it (5 runs each at 100 Hz, 2 at 500 Hz); '
                    'composed_with_recorder: + the recorder in the process (--cycle none); make_sim_default: make sim, '
                    f'the weld cycle with the supervisor composed too (median of {MAKE_SIM_RUNS}, each in runs); '
                    'step_accounting_weld_cycle_us: a make sim step (weld cycle, recorder) in this process, '
                    'the goal sent by run_sim\'s operator as a node of it; the hold at t_1 is not in it.')
    out['load_average_at_end'] = os.getloadavg()
    Path(a.out).write_text(json.dumps(out, indent=2) + '\n')
    print(f'bench_composed: {a.out} (load average {out["load_average_at_start"][0]:.1f} at the start, '
          f'{out["load_average_at_end"][0]:.1f} at the end, {os.cpu_count()} cores)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
