#!/usr/bin/env python3
"""How fast the arc goes off when the robot stops: the arc interlock on the real-time weld graph.

The graph of ``make sim ARGS='--realtime --processes'`` (sim, both controllers, weld supervisor, each
its own process); the sim's weld board runs the weld driver's arc interlock (wmm_drivers.arc_interlock)
with the robot's ``stream_timeout_s`` (0.02 s: two control periods) unless ``--stream-timeout`` says
otherwise. A probe in the same domain receives every ``/wmm/weld/state`` (the board's contactor, one a
control period) and every platform command, and times them on its wall clock against the fault:

- SIGKILL of ``weld_supervisor`` 0.5 s into travel: arc off after the kill; how long the arc still
  burned once the platform was commanded to zero (0 when it went off first);
- ``/wmm/estop`` pressed in each arc phase: arc off after the press, and against the platform's zero.

The weld state is published once a control period, so each figure carries up to one period (10 ms) of
sampling. Figures depend on this machine's load: compare within one run.

    scripts/localnet.sh python bench/bench_arc_interlock.py --out /tmp/arc.json [--quick] [--trials 3]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_common import use_test_support  # noqa: E402

PHASES = ('arc_start', 'travel', 'ramp_down', 'crater_fill')
# how long into the phase the fault comes [s]: ramp_down and crater_fill are short
AFTER_S = {'arc_start': 0.05, 'travel': 0.5, 'ramp_down': 0.1, 'crater_fill': 0.1}


def _trial(probe, tmp: Path, label: str, stream_timeout_s: float, phase: str, fault: str) -> dict:
    from wmm_control import topics
    from wmm_sim.process_graph import RosGraph
    from wmm_test_support.arc_trials import ArcTrial
    graph = RosGraph(tmp / label)
    try:
        trial = ArcTrial(probe, graph, sim_params={'arc_stream_timeout_s': stream_timeout_s,
                                                   'weld_command_timeout_s': 5.0})
        act = trial.kill(topics.WELD_SUPERVISOR) if fault == 'kill' else (lambda: trial.estop(True))
        t0 = time.monotonic()
        try:
            res = trial.run(phase, act, after_s=AFTER_S[phase], result=fault != 'kill', timeout_s=180)
        except (TimeoutError, AssertionError) as exc:
            return {'phase': phase, 'fault': fault, 'error': str(exc).splitlines()[0]}
        tl = trial.timeline
        arc_off = (tl.arc_off_wall - tl.fault_wall) * 1e3
        zero = (tl.motion_zero_wall - tl.fault_wall) * 1e3
        return {'phase': phase, 'fault': fault, 'arc_on_at_fault': tl.arc_on_when_fault(),
                'arc_off_ms': round(arc_off, 1), 'motion_zero_ms': round(zero, 1),
                'arc_on_with_platform_zero_ms': round(max(0.0, arc_off - zero), 1),
                'outcome': None if res is None else int(res.outcome),
                'reason': None if res is None else res.reason, 'wall_s': round(time.monotonic() - t0, 1)}
    finally:
        graph.stop_all()


def summarise(rows: list) -> dict:
    ok = [r for r in rows if 'error' not in r and r['arc_on_at_fault']]
    out = {}
    for fault in ('kill', 'estop'):
        sel = [r for r in ok if r['fault'] == fault]
        if not sel:
            continue
        off = [r['arc_off_ms'] for r in sel]
        overlap = [r['arc_on_with_platform_zero_ms'] for r in sel]
        out[fault] = {'trials': len(sel), 'arc_off_ms': {'median': statistics.median(off), 'max': max(off)},
                      'arc_on_with_platform_zero_ms': {'median': statistics.median(overlap), 'max': max(overlap)},
                      'arc_off_after_motion': sum(1 for r in sel if r['arc_off_ms'] > r['motion_zero_ms'])}
    out['spoiled'] = [r for r in rows if r not in ok]   # the arc was not on at the fault, or no figure
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', default='', help='write the JSON here')
    ap.add_argument('--quick', action='store_true', help='one kill, one e-stop in travel')
    ap.add_argument('--trials', type=int, default=3, help='supervisor kills (each a graph of its own)')
    ap.add_argument('--stream-timeout', type=float, default=None,
                    help="the weld board's stream_timeout_s [s] (default: the weld driver's, the robot's)")
    a = ap.parse_args(argv)
    use_test_support()
    from wmm_sim.dds_isolation import apply_local_dds_env
    apply_local_dds_env()
    import rclpy
    from wmm_drivers.arc_interlock import InterlockConfig
    from wmm_test_support.graph_probe import GraphProbe
    timeout = a.stream_timeout if a.stream_timeout is not None else InterlockConfig.stream_timeout_s
    rclpy.init()
    rows = []
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix='wmm-arc-bench-') as tmp:
        plan = [('travel', 'kill')] * (1 if a.quick else a.trials)
        plan += [('travel', 'estop')] if a.quick else [(p, 'estop') for p in PHASES]
        for i, (phase, fault) in enumerate(plan):
            probe = GraphProbe.own(rclpy.create_node(f'wmm_arc_bench_{i}'))
            try:
                r = _trial(probe, Path(tmp), f'{i}-{fault}-{phase}', timeout, phase, fault)
            finally:
                probe.close()
            rows.append(r)
            print(f'{fault:5s} in {phase:11s}: ' + (r['error'] if 'error' in r else
                  f"arc off {r['arc_off_ms']:.1f} ms after, platform zero {r['motion_zero_ms']:.1f} ms after, arc on "
                  f"with the platform at zero {r['arc_on_with_platform_zero_ms']:.1f} ms"
                  + ('' if r['arc_on_at_fault'] else ' (the arc was not on at the fault: spoiled)')), flush=True)
    rclpy.shutdown()
    result = {'stream_timeout_s': timeout, 'rows': rows, 'summary': summarise(rows),
              'bench_wall_s': round(time.monotonic() - t_start, 1)}
    print(json.dumps(result['summary'], indent=1))
    if a.out:
        Path(a.out).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
