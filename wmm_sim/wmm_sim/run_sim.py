"""``make sim``: weld a seam in simulation with the whole ROS graph and report against the paper.

    make sim ARGS='--duration 60 --seam straight_arc_1m --profile production --ic table2 --rate 100
                   --sensors quantised --disturbance none [--realtime] [--hil] [--processes] [--out runs]
                   [--sweep] [--namespace NAME] [--view [--view-port 8765]]'

It starts the nodes of :func:`wmm_sim.graph.sim_graph` (sim, both controllers, recorder; ``--hil``: the
four drivers against the emulated boards) on a private ROS_DOMAIN_ID: in lockstep composed in ONE process
(``wmm_sim.composed``, each still a node of its own; ``--processes``: each node its own process), in real
time and with ``--hil`` each node its own process. It shows
progress (sim time, real-time factor, e1..e3), shuts everything down (SIGINT, wait, kill) and writes
``<out>/<timestamp>/`` (and the symlink ``<out>/latest``):

- ``bag/``: every /wmm topic, /diagnostics and /clock (rosbag2 MCAP, ``wmm_sim.nodes.recorder``);
- ``series.npz``: the run's time series (``wmm_sim.series``). It is recorded by the sim node itself,
  one row per lockstep step, with the commands that gated the step: it cannot lose a sample the way
  a subscriber that does not gate the loop (a collector or the recorder under load) can;
- ``metrics.json``: ``wmm_sim.metrics.compute_metrics`` + wall_time_s + real_time_factor (+ the
  claims table rows and the sim's run statistics); ``plots/*.png`` (not with ``--no-plots``); ``logs/``
  (one per process).

The run lasts what its goal needs (:func:`planned_duration`: the weld's length at its speed, the
cycle's phases with their timeouts, a margin; ``--cycle none``: 60 s); ``--duration`` caps it instead.
At the end it prints each row of the results table (``wmm_sim.metrics``: the paper's claims and the
production targets for the goal that was asked, the cycle's rows) beside this run's value,
PASS/FAIL/n/a, and the exit status is the verdict (:func:`verdict`):

- 0 (EXIT_OK): the run completed (with the cycle: the weld COMPLETED) and every applicable row passed;
- 1 (EXIT_BROKEN): the graph broke (a process died, a stall, a start-up timeout, a crash);
- 2 (EXIT_USAGE): a bad option;
- 3 (EXIT_TARGET_MISSED): completed, a row FAILed (the last line names them);
- 4 (EXIT_WELD_FAILED): the weld was ABORTED or CANCELLED (the last line gives the reason);
- 5 (EXIT_CUT): the duration ran out before the weld was done (the last line says ``cut by``).

Interrupted (SIGINT/SIGTERM) it shuts the graph down, writes and reports what was simulated until
then (bag, series, metrics with ``completed: false``, plots) and exits 0, its last line
``run_sim: interrupted (NOT completed) ...: results in DIR`` saying what was written (issue 16: every
executable exits 0 after a clean shutdown).

``--sweep`` welds the weld cycle over seams x speeds x schedules x sensor models x rates x disturbances
(``wmm_sim.sweep``; ``--quick``: four cases) in-process (``wmm_sim.weld_loop``: the same plant, sensors,
controller and supervisor maths without ROS), spread over every core (``--jobs N``) or sent to a Dask
scheduler (``--cluster ADDRESS``), and writes one summary (``sweep.md``: each row's worst case and the
failing cases by name) + ``sweep.json``; its exit status is the worst case's verdict.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Dict, List, Optional, Sequence

EXIT_OK, EXIT_BROKEN, EXIT_USAGE = 0, 1, 2
EXIT_TARGET_MISSED, EXIT_WELD_FAILED, EXIT_CUT = 3, 4, 5
EXIT_INTERRUPTED = 0     # a requested, clean shutdown (issue 16); the last line says what was written
DEFAULT_LENGTH_M = 0.35  # 47 s of travel at 7.5 mm/s + acquire and flows: about a minute of sim time
PAPER_DURATION_S = 60.0  # --cycle none: the paper's simulation (its figures)
DURATION_MARGIN = (5.0, 0.1)   # planned duration: + max(5 s, 10 %) over what the goal needs


class UsageError(Exception):
    """A bad option or value: one sentence (with the valid values); exit code 2."""


def registries() -> Dict[str, Sequence[str]]:
    """The valid values of each choice option, from the modules that define them."""
    from wmm_control.params import PROFILES
    from wmm_sim.plant import DISTURBANCE_KINDS
    from wmm_sim.scenario import INITIAL_CONDITIONS
    from wmm_sim.seams import SEAMS
    from wmm_sim.sensors import SENSOR_MODES
    return {'--seam': sorted(SEAMS), '--profile': sorted(PROFILES), '--ic': sorted(INITIAL_CONDITIONS),
            '--sensors': list(SENSOR_MODES), '--disturbance': list(DISTURBANCE_KINDS)}


class _Parser(argparse.ArgumentParser):
    def error(self, message):          # argparse's multi-line usage error -> one sentence, exit 2
        raise UsageError(_sentence(message))


def _sentence(message: str) -> str:
    m = message.strip()
    if m.startswith('unrecognized arguments:'):
        return (f'unknown option {m.split(":", 1)[1].strip()}; valid options: --duration, --seam, --profile, '
                '--ic, --rate, --sensors, --disturbance, --realtime, --hil, --processes, --out, --sweep, --namespace, '
                '--view, --view-port, --cycle, --length, --schedule, --speed, --quick, --jobs, --cluster')
    if m.startswith('argument '):
        opt, _, why = m[len('argument '):].partition(': ')
        opt = opt.split('/')[-1]
        if why.startswith('expected one argument'):
            return f'option {opt} needs a value'
        return f'option {opt}: {why}'
    return m[0].upper() + m[1:] if m else 'bad command line'


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog='make sim ARGS=...', description='Weld a seam in simulation with the whole ROS graph '
                'and compare the run with the paper\'s claims.')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='cap on the simulated time [s] (default: what the goal needs, planned_duration; '
                        f'--cycle none: {PAPER_DURATION_S:g})')
    p.add_argument('--seam', default='straight_arc_1m', metavar='NAME', help='seam of the path library')
    p.add_argument('--profile', default='production', metavar='paper|production',
                   help='controller profile (default production)')
    p.add_argument('--ic', default='table2', metavar='table2|text', help='initial condition (default table2)')
    p.add_argument('--rate', type=float, default=100.0, metavar='HZ', help='control rate [Hz] (default 100)')
    p.add_argument('--sensors', default='quantised', metavar='ideal|quantised|delayed',
                   help='sensor model (default quantised)')
    p.add_argument('--disturbance', default='none', metavar='NAME', help='platform disturbance (default none)')
    p.add_argument('--realtime', action='store_true', help='wall-clock pacing (default: lockstep)')
    p.add_argument('--hil', action='store_true', help='drivers against emulated boards on ptys (real time)')
    p.add_argument('--processes', action='store_true',
                   help='lockstep: one process per node (default: the nodes composed in one process, '
                        'wmm_sim.composed; real time and --hil are always one process per node)')
    from wmm_sim.composed import DEFAULT_LOOP, USER_LOOPS
    p.add_argument('--loop', default=DEFAULT_LOOP, choices=USER_LOOPS,
                   help=f"composed lockstep: how its nodes talk to each other (default {DEFAULT_LOOP}: node to "
                        "node in the process, DDS only for readers outside it, wmm_sim.inprocess_bus; wait: "
                        "every message through DDS, one wait set, for a publisher outside the process on the "
                        "robot's own topics)")
    p.add_argument('--out', default='runs', metavar='DIR', help='output directory (default runs)')
    p.add_argument('--no-plots', dest='plots', action='store_false',
                   help='write no plots/*.png (about 5 s of matplotlib after a short run; the series, the bag '
                        'and metrics.json hold the same data, `make plot BAG=...` draws them later)')
    p.add_argument('--sweep', action='store_true',
                   help='weld the cycle over seams x speeds x schedules x sensors x rates x disturbances, '
                        'in-process, one summary (wmm_sim.sweep)')
    p.add_argument('--quick', action='store_true', help='--sweep: the four cases of wmm_sim.sweep.QUICK_AXES')
    p.add_argument('--jobs', type=int, default=0, metavar='N',
                   help='--sweep: worker processes (default: every core this process may use)')
    p.add_argument('--cluster', default='', metavar='ADDRESS',
                   help='--sweep: send the cases to this Dask distributed scheduler (tcp://HOST:PORT; '
                        'requirements/sweep.txt) instead of the process pool')
    p.add_argument('--namespace', default='', metavar='NAME',
                   help="the simulated robot's namespace: every name of its graph under /NAME (default: root)")
    p.add_argument('--view', action='store_true',
                   help='serve the graph to Foxglove over WebSocket on 127.0.0.1 (foxglove_view)')
    p.add_argument('--view-port', type=int, default=8765, metavar='PORT',
                   help='port of --view on the host\'s 127.0.0.1 (default 8765)')
    from wmm_sim.graph import MAIN_JOB_CYCLE
    p.add_argument('--cycle', default=MAIN_JOB_CYCLE, metavar='weld|none',
                   help='weld (default): the weld supervisor in the graph, the run welds through one Weld goal '
                        '(the run ends when the cycle is done; --duration caps it); none: the reference moves '
                        'from t_0, as in the paper\'s simulation (its figures)')
    p.add_argument('--length', type=float, default=DEFAULT_LENGTH_M, metavar='M',
                   help=f'--cycle weld: the goal\'s length [m] (default {DEFAULT_LENGTH_M:g}: about a minute of '
                        f'simulated time at 7.5 mm/s; 0: to the seam\'s end)')
    p.add_argument('--schedule', default='', metavar='NAME', help='--cycle weld: the weld schedule (default: default)')
    p.add_argument('--board-fault', dest='board_faults', action='append', default=[], metavar='KIND@WHERE',
                   help="weld-board fault along the seam (repeatable): 'voltage_drift@START_M:LENGTH_M[:VOLTS]' "
                        "(the arc voltage drifts out of its window there), 'arc_loss@M' (the arc goes out "
                        'with the contactor closed at M); distances from where the arc was struck')
    p.add_argument('--speed', default=None, metavar='SPEED',
                   help="--cycle weld: the goal's travel speed, mm/s or m/s as the weld client takes it "
                        "(7.5mm/s, 0.0075m/s; default: the schedule's, else the profile's v_R)")
    return p


def parse_args(argv: Sequence[str]):
    """Parsed and validated options; :class:`UsageError` with one sentence otherwise."""
    a = build_parser().parse_args(list(argv))
    reg = registries()
    for opt, value in (('--seam', a.seam), ('--profile', a.profile), ('--ic', a.ic), ('--sensors', a.sensors),
                       ('--disturbance', a.disturbance)):
        if value not in reg[opt]:
            raise UsageError(f'{opt} {value!r} is not valid; valid values: {", ".join(reg[opt])}')
    from wmm_sim.scenario import CONTROL_RATE_RANGE, DURATION_RANGE
    a.duration_given = a.duration is not None
    if a.duration_given and not (math.isfinite(a.duration) and DURATION_RANGE[0] <= a.duration <= DURATION_RANGE[1]):
        raise UsageError(f'--duration {a.duration:g} is not valid; valid values: seconds in '
                         f'[{DURATION_RANGE[0]:g}, {DURATION_RANGE[1]:g}]')
    if not (math.isfinite(a.rate) and CONTROL_RATE_RANGE[0] <= a.rate <= CONTROL_RATE_RANGE[1]):
        raise UsageError(f'--rate {a.rate:g} is not valid; valid values: Hz in '
                         f'[{CONTROL_RATE_RANGE[0]:g}, {CONTROL_RATE_RANGE[1]:g}]')
    from wmm_control.topics import normalize_namespace
    try:
        a.namespace = normalize_namespace(a.namespace)
    except ValueError as exc:
        raise UsageError(f'--namespace: {exc}') from None
    if a.sweep and (a.realtime or a.hil or a.view):
        raise UsageError('--sweep runs in-process and cannot be combined with --realtime, --hil or --view')
    if not a.sweep and (a.quick or a.jobs or a.cluster):
        raise UsageError('--quick, --jobs and --cluster go with --sweep')
    if a.jobs < 0:
        raise UsageError(f'--jobs {a.jobs} is not valid; valid values: a number of processes >= 1 (0: every core)')
    from wmm_sim.graph import CYCLES
    if a.cycle not in CYCLES:
        raise UsageError(f'--cycle {a.cycle!r} is not valid; valid values: {", ".join(CYCLES)}')
    from wmm_control.weld_cli import UsageError as WeldUsage, parse_speed
    try:
        a.speed = parse_speed(a.speed) if a.speed is not None else 0.0
    except WeldUsage as exc:
        raise UsageError(str(exc)) from None
    if not (math.isfinite(a.length) and a.length >= 0):
        raise UsageError(f'--length {a.length:g} is not valid; valid values: metres >= 0 (0: to the seam\'s end)')
    from wmm_sim.board_faults import parse as parse_board_fault
    for text in a.board_faults:
        try:
            parse_board_fault(text)
        except ValueError as exc:
            raise UsageError(f'--board-fault: {exc}') from None
    if a.board_faults and a.hil:
        raise UsageError("--board-fault places faults along the seam in the sim's own weld board; with --hil "
                         'the weld board is the board_emulators node (its inject parameter)')
    if not 1 <= a.view_port <= 65535:
        raise UsageError(f'--view-port {a.view_port} is not valid; valid values: 1..65535')
    try:
        a.goal, a.plan = plan_run(a.seam, a.profile, a.cycle, a.speed, a.length, a.schedule)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not a.duration_given:
        a.duration = a.plan['duration_s']
        if a.duration > DURATION_RANGE[1]:
            raise UsageError(f'the goal needs {a.duration:.0f} s of simulated time, more than the '
                             f'{DURATION_RANGE[1]:g} s a run may last; give --duration S (or a shorter --length)')
    try:
        a.scenario = scenario_of(a)
    except ValueError as exc:
        raise UsageError(f'{exc}') from None
    return a


def planned_duration(schedule, speed: float, length: float) -> Dict[str, float]:
    """[s] what a weld of ``length`` [m] at ``speed`` [m/s] needs under ``schedule``, phase by phase:
    each open-ended phase its timeout (the cycle aborts itself there), the fixed ones their time,
    travel length / speed + the ramp up's lost half (v / 2a) and the ramp down (v / d), then a margin
    of max(5 s, 10 %). ``duration_s`` is the sum."""
    s, v = schedule, float(speed)
    parts = {'checks': s.checks_timeout_s, 'acquire': s.acquire_timeout_s, 'pre_flow': s.pre_flow_s,
             'arc_start': s.arc_establish_timeout_s,
             'travel': length / v + v / (2.0 * s.acceleration), 'ramp_down': v / s.deceleration,
             'crater_fill': s.stop_timeout_s + s.crater_fill_s, 'post_flow': s.post_flow_s}
    need = sum(parts.values())
    parts['margin'] = max(DURATION_MARGIN[0], DURATION_MARGIN[1] * need)
    parts['duration_s'] = need + parts['margin']
    return parts


def plan_run(seam: str, profile: str, cycle: str, speed: float, length: float, schedule: str):
    """(goal, plan) of a run: the goal its rows measure (``wmm_sim.metrics.goal_of``) and its planned
    duration (``--cycle none``: the paper's 60 s). ValueError with the reason for a goal the weld
    supervisor would reject (unknown schedule, a speed above its max_travel_speed)."""
    from wmm_sim.metrics import goal_of
    if cycle != 'weld':
        goal = goal_of(profile)
        return goal, {'duration_s': PAPER_DURATION_S}
    from wmm_control.params import load_profile
    from wmm_control.weld_cycle import GoalError, resolve_goal
    from wmm_control.weld_schedule import DEFAULT_NAME, ScheduleError, default_path, load_schedules
    from wmm_sim.seams import make_seam
    try:
        schedules = load_schedules(str(default_path()))
    except ScheduleError as exc:
        raise ValueError(f'--schedule: {exc}') from None
    name = schedule or DEFAULT_NAME
    if name not in schedules:
        raise ValueError(f'--schedule {name!r} is not valid; valid values: {", ".join(sorted(schedules))}')
    try:
        g = resolve_goal(float(speed), float(length), schedules[name], load_profile(profile).v_R)
    except GoalError as exc:
        raise ValueError(f'the weld goal would be rejected: {exc}') from None
    sm = make_seam(seam)
    travel = g.length or max(0.0, sm.length - sm.s_start)
    goal = goal_of(profile, g.travel_speed, name, g.length)
    goal['travel_m'] = travel
    return goal, planned_duration(schedules[name], g.travel_speed, travel)


def verdict(completed: bool, rows: Sequence[dict], weld: Optional[dict], cut: bool) -> tuple:
    """(exit status, what the last line says) of a run that was not broken: cut by the duration,
    the weld ABORTED/CANCELLED, a row FAILed (named), else EXIT_OK."""
    from wmm_sim.metrics import failed_rows
    if cut:
        return EXIT_CUT, 'cut'
    if weld is not None and weld.get('outcome') != 'COMPLETED':
        return EXIT_WELD_FAILED, f'weld {weld.get("outcome") or "not finished"}: {weld.get("reason") or "no result"}'
    if not completed:
        return EXIT_BROKEN, 'NOT completed'
    failed = failed_rows(list(rows))
    if failed:
        return EXIT_TARGET_MISSED, 'completed, target missed: ' + '; '.join(str(r['claim']) for r in failed)
    return EXIT_OK, 'completed'


def scenario_of(a, **override):
    from wmm_sim.scenario import Scenario
    kw = dict(seam=a.seam, duration_s=float(a.duration), profile=a.profile, ic=a.ic,
              control_rate_hz=float(a.rate), sensors=a.sensors, disturbance=a.disturbance)
    kw.update(override)
    return Scenario(**kw)


# ---------------------------------------------------------------------------------- output dir
def make_run_dir(out: str, now: Optional[datetime] = None) -> Path:
    """``<out>/<YYYYmmdd-HHMMSS>[-n]/`` (+ ``<out>/latest`` -> it)."""
    base = Path(out)
    base.mkdir(parents=True, exist_ok=True)
    stamp = (now or datetime.now()).strftime('%Y%m%d-%H%M%S')
    run = base / stamp
    n = 1
    while run.exists():
        n += 1
        run = base / f'{stamp}-{n}'
    run.mkdir()
    latest = base / 'latest'
    try:
        if latest.is_symlink() or latest.exists():
            latest.unlink()
        latest.symlink_to(run.name)
    except OSError:
        pass                        # a file system without symlinks: the run dir is printed anyway
    return run


def _json_default(x):
    import numpy as np
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    return str(x)


def write_json(path: Path, data) -> None:
    path.write_text(json.dumps(data, indent=2, default=_json_default) + '\n')


def report(series, scenario, run_dir: Path, wall_time_s: float, extra: Optional[dict] = None,
           plots: bool = True, out=print) -> dict:
    """metrics.json (+ claims) and plots of a finished run; prints the claims table; returns metrics."""
    from wmm_sim.metrics import claims_table, compute_metrics, paper_claims
    from wmm_sim.metrics import apply_applicability
    metrics = compute_metrics(series, scenario)
    metrics['wall_time_s'] = float(wall_time_s)
    metrics['real_time_factor'] = (metrics['sim_time_s'] / wall_time_s) if wall_time_s > 0 else None
    if extra and extra.get('goal'):
        metrics['goal'] = extra['goal']
    rows = paper_claims(metrics)
    if extra and extra.get('weld'):
        from wmm_sim.metrics import weld_rows
        rows += weld_rows(extra['weld'])
        if extra['weld'].get('quality'):
            from wmm_sim.metrics import quality_rows
            rows += quality_rows(extra['weld']['quality'])
    rows = apply_applicability(rows, metrics)
    metrics['claims'] = rows
    if extra:
        metrics.update(extra)
    write_json(run_dir / 'metrics.json', metrics)
    if plots:
        try:
            from wmm_sim.plots import make_figures
            written = make_figures(series, run_dir / 'plots', title=scenario.name,
                                   on_skip=lambda name, miss: out(f'plots: skipped {name} (missing {", ".join(miss)})'))
            out(f'plots: {len(written)} figures in {run_dir / "plots"}')
        except Exception as exc:  # plotting must never lose a finished run's metrics
            out(f'plots: not written ({type(exc).__name__}: {exc})')
    out('')
    out(claims_table(rows))
    return metrics


# ---------------------------------------------------------------------------------- the graph run
class _Operator:
    """``--cycle weld``: the operator of the run. Once the weld supervisor's checks pass (its /diagnostics;
    a lockstep sim holds at t_1 meanwhile) it sends one Weld goal through the action, as the ``weld``
    client does (``wmm_control.nodes.weld_client.send_goal``), prints the phases and keeps the result."""

    READY_TIMEOUT_S = 120.0

    def __init__(self, node, a, out=print):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.action import ActionClient
        from wmm_control import topics
        from wmm_control.nodes.weld_client import watch_goal_status
        from wmm_msgs.action import Weld
        self.Weld, self.out, self.a = Weld, out, a
        name = topics.local(topics.WELD_ACTION)
        self.client = ActionClient(node, Weld, name)
        self.goal_status = watch_goal_status(node, name)
        self.action_name = node.resolve_topic_name(name)
        self.checks = None
        self.handle = None
        self.result_future = None
        self.result: Optional[dict] = None
        self.phase = ''
        self.t0 = time.monotonic()
        node.create_subscription(DiagnosticArray, topics.local(topics.DIAGNOSTICS), self._on_diag, 50)

    def _on_diag(self, arr) -> None:
        for st in arr.status:
            values = {kv.key: kv.value for kv in st.values}
            if values.get('action') == self.action_name:
                self.checks = values.get('checks')

    def _on_feedback(self, msg) -> None:
        fb = msg.feedback
        if fb.phase != self.phase:
            self.phase = fb.phase
            self.out(f'\nrun_sim: weld: {fb.phase} (distance {fb.distance:.4f} m)')

    def step(self, spin) -> bool:
        """One turn of the run loop; False if the weld cannot start."""
        if self.handle is not None:
            if self.result_future is not None and self.result_future.done() and self.result is None:
                self._take(self.result_future.result())
            return True
        if self.checks != 'pass' or not self.client.server_is_ready():
            if time.monotonic() - self.t0 > self.READY_TIMEOUT_S:
                self.out(f'\nrun_sim: the weld supervisor is not ready after {self.READY_TIMEOUT_S:.0f} s '
                         f'(checks: {self.checks})')
                return False
            return True
        from wmm_control.nodes.weld_client import send_goal
        a = self.a
        goal = self.Weld.Goal(travel_speed=float(a.speed), length=float(a.length), schedule=a.schedule)
        deadline = time.monotonic() + 30.0
        self.out(f'\nrun_sim: weld goal to {self.action_name}: schedule {a.schedule or "default"}, '
                 + (f'{a.length:g} m' if a.length > 0 else "to the seam's end"))
        handle = send_goal(self.client, self.Weld, goal, self.goal_status, spin,
                           lambda: time.monotonic() > deadline, feedback_callback=self._on_feedback)
        if handle is None or not handle.accepted:
            self.out('run_sim: the weld goal was ' + ('not answered' if handle is None else 'REJECTED')
                     + f' (checks: {self.checks})')
            return False
        self.handle = handle
        self.result_future = handle.get_result_async()
        return True

    def _take(self, res) -> None:
        from wmm_control.weld_cli import OUTCOMES
        r = res.result
        self.result = {'outcome': OUTCOMES.get(int(r.outcome), str(r.outcome)), 'reason': r.reason,
                       'distance': float(r.distance), 'duration': float(r.duration), 'e2_rms': float(r.e2_rms),
                       'verdict': r.verdict, 'heat_input_mean': float(r.heat_input_mean), 'record': r.record}
        self.result['restarts'] = int(r.restarts)      # arc lost in travel and struck again (arc_recovery)
        self.result['restart_lost_at'] = [float(x) for x in r.restart_lost_at]
        self.result['restart_restruck_at'] = [float(x) for x in r.restart_restruck_at]
        self.out(f'run_sim: weld {self.result["outcome"]}: {r.reason} (welded {r.distance:.4f} m)'
                 + (f', {r.restarts} arc restart(s)' if r.restarts else ''))
        if r.verdict:
            self.out(f'run_sim: weld record {r.record or "(not written)"}: {r.verdict}, mean heat input '
                     f'{r.heat_input_mean:.3f} kJ/mm')

    def wait_result(self, spin, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while self.result_future is not None and self.result is None and time.monotonic() < deadline:
            spin(0.05)
            if self.result_future.done():
                self._take(self.result_future.result())


class _Progress:
    """Reads the sim's /diagnostics (1 Hz) in this process: sim time, RTF, e1..e3, its state."""

    def __init__(self, node, namespace: str = ''):
        from diagnostic_msgs.msg import DiagnosticArray
        from wmm_control import topics
        self.latest: Dict[str, str] = {}
        self.message = ''
        self.level = None
        self.others: Dict[str, tuple] = {}
        self._sim = (namespace.strip('/') + '/' if namespace else '') + topics.SIM    # topics.diagnostic_name
        node.create_subscription(DiagnosticArray, topics.local(topics.DIAGNOSTICS), self._on, 50)

    def _on(self, msg) -> None:
        for st in msg.status:
            if st.name == self._sim:
                self.latest = {kv.key: kv.value for kv in st.values}
                self.message, self.level = st.message, st.level
            else:
                self.others[st.name] = (st.level, st.message)

    def line(self) -> str:
        v = self.latest
        if not v:
            return 'starting the graph ...'
        parts = [f't = {float(v.get("sim_time_s", 0)):7.2f} / {float(v.get("duration_s", 0) or 0):.0f} s']
        if 'real_time_factor' in v:
            parts.append(f'RTF {float(v["real_time_factor"]):5.2f}')
        if 'e1_mm' in v:
            parts.append(f'e1 {float(v["e1_mm"]):+6.2f} mm  e2 {float(v["e2_mm"]):+6.2f} mm  '
                         f'e3 {float(v["e3_deg"]):+6.2f} deg')
        if self.message and not self.message.startswith(('lockstep: running', 'realtime: running')):
            parts.append(self.message)
        return ' | '.join(parts)


def _resolve_topic(name: str, namespace: str) -> str:
    from wmm_control.topics import resolve
    return resolve(name, namespace)


def start_view(a, graph, run_dir: Path, out=print):
    """``--view``: the foxglove_view node on 127.0.0.1:PORT where this process runs, and, inside the
    private network namespace of localnet.sh, the namespace half of the relay that brings the host's
    127.0.0.1:PORT in (``scripts/sim.sh`` started the host half; ``wmm_sim.socket_relay``)."""
    from wmm_sim.attach import update_record
    from wmm_sim.socket_relay import unix_to_tcp
    port = int(a.view_port)
    proc = graph.start('wmm_sim', 'foxglove_view', params={'port': port}, label='foxglove_view',
                       namespace=getattr(a, 'namespace', ''))   # sees the robot's own topics
    url = f'ws://127.0.0.1:{port}'
    layout = Path(__file__).resolve().parents[1] / 'foxglove' / 'wmm_layout.json'
    if not layout.is_file():
        layout = Path('wmm_sim/foxglove/wmm_layout.json')
    view = {'port': port, 'url': url, 'pid': proc.pid}
    if os.environ.get('WMM_IN_LOCALNET') == '1':
        sock = os.environ.get('WMM_VIEW_SOCKET') or str(run_dir / 'view.sock')
        unix_to_tcp(sock, port).start()
        view['socket'] = sock
        if not os.environ.get('WMM_VIEW_SOCKET'):
            out(f'run_sim: the view is inside this run\'s network namespace; from the host: '
                f'python -m wmm_sim.socket_relay tcp-to-unix --port {port} --socket {sock}')
    update_record(run_dir, view=view)
    out(f'run_sim: live view: open {url} in Foxglove (Open connection -> Foxglove WebSocket), '
        f'layout {layout}')


def run_graph(a, run_dir: Path, out=print, startup_timeout_s: Optional[float] = None,
              stall_abort_s: float = 120.0) -> int:
    """Start the sim graph, wait for the weld to finish, report. Returns the exit code.

    ``startup_timeout_s`` (default: env WMM_SIM_STARTUP_TIMEOUT_S, else 120 s): the graph must have
    matched and run t_0 by then; a lockstep stall longer than ``stall_abort_s`` breaks the run."""
    if startup_timeout_s is None:
        startup_timeout_s = float(os.environ.get('WMM_SIM_STARTUP_TIMEOUT_S', 120))
    from wmm_sim.process_graph import RosGraph
    from wmm_sim.dds_isolation import apply_local_dds_env
    from wmm_sim.graph import SimOptions, check_graph, sim_graph
    from wmm_sim.sim_core import load_series

    domain = apply_local_dds_env()
    opts = SimOptions(seam=a.seam, duration_s=a.duration, profile=a.profile, ic=a.ic, control_rate_hz=a.rate,
                      sensors=a.sensors, disturbance=a.disturbance, realtime=a.realtime, hil=a.hil,
                      bag_dir=str(run_dir / 'bag'), series_path=str(run_dir / 'series.npz'),
                      stats_path=str(run_dir / 'sim_stats.json'), hil_dir=str(run_dir / 'hil'),
                      namespace=a.namespace, cycle=getattr(a, 'cycle', 'none'),
                      board_faults=tuple(getattr(a, 'board_faults', ())),
                      records_dir=str(run_dir / 'records'),
                      weld_inject=getattr(a, 'weld_inject', ''))     # a power-source fault armed at start
    specs = sim_graph(opts)
    problems = check_graph(specs)
    if problems:
        out('run_sim: the sim graph is inconsistent: ' + '; '.join(problems))
        return EXIT_BROKEN
    from wmm_sim.composed import deploy
    composed = opts.mode == 'lockstep' and not getattr(a, 'processes', False)
    launch = deploy(specs, composed, loop=a.loop)
    where = f', namespace {a.namespace}' if a.namespace else ''
    out(f'run_sim: {a.scenario.name}, {opts.mode}{where}' + (f', composed in one process (loop {a.loop})' if composed else '')
        + f', ROS_DOMAIN_ID {domain}, output {run_dir}')
    from wmm_sim.attach import write_record
    write_record(run_dir, domain)
    out(f'run_sim: ROS tools can join this run: scripts/attach.sh --run {run_dir} COMMAND '
        f'(e.g. scripts/attach.sh ros2 topic echo {_resolve_topic("/wmm/tracking_error", a.namespace)})')
    import rclpy
    rclpy.init()
    node = rclpy.create_node('wmm_run_sim')
    progress = _Progress(node, a.namespace)
    operator = _Operator(node, a, out) if opts.cycle == 'weld' else None
    graph = RosGraph(run_dir / 'logs')
    procs = {}
    code = EXIT_OK
    interrupted = []
    old = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))
    old_term = signal.signal(signal.SIGTERM, lambda *_: interrupted.append(True))
    t0 = time.monotonic()
    tty = sys.stdout.isatty()
    last_print = 0.0
    last_line = ''
    try:
        try:
            for s in launch:
                label = s.name or s.executable
                procs[label] = (s, graph.start_spec(s, label=label))
        except (FileNotFoundError, LookupError) as exc:    # not built / package not found
            out(f'run_sim: cannot start the graph: {exc}')
            return EXIT_BROKEN
        if a.view:
            start_view(a, graph, run_dir, out)
        sim_proc = procs[launch[0].name or launch[0].executable][1]
        started_at = None
        while True:
            rclpy.spin_once(node, timeout_sec=0.1)
            now = time.monotonic()
            if interrupted:
                out('\nrun_sim: interrupted, shutting the graph down')
                break
            if not sim_proc.alive():
                rc = sim_proc.popen.returncode
                if rc != 0:
                    out(f'\nrun_sim: the sim exited with code {rc}')
                    code = EXIT_BROKEN
                break
            dead = [name for name, (s, p) in procs.items() if s.required and not p.alive()]
            if dead:
                out('\nrun_sim: process(es) died: ' + ', '.join(
                    f'{n} (exit {procs[n][1].popen.returncode})' for n in dead))
                code = EXIT_BROKEN
                break
            if started_at is None and 'sim_time_s' in progress.latest and 'real_time_factor' in progress.latest:
                started_at = now
            if operator is not None and not operator.step(lambda dt: rclpy.spin_once(node, timeout_sec=dt)):
                code = EXIT_BROKEN
                break
            if started_at is None and now - t0 > startup_timeout_s:
                out(f'\nrun_sim: the graph did not start within {startup_timeout_s:.0f} s: {progress.message} '
                    f'(nodes seen: {", ".join(sorted(node.get_node_names()))})')
                code = EXIT_BROKEN
                break
            if progress.message.startswith('lockstep stalled'):
                try:
                    waited = float(progress.message.split()[2])
                except (IndexError, ValueError):
                    waited = 0.0
                if waited > stall_abort_s:
                    out(f'\nrun_sim: {progress.message}; giving up')
                    code = EXIT_BROKEN
                    break
            if now - last_print >= (0.5 if tty else 2.0):
                last_print = now
                line = progress.line()
                if tty:
                    sys.stdout.write('\r' + line[:160].ljust(160))
                    sys.stdout.flush()
                elif line != last_line:     # a log file: a line per new report, no repeats
                    out(line)
                last_line = line
        wall = (time.monotonic() - (started_at or t0))
        if operator is not None and code == EXIT_OK and not interrupted:   # (an interrupt exits 0 too)
            operator.wait_result(lambda dt: rclpy.spin_once(node, timeout_sec=dt), 10.0)
    finally:
        exit_codes = graph.stop_all(timeout=10.0)
        signal.signal(signal.SIGINT, old)
        signal.signal(signal.SIGTERM, old_term)
        # the probe's DDS teardown, bounded (exit_deadline: Fast DDS can livelock there); the results
        # are written after it, so a run that had to be cut there says EXIT_BROKEN, not success
        from wmm_control import exit_deadline
        exit_deadline.teardown_deadline(EXIT_BROKEN)
        node.destroy_node()
        rclpy.try_shutdown()
        exit_deadline.cancel()
    if tty:
        out('')
    if code == EXIT_BROKEN:
        out(graph.report(tail_lines=15))
    stats = {}
    stats_path = run_dir / 'sim_stats.json'
    if stats_path.is_file():
        stats = json.loads(stats_path.read_text())
        wall = stats.get('wall_time_s') or wall
    out('run_sim: processes stopped: ' + ', '.join(f'{k} {v}' for k, v in exit_codes.items()))
    series_path = run_dir / 'series.npz'
    series = load_series(series_path) if series_path.is_file() else None
    if series is None or len(series['t']) < 2:
        if interrupted and code == EXIT_OK:
            out(f'run_sim: interrupted (NOT completed) before the weld was simulated: no series; '
                f'written: {_written(run_dir)}; results in {run_dir}')
            return EXIT_INTERRUPTED
        out('run_sim: no series was written (the weld did not finish)' if series is None
            else 'run_sim: the series is empty')
        return EXIT_BROKEN
    # the sim reached its duration with the weld not done: cut by the duration, not a weld outcome
    at_duration = int(stats.get('steps') or 0) >= int(stats.get('n_steps') or 0)
    cut = (operator is not None and operator.result is None and bool(stats.get('completed')) and at_duration
           and code == EXIT_OK and not interrupted)
    extra = {'sim_stats': stats, 'completed': bool(stats.get('completed')) and not cut, 'mode': opts.mode,
             'ros_domain_id': domain, 'process_exit_codes': exit_codes, 'cycle': opts.cycle,
             'goal': getattr(a, 'goal', None), 'plan': getattr(a, 'plan', None), 'cut_by_duration': cut}
    if operator is not None:
        from wmm_sim.metrics import weld_metrics
        extra['weld'] = weld_metrics(series, operator.result)
        quality = weld_quality_of_run(run_dir, operator.result, plots=a.plots, out=out)
        if quality is not None:
            extra['weld']['quality'] = quality
    metrics = report(series, a.scenario, run_dir, wall, extra, plots=a.plots, out=out)
    if interrupted and code == EXIT_OK:
        out(f'\nrun_sim: interrupted (NOT completed) at sim t = {float(series["t"][-1]):.2f} s: wall {wall:.1f} s; '
            f'written: {_written(run_dir)}; results in {run_dir}')
        return EXIT_INTERRUPTED
    if code == EXIT_OK:
        code, status = verdict(bool(stats.get('completed')), metrics['claims'], extra.get('weld'), cut)
    else:
        status = 'NOT completed'
    if cut:
        from wmm_control.weld_cycle import PHASES
        idx = [int(i) for i in series['phase_index'] if 0 <= i < len(PHASES)] if 'phase_index' in series else []
        by = (f'--duration {a.duration:g} s' if getattr(a, 'duration_given', True)
              else f'the planned duration {a.duration:.1f} s')
        status = (f'cut by {by} at sim t = {float(series["t"][-1]):.2f} s in phase '
                  f'{PHASES[idx[-1]] if idx else "?"} (NOT completed: the weld did not finish)')
    held = float(stats.get('held_wall_s') or 0.0)
    out(f'\nrun_sim: {status}: wall {wall:.1f} s, '
        f'real-time factor {(stats.get("real_time_factor") or 0):.2f}'
        + (f' ({held:.1f} s of it held for the weld goal; '
           f'{(stats.get("stepping_real_time_factor") or 0):.2f} stepping)' if held > 0 else '')
        + f', stalls {stats.get("stalls", "?")}; results in {run_dir}')
    return code


def weld_quality_of_run(run_dir: Path, result: Optional[dict], plots: bool = True, out=print) -> Optional[dict]:
    """The weld record the supervisor wrote into ``run_dir/records`` (the result's, else the newest):
    copied to ``run_dir/weld_record_<cycle>.json``, plotted along the seam (plots/weld_record.png), and
    its metrics.json ``weld.quality`` summary (None: no record was written)."""
    import shutil
    from wmm_control import weld_record as wrec
    records = run_dir / 'records'
    name = (result or {}).get('record') or ''
    path = records / name if name else None
    if path is None or not path.is_file():
        found = sorted(records.glob('weld_*.json'), key=lambda p: p.stat().st_mtime) if records.is_dir() else []
        path = found[-1] if found else None
    if path is None:
        out('run_sim: no weld record was written')
        return None
    try:
        d = wrec.load(path)
    except (OSError, ValueError) as exc:
        out(f'run_sim: the weld record {path} cannot be read: {exc}')
        return None
    dest = run_dir / f'weld_record_{d.get("cycle_id", 0)}.json'
    shutil.copyfile(path, dest)
    for line in wrec.describe(d):
        out(f'run_sim: {line.strip()}')
    if plots:
        try:
            from wmm_sim.record_plot import plot_record
            out(f'plots: weld record along the seam in {plot_record(d, run_dir / "plots" / "weld_record.png")}')
        except Exception as exc:   # a plot must never lose the record or the metrics
            out(f'plots: weld record not plotted ({type(exc).__name__}: {exc})')
    return quality_summary(d, dest.name)


def quality_summary(d: dict, record: str) -> dict:
    """metrics.json ``weld.quality`` of a weld record."""
    q = (d.get('summary') or {}).get('heat_input_kj_mm')
    return {'verdict': d['verdict'], 'verdict_reason': d.get('verdict_reason', ''),
            'heat_input_kj_mm': q, 'flagged': list(d.get('flagged', [])), 'record': record,
            'length_m': (d.get('summary') or {}).get('length_m'),
            'checked_mm': (d.get('summary') or {}).get('checked_mm')}


def _written(run_dir: Path) -> str:
    """What the run directory holds, for the interrupted line ('bag, logs, metrics.json, ...')."""
    return ', '.join(p.name for p in sorted(run_dir.iterdir())) or 'nothing'


# ---------------------------------------------------------------------------------- sweep
def run_sweep(a, run_dir: Path, out=print) -> int:
    """The weld cycle over the sweep's cases (wmm_sim.sweep); sweep.md + sweep.json; the worst verdict."""
    from wmm_sim import sweep as S
    fixed = dict(profile=a.profile, ic=a.ic, length_m=float(a.length),
                 duration_s=float(a.duration) if a.duration_given else None)
    cases = S.make_cases(S.QUICK_AXES if a.quick else S.AXES, **fixed)
    where = (f'the Dask scheduler {a.cluster}' if a.cluster
             else f'{a.jobs or S.default_jobs()} worker process(es)')
    title = (f'profile {a.profile}, {a.ic}, ' + (f'{a.length:g} m' if a.length > 0 else "to the seam's end")
             + (f', capped at {a.duration:g} s' if a.duration_given else ''))
    out(f'run_sweep: {len(cases)} welds ({title}) on {where}, in-process (wmm_sim.weld_loop)')
    results: list = []

    def show(r, n, total):
        out(f'  [{n}/{total}] {r["name"]}: exit {r["code"]}, {r["status"]} ({r["wall_s"]:.1f} s)')

    t0 = time.monotonic()
    try:
        results = S.run_cases(cases, jobs=a.jobs, cluster=a.cluster, on_result=show, results=results)
    except S.ClusterUnavailable as exc:
        out(f'run_sweep: {exc}')
        return EXIT_USAGE
    except KeyboardInterrupt:     # SIGINT, or SIGTERM (main turns it into this): keep the cases done
        wall = time.monotonic() - t0
        _write_sweep(run_dir, results, title, wall, where, S)
        out(f'\nrun_sweep: interrupted after {len(results)} of {len(cases)} welds: written {run_dir / "sweep.md"}, '
            f'{run_dir / "sweep.json"} (the welds done)')
        return EXIT_INTERRUPTED
    wall = time.monotonic() - t0
    _write_sweep(run_dir, results, title, wall, where, S)
    code = S.sweep_code(results)
    bad = [r['name'] for r in results if r['code'] != EXIT_OK]
    out('')
    out((run_dir / 'sweep.md').read_text())
    named = '; '.join(bad[:5]) + (' ...' if len(bad) > 5 else '')
    out(f'run_sweep: {len(results)} welds, wall {wall:.1f} s on {where}: exit {code}'
        + (f', {len(bad)} not ok: {named}' if bad else ', every case ok') + f'; results in {run_dir}')
    return code


def _write_sweep(run_dir: Path, results: list, title: str, wall: float, where: str, S) -> None:
    write_json(run_dir / 'sweep.json', {'wall_time_s': wall, 'where': where, 'code': S.sweep_code(results),
                                        'summary': S.summarise(results), 'cases': results})
    (run_dir / 'sweep.md').write_text(S.summary_markdown(results, title, wall, where))


# ---------------------------------------------------------------------------------- main
def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        a = parse_args(argv)
    except UsageError as exc:
        print(f'make sim: {exc}', file=sys.stderr)
        return EXIT_USAGE
    try:
        run_dir = make_run_dir(a.out)
    except OSError as exc:
        print(f'make sim: cannot create the output directory under {a.out!r}: {exc.strerror or exc}', file=sys.stderr)
        return EXIT_USAGE
    if a.sweep:
        def on_term(signum, frame):
            raise KeyboardInterrupt
        signal.signal(signal.SIGTERM, on_term)      # SIGTERM interrupts the sweep as SIGINT does
        return run_sweep(a, run_dir)
    return run_graph(a, run_dir)


if __name__ == '__main__':
    sys.exit(main())
