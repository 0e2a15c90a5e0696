#!/usr/bin/env python3
"""Does the composed lockstep loop ever stall? Runs N consecutive short composed welds (wmm_sim.composed,
sim + both controllers in this process) and counts, per weld, the sim's stalls (a step waiting longer
than ``--stall-s`` wall for its commands), re-sent sensor sets, welds that did not finish (watchdog)
and the slowest step.

    scripts/localnet.sh python bench/bench_composed_stalls.py --welds 100 --out /tmp/stalls.json [--loop bus]

``--loop wait``: every message through DDS with one wait set (the default before the in-process bus);
``--loop events|single``: that rclpy executor spinning the three nodes (the comparison behind the choice
of a wait set: doc/ARCHITECTURE.md "Composed lockstep").
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from bench_common import composed_weld


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True, help='JSON output path')
    ap.add_argument('--welds', type=int, default=100)
    ap.add_argument('--duration', type=float, default=1.0, help='sim seconds of each weld (100 Hz)')
    from wmm_sim.composed import DEFAULT_LOOP, LOOPS
    ap.add_argument('--loop', choices=LOOPS, default=DEFAULT_LOOP, help=f'default {DEFAULT_LOOP}, the default of make sim')
    ap.add_argument('--stall-s', type=float, default=0.5, help='a step waiting this long (wall) is a stall')
    ap.add_argument('--deadline-s', type=float, default=60.0, help='a weld not done after this (wall) hung')
    ap.add_argument('--quick', action='store_true', help='10 welds')
    a = ap.parse_args(argv)
    from wmm_sim.dds_isolation import apply_local_dds_env
    from wmm_sim.seams import SEAMS
    apply_local_dds_env()
    n = 10 if a.quick else a.welds
    seams = sorted(SEAMS)
    rows = []
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmpd:
        for i in range(n):
            seam = seams[i % len(seams)]
            st = composed_weld(Path(tmpd), a.duration, 100.0, loop=a.loop, seam=seam, stall_warn_s=a.stall_s,
                               deadline_s=a.deadline_s)
            rt = st['lockstep_round_trip']
            row = {'weld': i, 'seam': seam, 'completed': st['completed'], 'hung': st['hung'], 'stalls': st['stalls'],
                   'resends': st['resends'], 'steps': st['steps'], 'rtf': st['real_time_factor'],
                   'max_step_ms': rt['max_ms'], 'p50_step_ms': rt['p50_ms']}
            rows.append(row)
            bad = row['hung'] or row['stalls'] or row['resends'] or not row['completed']
            print(f'weld {i:3d} {seam:16s}: {"STALL " if bad else "ok    "} steps {row["steps"]}, stalls '
                  f'{row["stalls"]}, resends {row["resends"]}, slowest step {row["max_step_ms"] or 0:.1f} ms, RTF '
                  f'{row["rtf"] or 0:.1f}', flush=True)
    summary = {'loop': a.loop, 'welds': n, 'sim_s_each': a.duration, 'stall_threshold_s': a.stall_s,
               'stalled_welds': sum(1 for r in rows if r['stalls'] or r['hung'] or r['resends'] or not r['completed']),
               'stalls': sum(r['stalls'] for r in rows), 'hung': sum(1 for r in rows if r['hung']),
               'resends': sum(r['resends'] for r in rows),
               'slowest_step_ms': max((r['max_step_ms'] or 0) for r in rows), 'wall_s': time.monotonic() - t0}
    print(f'bench_composed_stalls ({a.loop}): {n} welds, {summary["stalled_welds"]} with a stall/hang/resend, '
          f'slowest step {summary["slowest_step_ms"]:.1f} ms, {summary["wall_s"]:.0f} s', flush=True)
    Path(a.out).write_text(json.dumps({'summary': summary, 'welds': rows}, indent=2) + '\n')
    return 1 if summary['stalled_welds'] else 0


if __name__ == '__main__':
    sys.exit(main())
