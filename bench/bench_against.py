#!/usr/bin/env python3
"""A/B of ``make sim`` against another revision of the repo, in interleaved pairs on this machine.

This machine's speed moves by 1.5-2x within minutes (the same code's make sim: 8.7 to 17.4x in one
bench run), so a change's effect is measured as pairs: run_sim of revision ``--rev`` (A), then of the
working tree (B), again and again, each in a fresh process; the figure is the median of the per-pair
ratios B/A. A runs from a temporary git worktree of ``--rev`` whose three Python packages are put
first on PYTHONPATH (the nodes run from the workspace's entry points, which import them from there);
the revision's interfaces (wmm_msgs) must be the workspace's or prefixes of them, since they are compiled into
the workspace once (bench_common.revision_pythonpath).

    scripts/localnet.sh python bench/bench_against.py --rev 4fe16b4 [--pairs 5] [--out ab.json] \\
        [-- --processes --cycle none --duration 20]

Arguments after ``--`` go to run_sim (default: none, make sim's own run). Through scripts/localnet.sh.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
COMPLETED = re.compile(r'run_sim: completed: .*real-time factor ([0-9.]+)')


def run_sim(pythonpath: str, out: Path, args) -> float:
    """One run_sim in a fresh process; its real-time factor (raises when it did not complete)."""
    env = dict(os.environ, PYTHONPATH=pythonpath)
    p = subprocess.run([sys.executable, '-m', 'wmm_sim.run_sim', '--out', str(out), *args], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=900)
    m = COMPLETED.search(p.stdout)
    if p.returncode != 0 or m is None:
        raise RuntimeError(f'run_sim exited {p.returncode} without completing:\n{p.stdout[-2000:]}{p.stderr[-2000:]}')
    return float(m.group(1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--rev', required=True, help='the revision A (a commit, tag or branch)')
    ap.add_argument('--pairs', type=int, default=5)
    ap.add_argument('--out', default='', help='JSON output path')
    ap.add_argument('--quick', action='store_true', help='one pair (smoke test)')
    ap.add_argument('run_sim_args', nargs='*', help='after --: arguments of run_sim')
    a = ap.parse_args(argv)
    if a.pairs < 1:
        ap.error('--pairs must be >= 1')
    if a.quick:
        a.pairs = 1
    if os.environ.get('WMM_IN_LOCALNET') is None:       # (run_sim claims its own ROS_DOMAIN_ID)
        print('bench_against: run it through scripts/localnet.sh (DDS stays on this machine)', file=sys.stderr)
        return 2
    from bench_common import revision_pythonpath
    base = os.environ.get('PYTHONPATH', '')
    try:
        with revision_pythonpath(a.rev) as (rev, path_a), tempfile.TemporaryDirectory(prefix='wmm-ab-') as tmp:
            pairs = []
            for k in range(a.pairs):
                ra = run_sim(path_a, Path(tmp) / 'runs', a.run_sim_args)
                rb = run_sim(base, Path(tmp) / 'runs', a.run_sim_args)
                pairs.append((ra, rb))
                print(f'pair {k + 1}: A ({rev}) {ra:.2f}x, B (working tree) {rb:.2f}x, B/A {rb / ra:.3f}',
                      flush=True)
    except ValueError as exc:
        print(f'bench_against: {exc}', file=sys.stderr)
        return 2
    ratios = [b / a_ for a_, b in pairs]
    res = {'rev': rev, 'run_sim_args': a.run_sim_args, 'pairs': pairs, 'ratio_median': statistics.median(ratios),
           'ratio_min': min(ratios), 'ratio_max': max(ratios),
           'a_median': statistics.median(p[0] for p in pairs), 'b_median': statistics.median(p[1] for p in pairs)}
    print(f'bench_against: working tree / {rev}: median {res["ratio_median"]:.3f} ({res["ratio_min"]:.3f} .. '
          f'{res["ratio_max"]:.3f}) over {len(pairs)} pairs; medians A {res["a_median"]:.2f}x, '
          f'B {res["b_median"]:.2f}x')
    if a.out:
        Path(a.out).write_text(json.dumps(res, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
