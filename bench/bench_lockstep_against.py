#!/usr/bin/env python3
"""The per-process lockstep graph against its own floor, this tree and an older revision, in one run.

Issue 15's target for the per-process deployment is "no slower than today against its own floor": the
ratio of the lockstep graph (sim + both controllers, one process each, 100 Hz, no recorder; what
bench_graph's ``lockstep_rtf`` runs) to the three-process DDS floor of the same moment (bench_dds_floor,
the contract pattern). "Today" is the code of the day the issue was filed, ``BASELINE_REV``; the
figures of that day came from another machine, so they are measured again here, beside this tree's:

    per pair: floor, graph of revision A (BASELINE_REV), graph of the working tree B (A/B order
    alternating pair by pair), each graph run in a fresh process tree with the same measuring code
    (bench_graph.run_graph) and the revision's own nodes (bench_common.revision_pythonpath).

Reported: each run's RTF, A/floor and B/floor per pair, and B/A per pair (the figure: its median; the
floor cancels out of it, so it does not depend on which floor run is beside it).

    scripts/localnet.sh python bench/bench_lockstep_against.py --out /tmp/ab.json [--rev f00e035] \\
        [--pairs 5] [--duration 20] [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_common import ISSUE15_DAY_REV as BASELINE_REV  # noqa: E402


def run_child(pythonpath: str, duration_s: float, out: Path) -> dict:
    """One lockstep graph at 100 Hz (the nodes of PYTHONPATH's packages) in a fresh process; its stats."""
    env = dict(os.environ, PYTHONPATH=pythonpath)
    p = subprocess.run([sys.executable, str(Path(__file__).resolve()), '--child', str(out), '--duration',
                        str(duration_s)], env=env, capture_output=True, text=True, timeout=900)
    if p.returncode != 0 or not out.is_file():
        raise RuntimeError(f'lockstep graph exited {p.returncode}:\n{p.stdout[-2000:]}{p.stderr[-3000:]}')
    return json.loads(out.read_text())


def child(out: str, duration_s: float) -> int:
    """In the child: bench_graph.run_graph of this tree (the measuring code) over the graph of whichever
    wmm_sim PYTHONPATH imports (the revision's: its sim_graph, its nodes; revision_pythonpath checked that
    this PYTHONPATH imports every package from the revision's worktree)."""
    from bench_graph import run_graph
    from wmm_sim.dds_isolation import apply_local_dds_env
    from wmm_sim.graph import SimOptions
    apply_local_dds_env()
    with tempfile.TemporaryDirectory() as tmp:
        st = run_graph(SimOptions(stats_path=str(Path(tmp) / 'stats.json'), duration_s=duration_s,
                                  control_rate_hz=100.0), Path(tmp), 600)
    Path(out).write_text(json.dumps(st))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', help='JSON output path')
    ap.add_argument('--rev', default=BASELINE_REV, help=f'revision A (default {BASELINE_REV}, issue 15\'s day)')
    ap.add_argument('--pairs', type=int, default=5)
    ap.add_argument('--duration', type=float, default=20.0, help='simulated seconds of each graph run')
    ap.add_argument('--quick', action='store_true', help='one pair of 4 s runs (smoke test)')
    ap.add_argument('--child', metavar='OUT', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        return child(a.child, a.duration)
    if not a.out:
        ap.error('--out is required')
    if a.pairs < 1:
        ap.error('--pairs must be >= 1')
    pairs, duration = (1, 4.0) if a.quick else (a.pairs, a.duration)
    from bench_common import revision_pythonpath
    from bench_dds_floor import measure as measure_floor
    from wmm_sim.dds_isolation import apply_local_dds_env
    apply_local_dds_env()
    base = os.environ.get('PYTHONPATH', '')
    rows = []
    try:
        with revision_pythonpath(a.rev) as (rev, path_a), tempfile.TemporaryDirectory() as tmp:
            for k in range(pairs):
                floor = measure_floor('contract', 500 if a.quick else 3000)['rtf_at_100hz']
                order = (('A', path_a), ('B', base)) if k % 2 == 0 else (('B', base), ('A', path_a))
                got = {}
                for tag, path in order:
                    st = run_child(path, duration, Path(tmp) / f'{tag}{k}.json')
                    if st.get('stalls'):
                        raise RuntimeError(f'{tag} stalled {st["stalls"]} times: not a speed figure')
                    got[tag] = st
                ra, rb = got['A']['real_time_factor'], got['B']['real_time_factor']
                rows.append({'floor': floor, 'a': ra, 'b': rb, 'a_of_floor': ra / floor, 'b_of_floor': rb / floor,
                             'b_over_a': rb / ra, 'order': ''.join(t for t, _ in order),
                             'cpu_percent': {'a': got['A']['cpu_percent'], 'b': got['B']['cpu_percent']}})
                print(f'pair {k + 1}: floor {floor:.2f}x, A ({rev}) {ra:.2f}x ({100 * ra / floor:.0f} %), '
                      f'B (this tree) {rb:.2f}x ({100 * rb / floor:.0f} %), B/A {rb / ra:.3f}', flush=True)
    except ValueError as exc:
        print(f'bench_lockstep_against: {exc}', file=sys.stderr)
        return 2
    med = lambda key: statistics.median(r[key] for r in rows)  # noqa: E731
    res = {'rev': rev, 'pairs': rows, 'duration_s': duration, 'rate_hz': 100.0,
           'floor_median': med('floor'), 'a_median': med('a'), 'b_median': med('b'),
           'a_of_floor_median': med('a_of_floor'), 'b_of_floor_median': med('b_of_floor'),
           'b_over_a_median': med('b_over_a'), 'b_over_a_min': min(r['b_over_a'] for r in rows),
           'b_over_a_max': max(r['b_over_a'] for r in rows),
           'notes': f'per-process lockstep graph at 100 Hz (sim + 2 controllers, no recorder), {duration:g} s of sim, '
                    f'revision A = {rev} against this tree B, each beside a three-process floor (bench_dds_floor '
                    'contract) of the same pair'}
    print(f'bench_lockstep_against: of the floor: A {100 * res["a_of_floor_median"]:.0f} %, B '
          f'{100 * res["b_of_floor_median"]:.0f} % (medians); B/A median {res["b_over_a_median"]:.3f} '
          f'({res["b_over_a_min"]:.3f} .. {res["b_over_a_max"]:.3f}) over {len(rows)} pairs', flush=True)
    Path(a.out).write_text(json.dumps(res, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
