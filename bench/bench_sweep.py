#!/usr/bin/env python3
"""Benchmark ``make sim --sweep``: the same sweep of weld cycles on every core and on one core.

The sweep is wmm_sim.sweep's QUICK_AXES matrix with two sensor models and two control rates (16 welds
of the weld cycle in-process, make sim's 0.35 m each, about 52 s of sim time; ``--quick``: QUICK_AXES'
4 welds of 0.03 m) through ``wmm_sim.sweep.run_cases``: once with a process pool of every core this
process may use, once with a pool of one worker (the same code path, so the ratio is the pool's gain),
in interleaved pairs. Prints the wall times and writes JSON to --out: sweep_wall_s {all_cores, one_core
(medians), jobs, cases, speedup = one_core / all_cores, pairs}. Also checks that both give the same
verdicts (a sweep that is faster but different is no gain).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time


def timed(cases, jobs: int):
    from wmm_sim.sweep import run_cases
    t0 = time.monotonic()
    results = run_cases(cases, jobs=jobs)
    return time.monotonic() - t0, results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True)
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--pairs', type=int, default=2)
    a = ap.parse_args(argv)
    from wmm_sim.sweep import QUICK_AXES, default_jobs, make_cases
    axes = QUICK_AXES if a.quick else dict(QUICK_AXES, sensors=('quantised', 'delayed'), rate_hz=(50.0, 100.0))
    cases = make_cases(axes, length_m=0.03 if a.quick else 0.35)
    jobs = default_jobs()
    pairs = []
    for k in range(1 if a.quick else a.pairs):
        wall_all, res_all = timed(cases, jobs)
        wall_one, res_one = timed(cases, 1)
        same = [(r['name'], r['code'], r.get('figures')) for r in res_all] == \
               [(r['name'], r['code'], r.get('figures')) for r in res_one]
        pairs.append({'all_cores_s': wall_all, 'one_core_s': wall_one, 'same_results': same,
                      'codes': [r['code'] for r in res_all]})
        print(f'bench_sweep: pair {k + 1}: {len(cases)} welds, {jobs} workers {wall_all:.1f} s, '
              f'1 worker {wall_one:.1f} s, same results {same}', flush=True)
    a_all = statistics.median(p['all_cores_s'] for p in pairs)
    a_one = statistics.median(p['one_core_s'] for p in pairs)
    out = {'sweep_wall_s': {'all_cores': a_all, 'one_core': a_one, 'jobs': jobs, 'cases': len(cases),
                            'speedup': a_one / a_all if a_all > 0 else None, 'pairs': pairs,
                            'same_results': all(p['same_results'] for p in pairs)},
           'notes': f'make sim --sweep: {len(cases)} weld cycles in-process, a process pool of '
                    f'{jobs} workers against one worker, {len(pairs)} interleaved pair(s)'}
    with open(a.out, 'w') as f:
        json.dump(out, f, indent=2)
    print(f'bench_sweep: {len(cases)} welds: {a_all:.1f} s on {jobs} workers, {a_one:.1f} s on one '
          f'({a_one / a_all:.2f}x)')
    return 0 if out['sweep_wall_s']['same_results'] else 1


if __name__ == '__main__':
    sys.exit(main())
