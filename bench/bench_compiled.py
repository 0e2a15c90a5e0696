#!/usr/bin/env python3
"""Another library for the composed lockstep's Python: the hot modules compiled with Cython.

The composed step is mostly interpreted Python around the maths (bench_composed's step accounting:
node glue, messaging, plant, sensors). This bench asks what compiling that Python buys, without
rewriting it: the modules of a step (``MODULES``: the nodes, the controllers' and the sim's maths, the
in-process bus, the bag writer) are compiled with Cython in pure-Python mode (no type declarations:
the same source, ``annotation_typing=False``) into a copy of the three packages, and the same
in-process runs as bench_composed (the composed graph at 100 Hz without the recorder, and make sim's
weld cycle with the recorder) run from that copy and from an uncompiled copy of the same sources,
interleaved, each in a fresh process.

Cython is not a dependency of the product: ``make bench`` installs it (``requirements/bench.txt``,
pinned) before it enters the private network namespace. Opt-in (about 10 minutes: the compile alone takes ~5 on 2 cores): ``make bench ARGS="--only compiled"``.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
PACKAGES = ('wmm_control', 'wmm_drivers', 'wmm_sim')
#: the modules a composed step runs through (cProfile of a make sim step), package-relative
MODULES = (
    'wmm_control/nodes/common.py', 'wmm_control/nodes/manipulator_controller.py',
    'wmm_control/nodes/platform_controller.py', 'wmm_control/nodes/weld_supervisor.py',
    'wmm_control/step_sync.py', 'wmm_control/weld_monitor.py', 'wmm_control/weld_cycle.py',
    'wmm_control/manipulator_controller.py', 'wmm_control/sliding_mode.py', 'wmm_control/estimation.py',
    'wmm_control/kinematics.py', 'wmm_control/platform_model.py', 'wmm_control/joint_limits.py',
    'wmm_drivers/conversions.py', 'wmm_sim/nodes/sim_node.py', 'wmm_sim/sim_core.py', 'wmm_sim/plant.py',
    'wmm_sim/sensors.py', 'wmm_sim/seams.py', 'wmm_sim/inprocess_bus.py', 'wmm_sim/bag/writer.py',
    'wmm_sim/nodes/recorder.py', 'wmm_sim/composed.py')

SETUP = """
import os
import sys
from setuptools import setup
from Cython.Build import cythonize
setup(ext_modules=cythonize(sys.argv.pop().split(','), language_level=3, nthreads=os.cpu_count() or 1, quiet=True,
                            compiler_directives={'binding': True, 'annotation_typing': False}))
"""

MEASURE = """
import json, sys, tempfile
from pathlib import Path
sys.path.insert(0, {bench!r})
from wmm_sim.dds_isolation import apply_local_dds_env
apply_local_dds_env()
import wmm_control.nodes.common as probe
from bench_common import composed_weld
with tempfile.TemporaryDirectory() as d:
    a = composed_weld(Path(d), {plain_s!r}, 100.0)
    b = composed_weld(Path(d), 60.0, 100.0, recorder=True, weld_length_m={weld_m!r})
print('RESULT ' + json.dumps(dict(module=probe.__file__, composed=a['real_time_factor'],
      composed_cpu_ms=a['cpu_ms_per_step'], weld=b['stepping_real_time_factor'], weld_cpu_ms=b['cpu_ms_per_step'],
      weld_completed=bool(b['completed']))), flush=True)
"""


def cython_version() -> str:
    try:
        import Cython
    except ImportError:
        raise SystemExit('bench_compiled: Cython is not installed: run it through make bench '
                         '(ARGS="--only compiled"), which installs requirements/bench.txt') from None
    return Cython.__version__


def copy_sources(dst: Path) -> None:
    for p in PACKAGES:
        shutil.copytree(REPO / p / p, dst / p, ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))


def compile_copy(dst: Path) -> float:
    t0 = time.monotonic()
    (dst / 'setup_cython.py').write_text(SETUP)
    subprocess.run([sys.executable, 'setup_cython.py', 'build_ext', '--inplace', ','.join(MODULES)], cwd=dst,
                   check=True, stdout=subprocess.DEVNULL)
    missing = [m for m in MODULES if not list((dst / m).parent.glob(Path(m).stem + '.*.so'))]
    if missing:
        raise RuntimeError(f'not compiled: {missing}')
    return time.monotonic() - t0


def measure(src: Path, plain_s: float, weld_m: float) -> dict:
    env = dict(os.environ, PYTHONPATH=f'{src}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    code = MEASURE.format(bench=str(HERE), plain_s=plain_s, weld_m=weld_m)
    out = subprocess.run([sys.executable, '-c', code], env=env, text=True, capture_output=True)
    line = next((x for x in out.stdout.splitlines() if x.startswith('RESULT ')), None)
    if out.returncode != 0 or line is None:
        raise RuntimeError(f'measurement from {src} failed (exit {out.returncode}): {out.stderr[-2000:]}')
    return json.loads(line[len('RESULT '):])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True, help='JSON output path')
    ap.add_argument('--reps', type=int, default=3, help='interleaved pairs (interpreted, compiled)')
    ap.add_argument('--quick', action='store_true', help='1 pair, 5 s composed, a 0.05 m weld')
    a = ap.parse_args(argv)
    reps, plain_s, weld_m = (1, 5.0, 0.05) if a.quick else (a.reps, 20.0, 0.35)
    cython = 'cython ' + cython_version()
    runs = {'interpreted': [], 'compiled': []}
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        src = {'interpreted': tmp / 'interpreted', 'compiled': tmp / 'compiled'}
        for d in src.values():
            copy_sources(d)
        compile_s = compile_copy(src['compiled'])
        print(f'compiled {len(MODULES)} modules with {cython} in {compile_s:.0f} s', flush=True)
        for i in range(reps):
            for name in ('interpreted', 'compiled'):
                r = measure(src[name], plain_s, weld_m)
                if (r['module'].endswith('.py')) != (name == 'interpreted'):
                    raise RuntimeError(f'{name} run imported {r["module"]}')
                runs[name].append(r)
                print(f'pair {i + 1} {name:11s}: composed 100 Hz {r["composed"]:6.2f}x ({r["composed_cpu_ms"]:.3f} '
                      f'ms CPU/step), weld cycle + recorder {r["weld"]:6.2f}x ({r["weld_cpu_ms"]:.3f} ms CPU/step)',
                      flush=True)
    med = {n: {k: statistics.median(r[k] for r in rs) for k in ('composed', 'composed_cpu_ms', 'weld', 'weld_cpu_ms')}
           for n, rs in runs.items()}
    out = {'cython': cython, 'modules': list(MODULES), 'compile_s': compile_s, 'pairs': reps,
           'composed_s': plain_s, 'weld_m': weld_m, 'median': med, 'runs': runs,
           'compiled_over_interpreted': {k: med['compiled'][k] / med['interpreted'][k] for k in ('composed', 'weld')},
           'load_average_at_end': os.getloadavg(),
           'notes': 'compiled vs interpreted: the same copy of the sources, the modules of MODULES compiled by '
                    'Cython in pure-Python mode (no types); each run a fresh process, the pairs interleaved; '
                    'composed = the composed graph at 100 Hz without the recorder (RTF from t_0), weld = make '
                    "sim's weld cycle in one process with the recorder (stepping RTF, the hold at t_1 excluded)"}
    print(f'median, interpreted -> compiled: composed {med["interpreted"]["composed"]:.2f}x -> '
          f'{med["compiled"]["composed"]:.2f}x, weld cycle {med["interpreted"]["weld"]:.2f}x -> '
          f'{med["compiled"]["weld"]:.2f}x', flush=True)
    Path(a.out).write_text(json.dumps(out, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
