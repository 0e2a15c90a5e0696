#!/usr/bin/env python3
"""Benchmark of the whole sim graph (separate processes, as make sim runs it). Not a test: prints numbers.

- the DDS floor of a lockstep step (bench_dds_floor.py: the same message pattern with no work);
- lockstep real-time factor at 100 and 500 Hz (sim + both controllers, no recorder; one 100 Hz run
  with the recorder as well);
- real time at 100/200/500 Hz, per controller executor (events | single): latency from the sim's
  sensor publication to each command's arrival at the sim (p50/p99/max; with ``trigger: timer`` it
  includes the wait for the controller's next tick), missed periods, CPU per process (% of one core).

    scripts/localnet.sh python bench/bench_graph.py --out /tmp/graph.json [--quick]

Run it through scripts/localnet.sh (make bench does): DDS stays on loopback, on a claimed domain.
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

from bench_common import cpu_seconds

def run_graph(opts, tmp: Path, timeout_s: float) -> dict:
    """Start the graph, wait for the sim to finish; the sim's stats + CPU % of every process."""
    from wmm_sim.process_graph import RosGraph
    from wmm_sim.graph import sim_graph
    specs = sim_graph(opts)
    graph = RosGraph(tmp / 'logs')
    procs = {}
    try:
        for s in specs:
            procs[s.name] = graph.start(s.package, s.executable, name=s.name, params=s.parameters,
                                        params_files=s.params_files, remaps=s.remaps, extra_args=s.arguments)
        sim = procs[specs[0].name]
        first, last = {}, {}
        t_first = None
        deadline = time.monotonic() + timeout_s
        while sim.alive() and time.monotonic() < deadline:
            now = time.monotonic()
            for name, p in procs.items():
                c = cpu_seconds(p.pid)
                if c is not None:
                    first.setdefault(name, (now, c))
                    last[name] = (now, c)
            t_first = t_first or now
            time.sleep(0.25)
        if sim.alive():
            raise RuntimeError(f'the sim did not finish within {timeout_s:.0f} s\n' + graph.report(20))
        if sim.popen.returncode != 0:
            raise RuntimeError(f'the sim exited with {sim.popen.returncode}\n' + graph.report(20))
    finally:
        graph.stop_all(timeout=5)
    stats = json.loads(Path(opts.stats_path).read_text())
    cpu = {}
    for name in last:
        (t0, c0), (t1, c1) = first[name], last[name]
        if t1 > t0:
            cpu[name] = round(100.0 * (c1 - c0) / (t1 - t0), 1)
    stats['cpu_percent'] = cpu
    return stats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True, help='JSON output path')
    ap.add_argument('--quick', action='store_true', help='short runs (smoke test: 3 s real time, 4 s / 1 s lockstep)')
    ap.add_argument('--rt-duration', type=float, default=60.0,
                    help='seconds of each real-time run (per rate and executor; issue: 60 s)')
    ap.add_argument('--lockstep-duration', type=float, default=20.0,
                    help='simulated seconds of the 100 Hz lockstep runs (500 Hz: a quarter of it)')
    ap.add_argument('--rates', default='100,200,500', help='real-time control rates [Hz], comma-separated')
    a = ap.parse_args(argv)

    from wmm_sim.dds_isolation import apply_local_dds_env
    from wmm_sim.graph import SimOptions
    domain = apply_local_dds_env()
    rt_duration = 3.0 if a.quick else a.rt_duration
    ls = 4.0 if a.quick else a.lockstep_duration
    lockstep_cases = {'100': ls, '500': ls / 4.0}
    rt_rates = [r.strip() for r in a.rates.split(',') if r.strip()]
    out = {'lockstep_rtf': {}, 'realtime': {}, 'executor_choice': 'events', 'ros_domain_id': domain}
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        n = 0

        def opts(**kw):
            nonlocal n
            n += 1
            return SimOptions(stats_path=str(tmp / f'stats{n}.json'), **kw)

        # the ceiling first, in the same run: the lockstep message pattern with no work in it
        from bench_dds_floor import FLOOR_CASES, measure as measure_floor
        out['dds_floor'] = {}
        for key, pattern, qos in FLOOR_CASES:
            f = out['dds_floor'][key] = measure_floor(pattern, 500 if a.quick else 3000, qos=qos)
            print(f'DDS floor {key:20s}: {f["rtf_at_100hz"]:6.2f}x real time at 100 Hz, round trip p50 '
                  f'{f["round_trip_p50_ms"]:.3f} ms', flush=True)
        for rate, duration in lockstep_cases.items():
            reps = []
            for _ in range(1 if a.quick else 2):
                st = run_graph(opts(duration_s=duration, control_rate_hz=float(rate)), tmp, 600)
                reps.append(st)
            rtfs = [r['real_time_factor'] for r in reps]
            out['lockstep_rtf'][rate] = {
                'median': statistics.median(rtfs), 'runs': rtfs, 'sim_time_s': duration,
                'round_trip_ms': reps[-1]['lockstep_round_trip'], 'cpu_percent': reps[-1]['cpu_percent'],
                'stalls': sum(r['stalls'] for r in reps)}
            print(f'lockstep {rate:>4} Hz: RTF {statistics.median(rtfs):6.2f}  round trip '
                  f'p50 {reps[-1]["lockstep_round_trip"]["p50_ms"]:.2f} ms  cpu {reps[-1]["cpu_percent"]}',
                  flush=True)
        out['lockstep_rtf_by_sim_executor'] = {}
        for ex in ('events', 'single'):
            st = run_graph(opts(duration_s=lockstep_cases['100'], control_rate_hz=100.0, executor=ex), tmp, 600)
            out['lockstep_rtf_by_sim_executor'][ex] = st['real_time_factor']
            print(f'lockstep  100 Hz, sim executor {ex}: RTF {st["real_time_factor"]:.2f}', flush=True)
        st = run_graph(opts(duration_s=lockstep_cases['100'], control_rate_hz=100.0, bag_dir=str(tmp / 'bag')),
                       tmp, 600)
        out['lockstep_rtf_with_recorder'] = {'100': st['real_time_factor'], 'cpu_percent': st['cpu_percent']}
        print(f'lockstep  100 Hz + recorder: RTF {st["real_time_factor"]:.2f}', flush=True)

        for rate in rt_rates:
            out['realtime'][rate] = {}
            for ex in ('events', 'single'):
                st = run_graph(opts(duration_s=rt_duration, control_rate_hz=float(rate), realtime=True,
                                    controller_executor=ex), tmp, 120 + 3 * rt_duration)
                lat = st['command_latency']
                out['realtime'][rate][ex] = {
                    'latency_ms': {'p50': lat['p50_ms'], 'p99': lat['p99_ms'], 'max': lat['max_ms'], 'n': lat['n']},
                    'missed_periods': st['missed_periods'], 'cpu_percent': st['cpu_percent'],
                    'real_time_factor': st['real_time_factor'], 'duration_s': rt_duration}
                print(f'realtime {rate:>4} Hz {ex:6s}: latency p50 {lat["p50_ms"]:.2f} p99 {lat["p99_ms"]:.2f} '
                      f'max {lat["max_ms"]:.2f} ms, missed {st["missed_periods"]}, cpu {st["cpu_percent"]}',
                      flush=True)
    out['notes'] = ('dds_floor: bench_dds_floor.py (3 processes, the topics of a lockstep step, no work: the '
                    'ceiling of lockstep_rtf on this machine); lockstep_rtf: sim + 2 controllers (separate processes, default executors: sim single, '
                    'controllers events); realtime latency = sim sensor publication -> command arrival at the sim, '
                    'which with trigger: timer includes up to one control period of waiting for the '
                    "controller's tick; cpu_percent = % of one core per process.")
    Path(a.out).write_text(json.dumps(out, indent=2) + '\n')
    print(f'bench_graph: {a.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
