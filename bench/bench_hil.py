#!/usr/bin/env python3
"""The ``--hil`` weld on this machine: where the CPU goes, and whether the streams keep up.

``make sim ARGS='--hil --cycle weld'`` runs eleven Python processes in real time (the sim with four
embedded board emulators, the weld-board emulator, five drivers, both controllers, the weld
supervisor, the recorder). In a fresh-clone ``make test`` its weld once aborted 'controller in safe
stop in acquire' on a touch stream 0.31-0.37 s old (HIL_INPUT_TIMEOUT_S 0.3). This measures, per
control rate, one short weld: the outcome and reason, the CPU share of every process (from
/proc/<pid>/stat, over the whole run and from the goal to its result) against the machine's cores, and
the sim's own timing statistics; at the first rate also the baseline: the weld supervisor and the
recorder spinning their rclpy executors (WMM_SPIN_LOOP=executor), the loops they had before.

    scripts/localnet.sh python bench/bench_hil.py --out /tmp/hil.json [--rates 100 50] [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TICK = os.sysconf('SC_CLK_TCK')


def _children(root: int) -> dict:
    """pid -> (label, cpu seconds) of every descendant of ``root`` (a ROS node: its __node:= name)."""
    kids: dict = {}
    parent = {}
    for d in Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / 'stat').read_text()
            fields = stat[stat.rindex(')') + 2:].split()
            parent[int(d.name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / TICK,
                                   (d / 'cmdline').read_bytes().split(b'\0'))
        except (OSError, ValueError, IndexError):
            continue
    for pid, (ppid, cpu, argv) in parent.items():
        p = ppid
        while p and p != root and p in parent:
            p = parent[p][0]
        if p != root:
            continue
        label = next((a.decode().split(':=', 1)[1] for a in argv if a.startswith(b'__node:=')), None)
        if label is None:
            label = os.path.basename(argv[0].decode()) if argv and argv[0] else str(pid)
            if label.startswith('python') and len(argv) > 2:
                label = argv[2].decode() if argv[1] == b'-m' else os.path.basename(argv[1].decode())
        kids[pid] = (label, cpu)
    return kids


def hil_weld(tmp: Path, rate_hz: float, length_m: float, timeout_s: float = 600.0, baseline: bool = False) -> dict:
    """One --hil weld; ``baseline``: the supervisor and the recorder spin their executors (the loop they had
    before they drained their inputs through one wait set, wmm_control.nodes.direct_wait)."""
    from wmm_control.nodes.direct_wait import BASELINE_ENV
    out = tmp / f'hil-{rate_hz:g}-{"baseline" if baseline else "now"}'
    env = dict(os.environ)
    env.pop(BASELINE_ENV, None)
    if baseline:
        env[BASELINE_ENV] = 'executor'
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, '-m', 'wmm_sim.run_sim', '--hil', '--cycle', 'weld',
                             '--length', str(length_m), '--rate', f'{rate_hz:g}', '--duration', '120',
                             '--out', str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env)
    import threading
    lines: list = []                                 # (wall, line) of run_sim's output, read as it comes
    reader = threading.Thread(target=lambda: [lines.append((time.monotonic(), ln)) for ln in proc.stdout],
                              daemon=True)
    reader.start()
    cpu: dict = {}                                   # pid -> (label, newest cpu seconds)
    samples = []                                     # (wall, {label: cpu seconds}) every 0.5 s
    while proc.poll() is None:
        for pid, (label, sec) in _children(proc.pid).items():
            cpu[pid] = (cpu[pid][0] if pid in cpu else label, sec)     # a pid keeps its first label
        now: dict = {}
        for label, sec in cpu.values():
            now[label] = now.get(label, 0.0) + sec
        samples.append((time.monotonic(), now))
        if time.monotonic() - t0 > timeout_s:
            proc.kill()
        time.sleep(0.5)
    wall = time.monotonic() - t0
    reader.join(timeout=10)
    log = ''.join(ln for _, ln in lines)
    # the weld itself (from the goal to its result, not the start-up's imports): the demand the
    # scheduler had to meet while the streams ran, total and per process
    t_goal = next((t for t, ln in lines if 'weld goal to' in ln), None)
    t_end = next((t for t, ln in lines if 'run_sim: weld ' in ln and ('COMPLETED' in ln or 'ABORTED' in ln
                                                                        or 'CANCELLED' in ln)), None)
    peak, peak_per = 0.0, {}
    if t_goal is not None and t_end is not None:
        inside = [x for x in samples if t_goal <= x[0] <= t_end]
        if len(inside) >= 2:
            (ta, a), (tb, b) = inside[0], inside[-1]
            peak_per = {k: 100.0 * (b.get(k, 0.0) - a.get(k, 0.0)) / (tb - ta) for k in b}
            peak = sum(peak_per.values())
    per: dict = {}
    for label, sec in cpu.values():
        per[label] = per.get(label, 0.0) + sec
    shares = {k: round(100.0 * v / wall, 1) for k, v in sorted(per.items(), key=lambda kv: -kv[1])}
    run = (out / 'latest').resolve() if (out / 'latest').exists() else None
    metrics = json.loads((run / 'metrics.json').read_text()) if run and (run / 'metrics.json').exists() else {}
    stats = json.loads((run / 'sim_stats.json').read_text()) if run and (run / 'sim_stats.json').exists() else {}
    weld = metrics.get('weld') or {}
    return {'rate_hz': rate_hz, 'baseline_loops': baseline, 'exit_code': proc.returncode, 'outcome': weld.get('outcome'),
            'reason': weld.get('reason'), 'command_wall_s': wall, 'cpu_percent_of_one_core': shares,
            'cpu_total_percent': round(sum(shares.values()), 1), 'cores': os.cpu_count(),
            'weld_cpu_percent': round(peak, 1),
            'weld_cpu_per_process': {k: round(v, 1) for k, v in sorted(peak_per.items(), key=lambda kv: -kv[1])},
            'sim_stats': {k: stats[k] for k in ('missed_periods', 'real_time_factor', 'wall_time_s',
                                                'command_latency') if k in stats},
            'log_tail': log[-1500:] if weld.get('outcome') != 'COMPLETED' else ''}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True, help='JSON output path')
    ap.add_argument('--rates', type=float, nargs='+', default=[100.0, 50.0], help='control rates [Hz]')
    ap.add_argument('--length', type=float, default=0.03, help='weld length [m]')
    ap.add_argument('--quick', action='store_true', help='one rate (100 Hz), a 2 cm weld')
    a = ap.parse_args(argv)
    rates = [100.0] if a.quick else a.rates
    length = 0.02 if a.quick else a.length
    out = {'hil': {}, 'load_average_at_start': os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmpd:
        runs = [(f'{rate:g}', rate, False) for rate in rates]
        runs.insert(1, (f'{rates[0]:g} baseline', rates[0], True))   # the same rate, the loops before
        for key, rate, baseline in runs:
            r = out['hil'][key] = hil_weld(Path(tmpd), rate, length, baseline=baseline)
            print(f'--hil weld at {key} Hz: {r["outcome"]} {r["reason"] or ""}; CPU {r["cpu_total_percent"]:.0f} % '
                  f'of one core over {r["command_wall_s"]:.0f} s, during the weld {r["weld_cpu_percent"]:.0f} % '
                  f'({r["cores"]} cores = {100 * r["cores"]} %); per process during the weld: '
                  + ', '.join(f'{k} {v:.0f}' for k, v in r['weld_cpu_per_process'].items()), flush=True)
    out['load_average_at_end'] = os.getloadavg()
    Path(a.out).write_text(json.dumps(out, indent=2) + '\n')
    print(f'bench_hil: {a.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
