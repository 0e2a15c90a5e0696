#!/usr/bin/env python3
"""Benchmark the ROS-free simulation core: one plant physics step, and the in-process closed loop.

- plant_step_us: one RK4 physics step (1 kHz) of wmm_sim.plant.Plant with constant inputs.
- inprocess_rtf: simulated seconds per wall second of wmm_sim.closed_loop at 1 kHz control
  (plant + sensors + drivers' conversions + both controllers, no ROS).
Prints the numbers and writes JSON to --out. Repetitions: min / median / max are reported.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time


def stats(values):
    return {'min': min(values), 'median': statistics.median(values), 'max': max(values), 'n': len(values)}


def bench_plant_step(reps: int, steps: int) -> dict:
    from wmm_sim.closed_loop import build_plant
    from wmm_sim.scenario import Scenario
    sc = Scenario(duration_s=1.0)
    per_step = []
    for _ in range(reps):
        plant = build_plant(sc)
        dt = 1.0 / sc.physics_rate_hz
        tau, cmd = (0.01, 0.01), (0.0, 0.0, 0.0)
        t0 = time.perf_counter()
        for _ in range(steps):
            plant.step_for(dt, tau, cmd)
        per_step.append((time.perf_counter() - t0) / steps * 1e6)
    return stats(per_step)


def bench_inprocess(reps: int, duration: float, rate: float) -> dict:
    from wmm_sim.closed_loop import ClosedLoop
    from wmm_sim.scenario import Scenario
    rtf = []
    for _ in range(reps):
        loop = ClosedLoop(Scenario(duration_s=duration, control_rate_hz=rate))
        t0 = time.perf_counter()
        loop.run()
        rtf.append(duration / (time.perf_counter() - t0))
    return stats(rtf)


def bench_breakdown(steps: int) -> dict:
    """Where a 1 kHz in-process step goes: share [%] of ClosedLoop.step's time per part, from cProfile
    over a running loop (the profiler inflates small calls, so read the shares as indicative)."""
    import cProfile
    import pstats
    from wmm_sim.closed_loop import ClosedLoop
    from wmm_sim.scenario import Scenario
    loop = ClosedLoop(Scenario(duration_s=steps / 1000.0 + 1.0, control_rate_hz=1000.0))
    for _ in range(200):
        loop.step()
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(steps):
        loop.step()
    prof.disable()
    st = pstats.Stats(prof).stats   # {(file, line, func): (cc, nc, tt, ct, callers)}
    parts = {'sensors.sample': ('sensors.py', 'sample'), 'touch_contact (Newton)': ('sensors.py', 'touch_contact'),
             'estimator.update': ('estimation.py', 'update'), 'platform_controller.step': ('sliding_mode.py', 'step'),
             'manipulator_controller.step': ('manipulator_controller.py', 'step'),
             'plant.step_for': ('plant.py', 'step_for'), 'series append': ('series.py', 'append')}
    cum = {}
    for (fn, _line, func), (_cc, _nc, _tt, ct, _callers) in st.items():
        for label, (fname, f) in parts.items():
            if fn.endswith(fname) and func == f:
                cum[label] = cum.get(label, 0.0) + ct
    whole = sum(ct for (fn, _l, func), (_cc, _nc, _tt, ct, _c) in st.items()
                if fn.endswith('closed_loop.py') and func == 'step')
    out = {k: round(100.0 * v / whole, 1) for k, v in cum.items()}
    out['rest (row, truth velocity, glue)'] = round(100.0 - sum(v for k, v in out.items()
                                                                if k != 'touch_contact (Newton)'), 1)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out', help='write the JSON here')
    p.add_argument('--quick', action='store_true')
    a = p.parse_args(argv)
    reps = 3 if a.quick else 7
    res = {
        'plant_step_us': bench_plant_step(reps, 500 if a.quick else 3000),
        'inprocess_rtf': bench_inprocess(reps if not a.quick else 2, 2.0 if a.quick else 10.0, 1000.0),
        'inprocess_rtf_100hz': bench_inprocess(3 if not a.quick else 1, 10.0, 100.0),
    }
    res['inprocess_step_share_percent'] = bd = bench_breakdown(500 if a.quick else 3000)
    res['notes'] = ('plant step = one 1 kHz RK4 step; in-process RTF = wmm_sim.closed_loop at 1 kHz control '
                    'and 1 kHz physics (and at 100 Hz control for reference). Share of one step [%, cProfile]: '
                    + ', '.join(f'{k} {v:g}' for k, v in bd.items())
                    + ' (rest = series row, torch velocity, glue; the 50x target leaves 20 us per step)')
    print('in-process step share [%]: ' + ', '.join(f'{k} {v:g}' for k, v in bd.items()))
    for k, v in res.items():
        if isinstance(v, dict) and 'median' in v:
            print(f'{k}: min {v["min"]:.3g}  median {v["median"]:.3g}  max {v["max"]:.3g}  (n={v["n"]})')
    if a.out:
        with open(a.out, 'w') as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
