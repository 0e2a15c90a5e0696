"""``make sim --sweep``: the weld cycle over a matrix of cases, spread over all cores or a Dask cluster.

Each case is one weld goal (``wmm_sim.weld_loop``: the plant, sensors, drivers' conversions, both
controllers and the weld supervisor's maths, in-process without ROS), measured as ``make sim``
measures its run: ``wmm_sim.metrics`` (the rows for the case's goal, n/a where they cannot apply) and
``run_sim.verdict``. The matrix is seams x speeds x schedules x sensor models x control rates x
disturbances (:data:`AXES`; ``--quick``: :data:`QUICK_AXES`), at the run's profile, initial condition
and length; a case lasts what its goal needs (``run_sim.plan_run``) unless ``--duration`` caps it.

The cases run in a process pool (``--jobs N``, default every core this process may use) or, with
``--cluster ADDRESS``, on a Dask ``distributed`` scheduler (requirements/sweep.txt): the same
:func:`run_case` on the same case dicts, so the summary is the same. :func:`summary_markdown` gives one
table: per row, how many cases PASS / FAIL / n/a, its worst case (the figure farthest from the target,
:func:`row_figure`) and the failing cases by name; then one line per case. The exit status is the worst
case's verdict (crash > cut > aborted > target missed > ok, :data:`SEVERITY`).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass
from itertools import product
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence

#: the default matrix (216 cases; a 1 kHz case costs ten 100 Hz ones)
AXES: Dict[str, tuple] = {
    'seam': ('straight_arc_1m', 'arc_0p5m'),
    'speed_mm_s': (5.0, 7.5, 10.0),
    'schedule': ('default', 'thin_sheet'),
    'sensors': ('ideal', 'quantised', 'delayed'),
    'rate_hz': (50.0, 100.0, 1000.0),
    'disturbance': ('none', 'bounded_random'),
}
#: --quick: four cases at make sim's defaults but the speed and the disturbance
QUICK_AXES: Dict[str, tuple] = {
    'seam': ('straight_arc_1m',), 'speed_mm_s': (7.5, 10.0), 'schedule': ('default',),
    'sensors': ('quantised',), 'rate_hz': (100.0,), 'disturbance': ('none', 'sinusoid'),
}


@dataclass(frozen=True)
class Case:
    """One weld of the sweep (plain values: it crosses process and network boundaries as a dict)."""

    seam: str
    speed_mm_s: float
    schedule: str
    sensors: str
    rate_hz: float
    disturbance: str
    profile: str = 'production'
    ic: str = 'table2'
    length_m: float = 0.35
    duration_s: Optional[float] = None     # None: what the goal needs

    @property
    def name(self) -> str:
        return (f'{self.seam} {self.speed_mm_s:g}mm/s {self.schedule} {self.sensors} {self.rate_hz:g}Hz '
                f'{self.disturbance}' + (f' (cap {self.duration_s:g} s)' if self.duration_s else ''))


def make_cases(axes: Mapping[str, Sequence], **fixed) -> List[Case]:
    """Every combination of ``axes`` (keys: :data:`AXES`'), with the ``fixed`` fields of :class:`Case`."""
    keys = list(AXES)
    return [Case(**dict(zip(keys, values)), **fixed) for values in product(*(axes[k] for k in keys))]


# --- one case ------------------------------------------------------------------------------------------
def row_figure(key: str, metrics: Mapping[str, object]) -> Optional[float]:
    """How far a row's figure is from its target, larger = worse (None: the row has no figure)."""
    goal = metrics.get('goal') or {}
    sp = metrics.get('ee_speed_mm_s') or {}
    if key.startswith('converge'):
        ct = metrics.get('converge_time_s')
        return math.inf if ct is None else float(ct)
    if key.startswith('speed'):
        if sp.get('p5') is None:
            return math.inf
        v = float(goal.get('speed_mm_s', 7.5))
        return max(abs(sp['p5'] - v), abs(sp['p95'] - v))
    if key == 'e_mb_paper':
        vals = [metrics.get(k) for k in ('e4_final_mm', 'e5_final_mm', 'e6_final_deg')]
        return math.inf if None in vals else max(abs(float(x)) for x in vals)
    if key == 'e5_production':
        e5 = metrics.get('e5_final_mm')
        return math.inf if e5 is None else abs(float(e5))
    if key.startswith('posture'):
        p = metrics.get('posture_error_max_deg')
        return math.inf if p is None else float(p)
    return None


def run_case(case: Mapping[str, object]) -> dict:
    """One weld of the sweep from a :class:`Case` dict (a top-level function: a process pool and a
    Dask worker both call it): its verdict, status, rows and figures, never an exception."""
    from wmm_sim import run_sim
    c = Case(**case)
    t0 = time.perf_counter()
    out = {'case': dict(case), 'name': c.name}
    try:
        from wmm_sim.metrics import apply_applicability, compute_metrics, paper_claims, weld_metrics, weld_rows
        from wmm_sim.scenario import Scenario
        from wmm_sim.weld_loop import run_weld
        from wmm_control.weld_cycle import PHASES
        goal, plan = run_sim.plan_run(c.seam, c.profile, 'weld', c.speed_mm_s * 1e-3, c.length_m, c.schedule)
        sc = Scenario(seam=c.seam, duration_s=float(c.duration_s or plan['duration_s']), profile=c.profile,
                      ic=c.ic, control_rate_hz=float(c.rate_hz), sensors=c.sensors, disturbance=c.disturbance)
        series, result, cut = run_weld(sc, c.speed_mm_s * 1e-3, c.length_m, c.schedule)
        metrics = compute_metrics(series, sc)
        metrics['goal'] = goal
        weld = weld_metrics(series, result)
        rows = apply_applicability(paper_claims(metrics) + weld_rows(weld), metrics)
        code, status = run_sim.verdict(True, rows, weld, cut)
        if cut:
            phase = PHASES[int(series['phase_index'][-1])]
            status = f'cut by its duration {sc.duration_s:g} s in phase {phase} (the weld did not finish)'
        out.update(code=code, status=status, outcome=weld.get('outcome'), reason=weld.get('reason'),
                   sim_time_s=metrics['sim_time_s'],
                   rows=[{k: r.get(k) for k in ('key', 'claim', 'kind', 'paper', 'measured', 'result', 'why',
                                             'label', 'label_target')} for r in rows],
                   figures={r['key']: row_figure(r['key'], metrics) for r in rows})
    except Exception as exc:            # a crash is this case's verdict, not the sweep's end
        out.update(code=run_sim.EXIT_BROKEN, status=f'crashed: {type(exc).__name__}: {exc}', rows=[], figures={})
    out['wall_s'] = time.perf_counter() - t0
    return out


# --- running them --------------------------------------------------------------------------------------
def default_jobs() -> int:
    """Every core this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:             # not Linux
        return os.cpu_count() or 1


class ClusterUnavailable(RuntimeError):
    """--cluster without the optional Dask packages, or a scheduler that cannot be reached."""


def run_cases(cases: Sequence[Case], jobs: int = 0, cluster: str = '',
              on_result: Callable[[dict, int, int], None] = lambda r, n, total: None,
              results: Optional[list] = None) -> List[dict]:
    """Every case's :func:`run_case` result, in case order: on ``cluster`` (a Dask scheduler address)
    or in a process pool of ``jobs`` workers (0: :func:`default_jobs`). ``results`` (if given) collects
    them as they come, so an interrupt keeps the cases done."""
    got = results if results is not None else []
    dicts = [asdict(c) for c in cases]
    total = len(dicts)
    if cluster:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise ClusterUnavailable('--cluster needs the Dask distributed packages: '
                                     'pip install -r requirements/sweep.txt') from None
        try:
            client = Client(cluster, timeout='30s')
        except (OSError, TimeoutError) as exc:
            raise ClusterUnavailable(f'--cluster {cluster}: no Dask scheduler answered ({exc})') from None
        try:
            futures = client.map(run_case, dicts, pure=False)
            slot = {f.key: i for i, f in enumerate(futures)}
            for fut in as_completed(futures):
                got.append(dict(fut.result(), index=slot[fut.key]))
                on_result(got[-1], len(got), total)
        finally:
            client.close()
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed as done
        # forkserver: the workers fork from a clean server process, never from this one's threads
        # (a caller with rclpy's or a test runner's threads: fork would copy their locks)
        pool = ProcessPoolExecutor(max_workers=jobs or default_jobs(),
                                   mp_context=multiprocessing.get_context('forkserver'))
        try:
            futures = [pool.submit(run_case, d) for d in dicts]
            slot = {f: i for i, f in enumerate(futures)}
            for fut in done(futures):
                got.append(dict(fut.result(), index=slot[fut]))
                on_result(got[-1], len(got), total)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    return sorted(got, key=lambda r: r['index'])


# --- the summary -----------------------------------------------------------------------------------------
def _severity() -> Dict[int, int]:
    from wmm_sim import run_sim as R
    return {R.EXIT_OK: 0, R.EXIT_TARGET_MISSED: 1, R.EXIT_WELD_FAILED: 2, R.EXIT_CUT: 3, R.EXIT_BROKEN: 4}


def sweep_code(results: Iterable[dict]) -> int:
    """The worst case's exit status (crash > cut > aborted/cancelled > target missed > ok)."""
    sev = _severity()
    codes = [int(r['code']) for r in results]
    return max(codes, key=lambda c: sev.get(c, 5)) if codes else 0


def summarise(results: Sequence[dict]) -> List[dict]:
    """Per row (in table order): counts, the worst case and its figure, the failing cases' names."""
    rows: Dict[str, dict] = {}
    for r in results:
        for row in r.get('rows', []):
            s = rows.setdefault(row['key'], {'key': row['key'], 'claim': row.get('label') or row['claim'],
                                             'kind': row['kind'], 'target': row.get('label_target') or row['paper'],
                                             'PASS': 0, 'FAIL': 0, 'n/a': 0,
                                             'failing': [], 'worst': None})
            s[row['result']] += 1
            if row['result'] == 'FAIL':
                s['failing'].append(r['name'])
            if row['result'] == 'n/a':
                continue
            fig = (r.get('figures') or {}).get(row['key'])
            rank = (row['result'] == 'FAIL', -math.inf if fig is None else fig)
            if s['worst'] is None or rank > s['worst'][0]:
                s['worst'] = (rank, r['name'], row['measured'])
    return list(rows.values())


def summary_markdown(results: Sequence[dict], title: str, wall_s: float, where: str) -> str:
    from wmm_sim import run_sim as R
    names = {R.EXIT_OK: 'ok', R.EXIT_TARGET_MISSED: 'target missed', R.EXIT_WELD_FAILED: 'aborted',
             R.EXIT_CUT: 'cut', R.EXIT_BROKEN: 'crashed'}
    code = sweep_code(results)
    bad = [r for r in results if r['code'] != R.EXIT_OK]
    lines = [f'# Sweep: {title}', '',
             f'{len(results)} welds of the weld cycle in-process (wmm_sim.weld_loop) on {where}, wall '
             f'{wall_s:.1f} s. Verdict: exit {code} ({names.get(code, code)}); {len(bad)} case(s) not ok.', '',
             '| row | kind | target | PASS | FAIL | n/a | worst case | failing cases |', '|' + '---|' * 8]
    for s in summarise(results):
        worst = '-' if s['worst'] is None else f'{s["worst"][2]} ({s["worst"][1]})'
        failing = ', '.join(s['failing'][:5]) + (f' and {len(s["failing"]) - 5} more' if len(s['failing']) > 5 else '')
        lines.append(f'| {s["claim"]} | {s["kind"]} | {s["target"]} | {s["PASS"]} | {s["FAIL"]} | {s["n/a"]} | '
                     f'{worst} | {failing or "-"} |')
    lines += ['', '| case | exit | status | sim [s] | wall [s] |', '|' + '---|' * 5]
    for r in results:
        sim = r.get('sim_time_s')
        lines.append(f'| {r["name"]} | {r["code"]} | {r["status"]} | '
                     f'{"-" if sim is None else f"{sim:.1f}"} | {r["wall_s"]:.1f} |')
    return '\n'.join(lines) + '\n'


__all__ = ['AXES', 'QUICK_AXES', 'Case', 'make_cases', 'run_case', 'run_cases', 'row_figure', 'summarise',
           'summary_markdown', 'sweep_code', 'default_jobs', 'ClusterUnavailable']
