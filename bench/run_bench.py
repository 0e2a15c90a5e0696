#!/usr/bin/env python3
"""`make bench`: run every benchmark script, then write bench/results.json and bench/results.md.

Each benchmark is a separate script that prints its numbers and writes JSON to the path it is given;
this driver adds the machine, Python and ROS versions, compares each figure with its target, and
writes one table. Figures are only comparable within one run (the machines are noisy).
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_common import (ISSUE15_DAY_DDS_FLOOR_RTF, ISSUE15_DAY_MAKE_SIM_RTF, ISSUE15_DAY_PLANT_STEP_US,  # noqa: E402
                          ISSUE15_DAY_REV)

# (key in results.json, script, extra args); each script accepts --out PATH (JSON) and --quick
BENCHMARKS = [
    ('controllers', 'bench_controllers.py', []),
    ('sim_core', 'bench_sim_core.py', []),
    ('graph', 'bench_graph.py', []),
    ('lockstep_against', 'bench_lockstep_against.py', []),
    ('composed', 'bench_composed.py', []),
    ('composed_stalls', 'bench_composed_stalls.py', []),
    # make sim of this tree against make sim of issue 15's day, interleaved pairs (each revision's own run)
    ('make_sim_against', 'bench_against.py', ['--rev', ISSUE15_DAY_REV]),
    ('decoder', 'bench_decoder.py', []),
    ('recorder', 'bench_recorder.py', []),
    ('hil', 'bench_hil.py', []),
    ('sweep', 'bench_sweep.py', []),
    ('compiled', 'bench_compiled.py', []),
    ('arc_interlock', 'bench_arc_interlock.py', []),
]
# run only when named in --only or --with (they build something first: minutes before the first figure)
OPT_IN = {'compiled'}


def machine_info() -> dict:
    info = {'date_utc': dt.datetime.now(dt.timezone.utc).isoformat(timespec='seconds'),
            'python': platform.python_version(), 'implementation': platform.python_implementation(),
            'machine': platform.machine(), 'cpus': os.cpu_count(), 'platform': platform.platform()}
    try:
        info['cpu_model'] = next(line.split(':', 1)[1].strip() for line in open('/proc/cpuinfo')
                                 if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    try:
        from importlib.metadata import version
        info['rclpy'] = version('ros-jazzy-rclpy')
    except Exception:  # system ROS: no wheel metadata
        info['rclpy'] = os.environ.get('ROS_DISTRO', 'unknown')
    info['ros_distro'] = 'jazzy'
    info['rmw'] = os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    return info


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--quick', action='store_true', help='fewer repetitions / shorter runs (smoke test)')
    parser.add_argument('--only', nargs='*', help='run only these benchmarks: ' + ', '.join(b[0] for b in BENCHMARKS))
    parser.add_argument('--with', dest='with_', nargs='*', default=[],
                        help='also run these opt-in benchmarks (not run by default): ' + ', '.join(sorted(OPT_IN)))
    parser.add_argument('--out-dir', default=str(HERE), help='where results.json / results.md go')
    parser.add_argument('--rt-duration', type=float, default=60.0,
                        help='seconds of each real-time graph run, per rate (100/200/500 Hz) and executor')
    parser.add_argument('--recorder-duration', type=float, default=300.0,
                        help='seconds of the recorder run at the highest rate (1 kHz)')
    parser.add_argument('--render-only', action='store_true',
                        help='re-render results.md from the existing results.json (no measurement)')
    args = parser.parse_args(argv)
    if args.render_only:
        merged = json.loads((Path(args.out_dir) / 'results.json').read_text())
        (Path(args.out_dir) / 'results.md').write_text(render_markdown(merged))
        print(render_markdown(merged))
        return 0
    durations = {'graph': ['--rt-duration', str(args.rt_duration)],
                 'recorder': ['--duration', str(args.recorder_duration)]}
    t_start = time.monotonic()

    results = {'machine': machine_info(), 'benchmarks': {}, 'errors': {}}
    with tempfile.TemporaryDirectory() as tmp:
        for key, script, extra in BENCHMARKS:
            if (args.only and key not in args.only) or (key in OPT_IN and key not in (args.only or []) + args.with_):
                continue
            path = HERE / script
            if not path.is_file():
                results['errors'][key] = f'{script} missing'
                print(f'bench: {key}: {script} missing', flush=True)
                continue
            out = Path(tmp) / f'{key}.json'
            cmd = ([sys.executable, str(path), '--out', str(out), *extra, *durations.get(key, [])]
                   + (['--quick'] if args.quick else []))
            print(f'bench: {key}: {" ".join(cmd[1:])}', flush=True)
            t0 = time.monotonic()
            proc = subprocess.run(cmd, text=True)
            if proc.returncode != 0 or not out.is_file():
                results['errors'][key] = f'exit {proc.returncode}'
                continue
            data = json.loads(out.read_text())
            data['bench_wall_s'] = round(time.monotonic() - t0, 1)
            results['benchmarks'][key] = data

    out_dir = Path(args.out_dir)
    if args.only and (out_dir / 'results.json').is_file():
        # a partial run (--only): the other benchmarks keep their figures of the previous full run
        previous = json.loads((out_dir / 'results.json').read_text())
        kept = {k: v for k, v in (previous.get('raw') or {}).items() if k not in results['benchmarks']}
        results['benchmarks'] = {**kept, **results['benchmarks']}
        results['machine']['partial_run'] = {'measured': sorted(args.only), 'kept_from': (
            previous.get('machine') or {}).get('date_utc')}
    results['machine']['bench_wall_s'] = round(time.monotonic() - t_start, 1)
    results['machine']['quick'] = bool(args.quick)
    merged = flatten_top_level(results)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'results.json').write_text(json.dumps(merged, indent=2, sort_keys=False) + '\n')
    table = render_markdown(merged)
    (out_dir / 'results.md').write_text(table)
    print(table)
    return 1 if results['errors'] else 0


def flatten_top_level(results: dict) -> dict:
    """Lift the agreed top-level keys out of the per-benchmark JSON (issue: bench/results.json keys)."""
    b = results['benchmarks']
    merged = {'machine': results['machine']}
    lift = {
        'controller_step_us': ('controllers', 'controller_step_us'),
        'node_round_trip_us': ('controllers', 'node_round_trip_us'),
        'plant_step_us': ('sim_core', 'plant_step_us'),
        'inprocess_rtf': ('sim_core', 'inprocess_rtf'),
        'lockstep_rtf': ('graph', 'lockstep_rtf'),
        # the per-process graph and its floor, this tree beside issue 15's day (bench_lockstep_against)
        'lockstep_against_baseline': ('lockstep_against', None),
        'make_sim_against_baseline': ('make_sim_against', None),
        'dds_floor': ('graph', 'dds_floor'),
        'realtime': ('graph', 'realtime'),
        'executor_choice': ('graph', 'executor_choice'),
        'recorder': ('recorder', 'recorder'),
        'decoder_frames_per_s': ('decoder', 'decoder_frames_per_s'),
        'driver_latency_ms': ('decoder', 'driver_latency_ms'),
        'driver_stages_ms': ('decoder', 'driver_stages_ms'),
        # composed lockstep (issue 15): the three-process floor of the same run, the composed floor, the
        # composed graph (each at 100 Hz) and where a composed step's time goes
        'dds_floor_rtf': ('composed', 'dds_floor_rtf'),
        'composed_floor_rtf': ('composed', 'composed_floor_rtf'),
        'composed_lockstep_rtf': ('composed', 'composed_lockstep_rtf'),
        'composed_floor': ('composed', 'composed_floor'),
        'composed_lockstep': ('composed', 'composed_lockstep'),
        'composed_lockstep_wait': ('composed', 'composed_lockstep_wait'),
        'composed_with_recorder': ('composed', 'composed_with_recorder'),
        'composed_with_recorder_wait': ('composed', 'composed_with_recorder_wait'),
        'make_sim_default': ('composed', 'make_sim_default'),
        'make_sim_wait': ('composed', 'make_sim_wait'),
        'composed_step_accounting_us': ('composed', 'step_accounting_us'),
        'make_sim_step_accounting_us': ('composed', 'step_accounting_weld_cycle_us'),
        'goal_accept_wait_s': ('composed', 'goal_accept_wait_s'),
        'composed_stalls': ('composed_stalls', 'summary'),
        'hil': ('hil', 'hil'),
        'sweep_wall_s': ('sweep', 'sweep_wall_s'),
        'compiled': ('compiled', 'median'),
        'arc_interlock': ('arc_interlock', 'summary'),
    }
    for key, (bench, field) in lift.items():
        if bench in b and field is None:
            merged[key] = {k: v for k, v in b[bench].items() if k not in ('notes', 'bench_wall_s')}
        elif bench in b and field in b[bench]:
            merged[key] = b[bench][field]
    merged['raw'] = b
    merged['errors'] = results['errors']
    return merged


def _cpu_max_100hz(r):
    """Largest CPU share [% of one core] of any process of the 100 Hz real-time run with the executor
    the product ships (``executor_choice``); the other executor's figures are in the per-rate table."""
    run = r['realtime']['100'][r['executor_choice']]
    return max(run['cpu_percent'].values())


def _rt(r, rate, field):
    ex = r['realtime'][rate][r['executor_choice']]
    return ex['latency_ms']['p99'] if field == 'p99' else ex[field]


def _lockstep_why(r) -> str:
    f = r['dds_floor']
    c, m = f['contract'], f['minimal']
    v = r['lockstep_rtf']['100']['median']
    return (f"the topics of one step with no work at all (bench_dds_floor: 3 processes, 4 messages out, "
            f"3 back, 12 deliveries) reach only {c['rtf_at_100hz']:.3g}x here (round trip "
            f"{c['round_trip_p50_ms']:.2f} ms; one message each way: {m['rtf_at_100hz']:.3g}x)"
            + (f", CPU-bound: {c['cpu_ms_per_step']:.2f} ms of CPU per step, {c['cpu_cores_busy']:.2f} of "
               f"{c['cores']} cores busy" if c.get('cpu_ms_per_step') else '')
            + f", so 20x is "
            f"out of reach for this topic contract in rclpy + Fast DDS on 2 cores whatever the nodes do; the "
            f"graph reaches {100 * v / c['rtf_at_100hz']:.0f} % of that floor (the rest: plant, sensors, "
            f"controller maths and checks). Each publish costs ~20 us + ~30 us per subscriber"
            + (f". Best-effort reliability on every topic (a QoS change of the contract) would lift the "
               f"floor only to {f['contract_best_effort']['rtf_at_100hz']:.3g}x"
               if 'contract_best_effort' in f else ''))


# (label, getter, target text, predicate, shortfall(v) -> text, why it is missed)
TARGETS = [
    ('manipulator controller step [us] (median)', lambda r: r['controller_step_us']['manipulator']['median'],
     '<= 20', lambda v: v <= 20, lambda v: f'{v / 20:.1f}x too slow', 'pure Python maths'),
    ('platform controller step [us] (median)', lambda r: r['controller_step_us']['platform']['median'],
     '<= 20', lambda v: v <= 20, lambda v: f'{v / 20:.1f}x too slow', 'pure Python maths'),
    ('plant RK4 step at 1 kHz [us] (median)', lambda r: r['plant_step_us']['median'], '(info)',
     None, None, ''),
    ('in-process sim at 1 kHz [x real time] (median)', lambda r: r['inprocess_rtf']['median'], '>= 50',
     lambda v: v >= 50, lambda v: f'{50 / v:.1f}x short ({1e6 / v / 1000:.0f} us per 1 ms step, budget 20 us)',
     lambda r: 'every part of a step is a few us of interpreted Python and none dominates; measured share '
     '[%]: ' + ', '.join(f'{k} {v:g}' for k, v in r['raw']['sim_core']['inprocess_step_share_percent'].items())
     + ' (sensors = contact Newton + the drivers\' ADC/joint conversions, kept for fidelity)'),
    ('DDS floor of a lockstep step, no work, at 100 Hz [x real time]',
     lambda r: r['dds_floor']['contract']['rtf_at_100hz'], '(info)', None, None, ''),
    ('DDS floor, every topic best effort, at 100 Hz [x real time]',
     lambda r: r['dds_floor']['contract_best_effort']['rtf_at_100hz'], '(info)', None, None, ''),
    ('lockstep graph at 100 Hz [x real time]', lambda r: r['lockstep_rtf']['100']['median'], '>= 20',
     lambda v: v >= 20, lambda v: f'{20 / v:.1f}x short ({10 / v:.1f} ms per step, budget 0.5 ms)', _lockstep_why),
    ('lockstep graph at 500 Hz [x real time]', lambda r: r['lockstep_rtf']['500']['median'], '(info)',
     None, None, ''),
    ("per-process lockstep graph at 100 Hz, issue 15's day (revision A), of the three-process floor beside it [%] "
     "(median)", lambda r: 100 * r['lockstep_against_baseline']['a_of_floor_median'], '(info)', None, None,
     lambda r: _against_why(r, 'a')),
    ('per-process lockstep graph at 100 Hz, this tree (B), of the three-process floor beside it [%] (median)',
     lambda r: 100 * r['lockstep_against_baseline']['b_of_floor_median'], '(info)', None, None,
     lambda r: _against_why(r, 'b')),
    ("per-process lockstep graph against its floor: this tree / issue 15's day (B/A, median of interleaved pairs)",
     lambda r: r['lockstep_against_baseline']['b_over_a_median'], '>= 1 (no slower)', lambda v: v >= 1.0,
     lambda v: f'{100 * (1 - v):.1f} % slower', lambda r: _against_why(r, 'b_over_a')),
    ('composed floor of a lockstep step (3 nodes, 1 process, own wait set), 100 Hz [x real time]',
     lambda r: r['composed_floor_rtf'], '(info)', None, None, ''),
    ('composed floor with no DDS: every delivery a Python call, one copy per publish (bus_copy), 100 Hz '
     '[x real time]', lambda r: r['composed_floor']['bus_copy']['rtf_at_100hz'], '(info)', None, None,
     lambda r: f"without the copies {r['composed_floor']['bus_nocopy']['rtf_at_100hz']:.3g}x, with a CDR "
     f"serialisation per publish too (a recorder in the process) {r['composed_floor']['bus_copy_cdr']['rtf_at_100hz']:.3g}x"),
    ('composed lockstep graph at 100 Hz, no recorder, loop wait (every message through DDS) [x real time]',
     lambda r: r['composed_lockstep_wait']['100']['median'], '(info)', None, None, 'the baseline of the row below'),
    ('composed lockstep graph at 100 Hz, no recorder [x real time]', lambda r: r['composed_lockstep_rtf'],
     '>= 25', lambda v: v >= 25, lambda v: f'{25 / v:.2f}x short ({10 / v:.2f} ms per step, budget 0.4 ms)',
     lambda r: _composed_why(r)),
    ('composed lockstep graph at 100 Hz, CPU per step -> x real time on a free core',
     lambda r: r['composed_lockstep']['100']['cpu_bound_rtf'], '(info)', None, None, ''),
    ('composed lockstep graph at 500 Hz [x real time]', lambda r: r['composed_lockstep']['500']['median'],
     '(info)', None, None, ''),
    ('consecutive short composed welds with a stall, hang or re-send',
     lambda r: r['composed_stalls']['stalled_welds'], '0', lambda v: v == 0,
     lambda v: f'{v:g} of the welds', lambda r: f"{r['composed_stalls']['welds']} welds of "
     f"{r['composed_stalls']['sim_s_each']:g} s; see raw.composed_stalls.welds"),
    ('composed + recorder, --cycle none, 100 Hz [x real time]', lambda r: r['composed_with_recorder']['100'],
     '(info)', None, None, lambda r: _composed_why(r, True)),
    ('make sim --loop wait (every message through DDS) [x real time]',
     lambda r: r['make_sim_wait']['real_time_factor'], '(info)', None, None, 'the baseline of the row below'),
    ('make sim default (weld cycle: composed + supervisor + recorder, 100 Hz) [x real time]',
     lambda r: r['make_sim_default']['real_time_factor'], '>= 20', lambda v: v >= 20, lambda v: f'{20 / v:.2f}x short',
     lambda r: _make_sim_why(r)),
    ("make sim against issue 15's day on this machine: this tree / revision A's make sim (median of interleaved "
     "pairs)", lambda r: r['make_sim_against_baseline']['ratio_median'], '(info)', None, None,
     lambda r: _make_sim_against_why(r)),
    ("make sim default projected to the machine of issue 15's day, by the two machines' Python speed [x real time]",
     lambda r: r['make_sim_default']['real_time_factor'] * r['plant_step_us']['median'] / ISSUE15_DAY_PLANT_STEP_US,
     '(info)', None, None, lambda r: _projection_why(r)),
    ("make sim's weld cycle (in-process, recorder), the bag written in this process, stepping [x real time] "
     "(median)", lambda r: r['raw']['composed']['weld_cycle_writer_rtf']['in_process']['median'], '(info)', None, None,
     lambda r: 'the baseline of the row below; runs ' + ', '.join(
         f'{x:.2f}' for x in r['raw']['composed']['weld_cycle_writer_rtf']['in_process']['runs'])),
    ("make sim's weld cycle (in-process, recorder), the bag written by a child process (the composed default), "
     "stepping [x real time] (median)", lambda r: r['raw']['composed']['weld_cycle_writer_rtf']['child_process']['median'],
     '(info)', None, None, lambda r: (lambda w: f"another deployment of the recorder's writing "
     f"(wmm_sim.bag.writer_process): the node serialises and pipes, the MCAP is written on the second core; "
     f"{w['child_process']['median'] / w['in_process']['median']:.2f}x the row above, interleaved pair by pair; runs "
     + ', '.join(f'{x:.2f}' for x in w['child_process']['runs']))(r['raw']['composed']['weld_cycle_writer_rtf'])),
    ("make sim's weld start: composed process started -> Weld goal accepted, Fast DDS's default "
     "participant announcements [s] (median)", lambda r: r['goal_accept_wait_s']['stock']['median'], '(info)', None,
     None, lambda r: 'the baseline of the row below; runs ' + ', '.join(
         f'{x:.2f}' for x in r['goal_accept_wait_s']['stock']['runs'])),
    ("make sim's weld start: composed process started -> Weld goal accepted, the repo's loopback profile "
     "(announcements every 0.5 s, 10 initial ones) [s] (median)", lambda r: r['goal_accept_wait_s']['repo']['median'],
     '(info)', None, None, lambda r: 'runs ' + ', '.join(f'{x:.2f}' for x in r['goal_accept_wait_s']['repo']['runs'])
     + f" (max {r['goal_accept_wait_s']['repo']['max']:.2f} s against {r['goal_accept_wait_s']['stock']['max']:.2f} s "
     "with the defaults); the lockstep sim holds at t_1 while run_sim's operator waits for the action server"),
    ('composed graph at 100 Hz, no recorder, its modules compiled with Cython [x real time] (median)',
     lambda r: r['compiled']['compiled']['composed'], '(info)', None, None, lambda r: _compiled_why(r, 'composed')),
    ("make sim's weld cycle (in-process, recorder), its modules compiled with Cython, stepping [x real time] "
     "(median)", lambda r: r['compiled']['compiled']['weld'], '(info)', None, None, lambda r: _compiled_why(r, 'weld')),
    ('make sim --sweep on every core: wall time of one core / of every core (median of pairs)',
     lambda r: r['sweep_wall_s']['speedup'], '(info)', None, None,
     lambda r: (lambda w: f"{w['cases']} weld cycles in-process: {w['all_cores']:.1f} s on {w['jobs']} worker "
                f"processes, {w['one_core']:.1f} s on one; same verdicts and figures: {w['same_results']}")(
         r['sweep_wall_s'])),
    ('real time 500 Hz: p99 latency [ms]', lambda r: _rt(r, '500', 'p99'), '<= 2', lambda v: v <= 2,
     lambda v: f'{v - 2:.2f} ms over', 'timer-triggered controllers wait up to one period (2 ms) for their '
     'tick on top of the transport, so p99 sits near the period; scheduling jitter of a loaded machine '
     'adds the rest'),
    ('real time 500 Hz: missed periods', lambda r: _rt(r, '500', 'missed_periods'), '0', lambda v: v == 0,
     lambda v: f'{v:g} missed', 'a step of the sim node (sample, the sensor publishes, plant) plus the OS scheduling '
     'of 4 processes on 2 cores exceeds the 2 ms period now and then'),
    ('CPU per process at 100 Hz real time [% of a core] (max, product executor)', _cpu_max_100hz, '< 15',
     lambda v: v < 15, lambda v: f'{v - 15:.1f} points over', 'rclpy executor wake-ups and per-message '
     'Python (de)serialisation'),
    ('recorder drops at the highest rate', lambda r: r['recorder']['published'] - r['recorder']['received'],
     '0', lambda v: v == 0, lambda v: f'{v:g} dropped', 'the recorder could not keep up (see per_topic)'),
    ('decoder [frames/s]', lambda r: r['decoder_frames_per_s']['median'], '>= 10x highest sensor rate (5000)',
     lambda v: v >= 5000, lambda v: f'{5000 / v:.1f}x short', 'pure Python COBS/CRC'),
    ('driver latency, board sample -> ROS topic, p99 [ms]', lambda r: r['driver_latency_ms']['p99'], '< 2',
     lambda v: v < 2, lambda v: f'{v - 2:.2f} ms over', lambda r: _driver_latency_why(r)),
    ('arc off after a SIGKILL of the weld supervisor in travel [ms] (max)',
     lambda r: r['arc_interlock']['kill']['arc_off_ms']['max'], '<= 60', lambda v: v <= 60,
     lambda v: f'{v - 60:.0f} ms late', lambda r: _arc_why(r, 'kill')),
    ('arc on with the platform commanded to zero, supervisor SIGKILL in travel [ms] (max)',
     lambda r: r['arc_interlock']['kill']['arc_on_with_platform_zero_ms']['max'], '<= 20', lambda v: v <= 20,
     lambda v: f'{v - 20:.0f} ms late', lambda r: _arc_why(r, 'kill')),
    ('e-stop to arc off, each arc phase [ms] (max)', lambda r: r['arc_interlock']['estop']['arc_off_ms']['max'],
     '<= 10 (one control period)', lambda v: v <= 10, lambda v: f'{v - 10:.0f} ms late', lambda r: _arc_why(r, 'estop')),
    ('e-stops whose arc went off after the motion', lambda r: r['arc_interlock']['estop']['arc_off_after_motion'],
     '0', lambda v: v == 0, lambda v: f'{v:g} of them', lambda r: _arc_why(r, 'estop')),
]


def _against_why(r: dict, key: str) -> str:
    d = r['lockstep_against_baseline']
    rows = d['pairs']
    if key == 'b_over_a':
        return (f"revision A = {d['rev']}, {len(rows)} pairs (A/B order alternating), B/A "
                f"{d['b_over_a_min']:.3f} .. {d['b_over_a_max']:.3f}: "
                + ', '.join(f"{x['b_over_a']:.3f}" for x in rows)
                + '; the floor is common to both sides of a pair and cancels out')
    return (f"revision {d['rev'] if key == 'a' else 'of this tree'}; RTF per pair "
            + ', '.join(f"{x[key]:.2f}x of {x['floor']:.2f}x" for x in rows)
            + (" (the issue's '64-72 %' came from another machine)" if key == 'a' else ''))


def _make_sim_against_why(r: dict) -> str:
    d = r['make_sim_against_baseline']
    lo, hi = ISSUE15_DAY_MAKE_SIM_RTF
    return (f"revision A = {d['rev']} (issue 15's day: make sim {lo:g}-{hi:g}x on that day's machine, as the issue "
            f"states), each revision's own make sim, {len(d['pairs'])} pairs: A " + ', '.join(
                f'{a:.2f}' for a, _ in d['pairs']) + '; B ' + ', '.join(f'{b:.2f}' for _, b in d['pairs'])
            + f"; B/A {d['ratio_min']:.3f} .. {d['ratio_max']:.3f} (what it projects to that day's machine: the "
            "row below)")


def _projection_why(r: dict) -> str:
    here = r['plant_step_us']['median']
    text = (f"make sim {r['make_sim_default']['real_time_factor']:.2f}x here x {here:.2f} / "
            f"{ISSUE15_DAY_PLANT_STEP_US:g} us "
            f"(the plant RK4 step, the same code, here and in the bench of that day: make sim is Python-bound, one "
            f"core at 100 %); a projection, not a measurement")
    d = r.get('make_sim_against_baseline')
    if d:
        lo, hi = ISSUE15_DAY_MAKE_SIM_RTF
        text += (f". By the ratio to that day's revision instead (row above: the issue's figure x the median "
                 f"ratio; it assumes DDS-bound and Python-bound code slow down alike, but that day's DDS floor, "
                 f"{ISSUE15_DAY_DDS_FLOOR_RTF:g}x, was "
                 f"{r['dds_floor']['contract']['rtf_at_100hz'] / ISSUE15_DAY_DDS_FLOOR_RTF:.2f}x below this run's and "
                 f"its Python {ISSUE15_DAY_PLANT_STEP_US / here:.2f}x): "
                 f"{lo * d['ratio_median']:.1f}-{hi * d['ratio_median']:.1f}x")
    return text


def _make_sim_why(r: dict) -> str:
    d = r['make_sim_default']
    held = d.get('held_wall_s')
    hold = (f", {held:.1f} s of which the sim held at t_1 for the operator's goal (stepping alone "
            f"{d['stepping_real_time_factor']:.2f}x)" if held is not None and d.get('stepping_real_time_factor') else '')
    runs = d.get('runs') or []
    each = ('; the runs (RTF / held / stepping): ' + ', '.join(
        f"{x['real_time_factor']:.2f}x / {x['held_wall_s'] or 0:.1f} s / {x['stepping_real_time_factor'] or 0:.2f}x"
        for x in runs) if len(runs) > 1 else '')
    text = (f"median of {len(runs) or 1}: {d['sim_time_s']:.1f} s of sim in {d['sim_wall_time_s']:.1f} s{hold} "
            f"({d['outcome']}){each}; the command took {d['command_wall_time_s']:.1f} s with start-up and report. "
            "Beside it in this run: "
            + (f"make sim --loop wait (every message through DDS) {r['make_sim_wait']['real_time_factor']:.2f}x; "
               if r.get('make_sim_wait') else '') + f"--cycle none with the "
            f"recorder {r['composed_with_recorder']['100']:.2f}x, without {r['composed_lockstep_rtf']:.2f}x. ")
    acc = r['raw']['composed'].get('step_accounting_weld_cycle_us')
    if not acc:
        return text + "Where a --cycle none step's time goes: " + _composed_why(r, True)
    parts = ('plant', 'sensors', 'sim_core_other', 'controller_maths', 'supervisor_logic', 'node_glue',
             'messaging_publish', 'messaging_wait_take', 'executor_turns')
    budget = 1e4 / 20
    return (text + f"Where a make sim step's time goes (instrumented weld cycle in one process, recorder on, hold "
            f"excluded): {acc['wall_per_step']:.0f} us against a budget of {budget:.0f} us: "
            + ', '.join(f'{k} {acc[k]:.0f}' for k in parts if k in acc)
            + f" us, {acc['publish_calls_per_step']:.0f} publishes (each copied for the bus and serialised for "
            f"the bag) and {acc['callbacks_per_step']:.0f} callbacks per step (the weld cycle adds the supervisor's 8 "
            f"inputs and 2 answers and the sim's weld board); node glue, the nodes' Python around the maths (input "
            f"checks, stamp matching, message building), is the largest part, then messaging"
            + (lambda w: f"; the same weld in the bench process steps at {w['recorder']:.2f}x with the recorder and "
               f"{w['no_recorder']:.2f}x without it" if w else '')(r['raw']['composed'].get('weld_cycle_stepping_rtf'))
            + _load_note(r['raw']['composed']))


def _composed_why(r: dict, recorder: bool = False) -> str:
    """Where a composed step's time goes, measured in the same run (bench_composed step accounting): with
    the default loop (the in-process bus) and, beside it, with every message through DDS (loop wait)."""
    raw = r['raw']['composed']
    key = 'step_accounting_with_recorder' if recorder else 'step_accounting'
    acc = raw[f'{key}_us']
    parts = ('plant', 'sensors', 'sim_core_other', 'controller_maths', 'node_glue', 'messaging_publish',
             'messaging_wait_take', 'executor_turns')
    rest = sum(acc.get(k, 0.0) for k in ('plant', 'sensors', 'sim_core_other', 'controller_maths', 'node_glue',
                                          'executor_turns'))
    text = (f"composed floor through DDS of the same run {r['composed_floor_rtf']:.3g}x; a step (instrumented run, "
            f"loop {(r.get('composed_lockstep') or {}).get('100', {}).get('loop', 'wait')}) takes "
            f"{acc['wall_per_step']:.0f} us: "
            + ', '.join(f'{k} {acc[k]:.0f}' for k in parts if k in acc)
            + ' us (node glue = callbacks minus the maths and publishes they call; messaging = publish, with the '
            'bus its copy and the recorder\'s CDR + bag write, + the loop\'s waits and takes)'
            + (f'; the part that is not messaging ({rest:.0f} us) alone allows {1e4 / rest:.3g}x' if rest else ''))
    w = raw.get(f'{key}_wait_us')
    if w:
        text += (f"; every message through DDS (loop wait) the same step took {w['wall_per_step']:.0f} us, "
                 f"{w['messaging']:.0f} of it messaging")
    return text + _load_note(raw)


def _load_note(raw: dict) -> str:
    la0, la1 = raw.get('load_average_at_start'), raw.get('load_average_at_end')
    if not la0 or not la1:
        return ''
    return (f'; 1-min load average {la0[0]:.1f} at the start, {la1[0]:.1f} at the end of this run on '
            f"{os.cpu_count()} cores: the figures are depressed by other work on the machine (CPU per step "
            'is the less load-dependent one)')


def _driver_latency_why(r: dict) -> str:
    """Where the driver latency goes, from this run's stage timing (bench_decoder driver_stages_ms)."""
    st = r.get('driver_stages_ms')
    if not st:
        return 'the board emulator, the driver and the probe share 2 cores: the tail is scheduling'
    a, h, p = (st[k] for k in ('device_time_to_reader_awake', 'device_time_to_handler', 'device_time_to_published'))
    d = r['driver_latency_ms']
    return (f"board sample -> driver's reader thread awake: median {a['median']:.2f} / p99 {a['p99']:.2f} ms; "
            f"-> decoded in the handler {h['median']:.2f} / {h['p99']:.2f} ms; -> both messages published "
            f"{p['median']:.2f} / {p['p99']:.2f} ms; DDS + probe: the rest of {d['median']:.2f} / {d['p99']:.2f} ms. "
            'The tail is the reader thread waiting for a CPU (emulator, driver and probe processes on 2 cores '
            'with the rest of the load), not work in the driver')


def executor_verdict(rt: dict) -> str:
    """Which controller executor the product uses, and why, from this run's real-time figures."""
    wins, rows = 0, []
    for rate, per_ex in rt.items():
        if {'events', 'single'} <= set(per_ex):
            e, s = per_ex['events'], per_ex['single']
            better = e['latency_ms']['p99'] <= s['latency_ms']['p99']
            wins += better
            rows.append(f"{rate} Hz: p99 {e['latency_ms']['p99']:.2f} vs {s['latency_ms']['p99']:.2f} ms, "
                        f"missed {e['missed_periods']} vs {s['missed_periods']}")
    if not rows:
        return 'Executor: only one executor was measured.'
    verdict = 'events' if wins * 2 > len(rows) else 'single'
    return (f'Executor (events vs single, controllers): {"; ".join(rows)} -> {verdict} has the lower p99 '
            f'latency at {max(wins, len(rows) - wins)} of {len(rows)} rates. The controllers default to rclpy.experimental.EventsExecutor (driven by spin_once: its '
            'spin() stalls in rclpy 7.1.6); the sim node keeps SingleThreadedExecutor because the '
            'EventsExecutor occasionally stopped delivering its callbacks in the lockstep loop (a hung '
            'weld is worse than a few per cent of speed; see lockstep RTF per sim executor in results.json).')


def _compiled_why(r: dict, key: str) -> str:
    c = r['raw']['compiled']
    m = c['median']
    return (f"another library (bench_compiled, opt-in): the {len(c['modules'])} modules of a step compiled by "
            f"{c['cython']} as they are (pure-Python mode, no type declarations), against the same sources "
            f"interpreted in the same run, {c['pairs']} interleaved pairs: {m['interpreted'][key]:.3g}x interpreted, "
            f"ratio {c['compiled_over_interpreted'][key]:.2f}; runs compiled "
            + ', '.join(f"{x[key]:.3g}" for x in c['runs']['compiled']) + ' / interpreted '
            + ', '.join(f"{x[key]:.3g}" for x in c['runs']['interpreted']))


def _arc_why(r: dict, fault: str) -> str:
    rows = [x for x in r['raw']['arc_interlock']['rows'] if x['fault'] == fault and 'error' not in x]
    return (f"real-time per-process weld graph, the robot's stream_timeout_s "
            f"{r['raw']['arc_interlock']['stream_timeout_s']:g} s; weld state sampled once a period (10 ms); "
            + '; '.join(f"{x['phase']}: arc off {x['arc_off_ms']:.0f} ms, platform zero {x['motion_zero_ms']:.0f} ms"
                        for x in rows))


def render_markdown(r: dict) -> str:
    m = r['machine']
    quick = ' QUICK RUN (smoke test, short durations: not the figures of record).' if m.get('quick') else ''
    lines = [f"# Benchmarks ({m['date_utc']})", '',
             f"Machine: {m.get('cpu_model', m['machine'])}, {m['cpus']} cores; Python {m['python']}; "
             f"ROS 2 {m['ros_distro']} (rclpy {m['rclpy']}, {m['rmw']}). Figures compare only within this run. "
             f"Whole bench: {m.get('bench_wall_s', '?')} s wall.{quick}"
             + (f" Partial run: {', '.join(m['partial_run']['measured'])} measured now, the rest kept from the "
                f"run of {m['partial_run']['kept_from']}." if m.get('partial_run') else ''), '',
             '| figure | measured | target | met | shortfall | why |', '|---|---|---|---|---|---|']
    for label, get, target, ok, short, why in TARGETS:
        try:
            v = get(r)
        except (KeyError, TypeError, ValueError):
            lines.append(f'| {label} | not measured | {target} | - | | |')
            continue
        if ok is None:             # information: its note, when it has one
            try:
                note = why(r) if callable(why) else why
            except (KeyError, TypeError):
                note = ''
            lines.append(f'| {label} | {v:.4g} | {target} | | | {note} |')
        elif ok(v):
            lines.append(f'| {label} | {v:.4g} | {target} | yes | | |')
        else:
            try:
                why = why(r) if callable(why) else why
            except (KeyError, TypeError):
                why = 'see the notes'
            lines.append(f'| {label} | {v:.4g} | {target} | NO | {short(v)} | {why} |')
    rt = r.get('realtime') or {}
    if rt:
        lines += ['', '## Real time per rate and controller executor', '',
                  '| rate [Hz] | executor | latency p50 / p99 / max [ms] | missed periods | CPU [% of a core] |',
                  '|---|---|---|---|---|']
        for rate, per_ex in rt.items():
            for ex, d in per_ex.items():
                lat = d['latency_ms']
                cpu = ', '.join(f'{k} {v:g}' for k, v in sorted(d.get('cpu_percent', {}).items()))
                lines.append(f"| {rate} | {ex} | {_f(lat['p50'])} / {_f(lat['p99'])} / {_f(lat['max'])} | "
                             f"{d['missed_periods']} | {cpu} |")
        lines += ['', executor_verdict(rt)]
    hil = r.get('hil') or {}
    if hil:
        lines += ['', '## --hil weld (eleven processes in real time)', '',
                  '| rate [Hz] | outcome | CPU, whole run / during the weld [% of one core] | CPU per process during the weld |',
                  '|---|---|---|---|']
        for rate, d in hil.items():
            per = ', '.join(f'{k} {v:g}' for k, v in d['weld_cpu_per_process'].items())
            lines.append(f"| {rate} | {d['outcome']} {d.get('reason') or ''} | {d['cpu_total_percent']:g} / "
                         f"{d['weld_cpu_percent']:g} of {100 * d['cores']} | {per} |")
    ls = r.get('lockstep_rtf') or {}
    if ls:
        lines += ['', '## Lockstep real-time factor', '', '| rate [Hz] | RTF (median) | runs | round trip p50 [ms] |',
                  '|---|---|---|---|']
        for rate, d in ls.items():
            rtt = (d.get('round_trip_ms') or {}).get('p50_ms')
            lines.append(f"| {rate} | {d['median']:.3g} | {', '.join(f'{x:.3g}' for x in d['runs'])} | {_f(rtt)} |")
    if r.get('errors'):
        lines += ['', 'Benchmarks that failed to run: ' + ', '.join(f'{k} ({v})' for k, v in r['errors'].items())]
    for bench, data in r['raw'].items():
        notes = data.get('notes')
        if notes:
            lines += ['', f'**{bench}**: {notes}']
    return '\n'.join(lines) + '\n'


def _f(x) -> str:
    return '-' if x is None else f'{x:.3g}'


if __name__ == '__main__':
    sys.exit(main())
