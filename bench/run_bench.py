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

# (key in results.json, script, extra args); each script accepts --out PATH (JSON) and --quick
BENCHMARKS = [
    ('controllers', 'bench_controllers.py', []),
    ('sim_core', 'bench_sim_core.py', []),
    ('graph', 'bench_graph.py', []),
    ('decoder', 'bench_decoder.py', []),
    ('recorder', 'bench_recorder.py', []),
]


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
    parser.add_argument('--out-dir', default=str(HERE), help='where results.json / results.md go')
    args = parser.parse_args(argv)

    results = {'machine': machine_info(), 'benchmarks': {}, 'errors': {}}
    with tempfile.TemporaryDirectory() as tmp:
        for key, script, extra in BENCHMARKS:
            if args.only and key not in args.only:
                continue
            path = HERE / script
            if not path.is_file():
                results['errors'][key] = f'{script} missing'
                print(f'bench: {key}: {script} missing', flush=True)
                continue
            out = Path(tmp) / f'{key}.json'
            cmd = [sys.executable, str(path), '--out', str(out), *extra] + (['--quick'] if args.quick else [])
            print(f'bench: {key}: {" ".join(cmd[1:])}', flush=True)
            t0 = time.monotonic()
            proc = subprocess.run(cmd, text=True)
            if proc.returncode != 0 or not out.is_file():
                results['errors'][key] = f'exit {proc.returncode}'
                continue
            data = json.loads(out.read_text())
            data['bench_wall_s'] = round(time.monotonic() - t0, 1)
            results['benchmarks'][key] = data

    merged = flatten_top_level(results)
    out_dir = Path(args.out_dir)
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
        'realtime': ('graph', 'realtime'),
        'executor_choice': ('graph', 'executor_choice'),
        'recorder': ('recorder', 'recorder'),
        'decoder_frames_per_s': ('decoder', 'decoder_frames_per_s'),
        'driver_latency_ms': ('decoder', 'driver_latency_ms'),
    }
    for key, (bench, field) in lift.items():
        if bench in b and field in b[bench]:
            merged[key] = b[bench][field]
    merged['raw'] = b
    merged['errors'] = results['errors']
    return merged


TARGETS = [
    # (label, getter, target description, predicate)
    ('manipulator controller step [us] (median)', lambda r: r['controller_step_us']['manipulator']['median'],
     '<= 20', lambda v: v <= 20),
    ('platform controller step [us] (median)', lambda r: r['controller_step_us']['platform']['median'],
     '<= 20', lambda v: v <= 20),
    ('in-process sim at 1 kHz [x real time] (median)', lambda r: r['inprocess_rtf']['median'], '>= 50',
     lambda v: v >= 50),
    ('lockstep graph at 100 Hz [x real time]', lambda r: r['lockstep_rtf']['100']['median'], '>= 20',
     lambda v: v >= 20),
    ('real time 500 Hz: p99 latency [ms]', lambda r: r['realtime']['500'][r['executor_choice']]['latency_ms']['p99'],
     '<= 2', lambda v: v <= 2),
    ('real time 500 Hz: missed periods', lambda r: r['realtime']['500'][r['executor_choice']]['missed_periods'],
     '0', lambda v: v == 0),
    ('recorder drops at the highest rate', lambda r: r['recorder']['published'] - r['recorder']['received'],
     '0', lambda v: v == 0),
    ('decoder [frames/s]', lambda r: r['decoder_frames_per_s']['median'], '>= 10x highest sensor rate (5000)',
     lambda v: v >= 5000),
]


def render_markdown(r: dict) -> str:
    m = r['machine']
    lines = [f"# Benchmarks ({m['date_utc']})", '',
             f"Machine: {m.get('cpu_model', m['machine'])}, {m['cpus']} cores; Python {m['python']}; "
             f"ROS 2 {m['ros_distro']} (rclpy {m['rclpy']}, {m['rmw']}). Figures compare only within this run.", '',
             '| figure | measured | target | met |', '|---|---|---|---|']
    for label, get, target, ok in TARGETS:
        try:
            v = get(r)
        except (KeyError, TypeError):
            lines.append(f'| {label} | not measured | {target} | - |')
            continue
        lines.append(f'| {label} | {v:.4g} | {target} | {"yes" if ok(v) else "NO"} |')
    if r.get('errors'):
        lines += ['', 'Benchmarks that failed to run: ' + ', '.join(f'{k} ({v})' for k, v in r['errors'].items())]
    for bench, data in r['raw'].items():
        notes = data.get('notes')
        if notes:
            lines += ['', f'**{bench}**: {notes}']
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    sys.exit(main())
