"""What several bench scripts share; imports no other bench script (the scripts import it, never
each other in a circle: tests/test_bench_imports.py keeps it so).

- :func:`cpu_seconds`: CPU time of a process from /proc (utime + stime).
- :func:`use_test_support`: the benches drive nodes with the tests' probes (lockstep probe, graph
  waits), which live in the repository's ``test_support/`` folder, not in an installed package.
- :func:`composed_weld`: one composed lockstep weld (wmm_sim.composed) in this process, optionally
  with the accounting of a step (bench_composed.py, bench_composed_stalls.py).
- :func:`revision_pythonpath`: another revision of the repo's Python packages, importable in child
  processes beside the working tree's (bench_against.py, bench_lockstep_against.py).
"""
from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple

CLK = os.sysconf('SC_CLK_TCK')
REPO = Path(__file__).resolve().parents[1]
TEST_SUPPORT = REPO / 'test_support'
PACKAGES = ('wmm_control', 'wmm_drivers', 'wmm_sim')
#: the code of 2026-12-15, the day issue 15 was filed: the parent of its first commit (cdcc3e6, the composed
#: graph), one process per node the only lockstep deployment. Its figures of that day (make sim 5.1-5.4x)
#: came from that day's machine; the benches measure it again beside this tree (bench_against,
#: bench_lockstep_against)
ISSUE15_DAY_REV = 'f00e035'
#: make sim's real-time factor of ISSUE15_DAY_REV on that day, as the issue states it ("now 5.1-5.4x")
ISSUE15_DAY_MAKE_SIM_RTF = (5.1, 5.4)
#: that day's plant RK4 step [us] (bench_sim_core, median; results.json of 2026-12-15 20:11, f8b787f): the
#: same plant.py and bench_sim_core.py as now, so the ratio to this run's is the two machines' Python speed
ISSUE15_DAY_PLANT_STEP_US = 4.46
#: ... and its three-process DDS floor at 100 Hz [x real time] (bench_dds_floor contract, the same bench)
ISSUE15_DAY_DDS_FLOOR_RTF = 12.22


def cpu_seconds(pid: int):
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK     # utime + stime
    except (OSError, IndexError, ValueError):
        return None


def use_test_support() -> None:
    """Make ``wmm_test_support`` importable (idempotent)."""
    if str(TEST_SUPPORT) not in sys.path:
        sys.path.insert(0, str(TEST_SUPPORT))


# ---------------------------------------------------------------------------------- composed graph
class _Acc:
    """Cumulative wall time of wrapped calls, per part (re-entrant parts are subtracted by the caller)."""

    def __init__(self):
        self.t = {}
        self.n = {}

    def wrap(self, key, fn):
        t, n, pc = self.t, self.n, time.perf_counter
        t.setdefault(key, 0.0)
        n.setdefault(key, 0)

        def w(*a, **kw):
            t0 = pc()
            try:
                return fn(*a, **kw)
            finally:
                t[key] += pc() - t0
                n[key] += 1
        return w


def _instrument(graph, acc: _Acc) -> None:
    sim = graph.sim
    core = sim.core
    core.plant.step_for = acc.wrap('plant', core.plant.step_for)
    core.sensors.sample = acc.wrap('sensors', core.sensors.sample)
    core.sample = acc.wrap('sim_core_sample', core.sample)
    core.apply = acc.wrap('sim_core_apply', core.apply)
    for c in graph.controllers:
        if hasattr(c, 'monitor'):          # the weld supervisor: its monitor and cycle are its maths
            c.monitor.inputs = acc.wrap('supervisor_logic', c.monitor.inputs)
            continue
        c.controller.step = acc.wrap('controller_maths', c.controller.step)
        if hasattr(c, 'estimator'):
            est = c.estimator
            est.update = acc.wrap('controller_maths', est.update)
    for n in graph.nodes.values():
        for pub in n.publishers:
            pub.publish = acc.wrap('publish', pub.publish)
    for s in graph.step_subscriptions():
        s.callback = acc.wrap('callbacks', s.callback)
    if graph.bus is not None:         # loop 'bus': the fed subscriptions' callbacks are the bus's to call
        for cbs in graph.bus._callbacks.values():
            cbs[:] = [acc.wrap('callbacks', cb) for cb in cbs]
    graph._turn = acc.wrap('executor_turns', graph._turn)


def composed_weld(tmp: Path, duration_s: float, rate_hz: float, recorder: bool = False, loop: Optional[str] = None,
                  account: bool = False, seam: str = 'straight_arc_1m', series: bool = False,
                  stall_warn_s: float = 2.0, deadline_s: float = 600.0, weld_length_m: Optional[float] = None,
                  writer_process: Optional[bool] = None) -> dict:
    """One composed lockstep weld in this process; the sim's run statistics (+ accounting). A weld not
    done after ``deadline_s`` (wall) is ended and reported ``hung``. ``weld_length_m``: the weld cycle
    (the supervisor composed too, as make sim runs it), one Weld goal of that length sent by an operator
    node in this process (run_sim's) once the checks pass. ``writer_process``: the recorder's bag writer in
    a child process or not (None: the composed graph's default, wmm_sim.composed.IN_PROCESS_PARAMETERS)."""
    import rclpy
    from dataclasses import replace
    from wmm_sim.composed import DEFAULT_LOOP, ComposedGraph
    from wmm_sim.graph import SimOptions, sim_graph
    loop = loop or DEFAULT_LOOP
    tag = f'{seam}-{rate_hz:g}-{time.monotonic_ns()}'
    opts = SimOptions(seam=seam, duration_s=duration_s, control_rate_hz=rate_hz,
                      stats_path=str(tmp / f'stats-{tag}.json'),
                      series_path=str(tmp / f'series-{tag}.npz') if series else '',
                      bag_dir=str(tmp / f'bag-{tag}') if recorder else None,
                      cycle='weld' if weld_length_m is not None else 'none')
    specs = sim_graph(opts)
    specs[0] = replace(specs[0], parameters=dict(specs[0].parameters, stall_warn_s=stall_warn_s))
    if writer_process is not None:
        specs = [replace(s, parameters=dict(s.parameters, writer_process=writer_process))
                 if s.executable == 'recorder' else s for s in specs]
    rclpy.init()
    graph = None
    unwrap = None
    try:
        graph = ComposedGraph(specs, loop=loop)
        acc = None
        if account:
            acc = _Acc()
            _instrument(graph, acc)
            if weld_length_m is not None:      # a goal's WeldCycle is made at acceptance: wrap the class
                from wmm_control.weld_cycle import WeldCycle
                step = WeldCycle.step
                WeldCycle.step = acc.wrap('supervisor_logic', step)
                unwrap = lambda: setattr(WeldCycle, 'step', step)  # noqa: E731
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        deadline = time.monotonic() + deadline_s
        stop = lambda: time.monotonic() > deadline  # noqa: E731
        if weld_length_m is not None:
            stop = _operator(graph, weld_length_m, stop)
        code = graph.run(should_stop=stop)
        st = graph.sim.stats()
        st['exit_code'] = code
        st['hung'] = not graph.sim.done_future.done()      # the watchdog ended it, not the weld
        st['process_wall_s'] = time.perf_counter() - wall0
        # CPU of this process (every thread: DDS's too) per step from t_0 to the end: what a step costs
        # whatever else loads the machine; 1 / (cpu per step * rate) is the RTF on a free core
        if graph.cpu_at_start is not None and graph.cpu_at_end is not None:
            cpu_s = graph.cpu_at_end - graph.cpu_at_start        # t_0 .. the last step: the weld only
        else:
            cpu_s = time.process_time() - cpu0
        steps = max(1, st['steps'])
        st['cpu_ms_per_step'] = 1e3 * cpu_s / steps
        st['cpu_bound_rtf'] = steps / cpu_s / rate_hz if cpu_s > 0 else None
        if acc is not None:
            st['accounting'] = _accounting(st, acc)
        return st
    finally:
        if unwrap is not None:
            unwrap()
        if graph is not None:
            graph.destroy()
        rclpy.try_shutdown()


def _operator(graph, length_m: float, stop):
    """run_sim's operator (wmm_sim.run_sim._Operator) as a node of this process, on the graph's executor:
    it sends the Weld goal once the supervisor's checks pass. Returns the graph loop's should_stop."""
    import types
    import rclpy
    from wmm_sim.run_sim import _Operator
    node = rclpy.create_node('wmm_bench_operator')
    graph.executor.add_node(node)
    graph.nodes['wmm_bench_operator'] = node            # destroyed with the graph
    op = _Operator(node, types.SimpleNamespace(speed=0.0, length=float(length_m), schedule=''), out=lambda *_: None)
    spin = lambda dt: graph.executor.spin_once(timeout_sec=dt)  # noqa: E731

    def should_stop() -> bool:
        if not op.step(spin):
            raise RuntimeError(f'the bench operator could not start the weld (checks: {op.checks})')
        return stop()
    return should_stop


def _accounting(st: dict, acc: _Acc) -> dict:
    steps = max(1, st['steps'])
    us = lambda k: 1e6 * acc.t.get(k, 0.0) / steps  # noqa: E731
    # a weld cycle's hold at t_1 for the goal is in wall_time_s but is no step's time
    wall = 1e6 * (st['wall_time_s'] - (st.get('held_wall_s') or 0.0)) / steps
    plant, sensors = us('plant'), us('sensors')
    core_other = us('sim_core_sample') + us('sim_core_apply') - plant - sensors
    maths = us('controller_maths')
    supervisor = us('supervisor_logic')
    publish = us('publish')
    callbacks = us('callbacks')
    turns = us('executor_turns')
    # callbacks contain: sim advance (apply + sample + publishes), the controllers' maths + publishes
    glue = callbacks - (us('sim_core_sample') + us('sim_core_apply') + maths + supervisor) - publish
    wait_take = wall - callbacks - turns
    return {'wall_per_step': wall, 'plant': plant, 'sensors': sensors, 'sim_core_other': core_other,
            'controller_maths': maths, 'supervisor_logic': supervisor, 'node_glue': glue, 'messaging_publish': publish,
            'messaging_wait_take': wait_take, 'messaging': publish + wait_take, 'executor_turns': turns,
            'publish_calls_per_step': acc.n.get('publish', 0) / steps,
            'callbacks_per_step': acc.n.get('callbacks', 0) / steps,
            'note': 'us per step; the instrumented run is slower than the plain one by the wrappers '
                    '(~1 us per wrapped call); messaging_wait_take = wall - callbacks - executor turns '
                    '(the wait set, takes and deserialisation, DirectWait\'s loop)'}


# ---------------------------------------------------------------------------------- another revision
def interface_fields(text: str) -> List[str]:
    """The field/constant lines of a .msg/.srv/.action text, comments and blank lines dropped, spaces
    normalised (``---`` separators kept)."""
    out = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            out.append(' '.join(line.split()))
    return out


def interfaces_extend(old: Dict[str, str], new: Dict[str, str]) -> List[str]:
    """Why code written for the interfaces ``old`` ({relative path: text}) cannot run on a workspace built
    from ``new``: an interface it uses is gone, or a field of it is gone, renamed, retyped or moved (only
    appended fields and new interfaces keep old code working: it leaves them at their defaults). Empty:
    compatible."""
    problems = []
    for name, text in sorted(old.items()):
        if name not in new:
            problems.append(f'{name}: not in the workspace')
            continue
        o, n = interface_fields(text), interface_fields(new[name])
        if n[:len(o)] != o:
            problems.append(f'{name}: fields differ (old code may only meet fields appended after its own)')
    return problems


def entry_point_shim(setup_py: str) -> str:
    """Source of a ``<package>.entry_points`` module for a revision older than those modules
    (2026-12-16): one function per console script of its ``setup.py`` (``name = module:function``),
    calling that main, so the workspace's console scripts (which load ``<package>.entry_points:name``)
    run the revision's own mains."""
    mains = re.findall(r"'(\w+)\s*=\s*([\w.]+):(\w+)'", setup_py)
    if not mains:
        raise ValueError('no console scripts in setup.py')
    body = ['"""Generated by bench_common.entry_point_shim for a revision without entry_points.py."""',
            'import importlib', '']
    for name, module, func in mains:
        body += [f'def {name}():', f'    return importlib.import_module({module!r}).{func}()', '', '']
    return '\n'.join(body)


def _interfaces(root: Path) -> Dict[str, str]:
    msgs = root / 'wmm_msgs'
    return {str(p.relative_to(msgs)): p.read_text() for p in sorted(msgs.glob('*/*'))
            if p.suffix in ('.msg', '.srv', '.action')}


@contextlib.contextmanager
def revision_pythonpath(rev: str) -> Iterator[Tuple[str, str]]:
    """``(short revision, PYTHONPATH)``: a temporary git worktree of ``rev`` whose three Python packages
    come first on the PYTHONPATH of this process's environment, for child processes (the nodes run from
    the workspace's console scripts, which then import the revision's code). The interfaces (wmm_msgs)
    are the workspace's, compiled once: the revision's must be the same or a prefix of each (else
    ValueError). Checked: every package of the revision imports from its worktree."""
    short = subprocess.run(['git', 'rev-parse', '--short', rev], cwd=REPO, capture_output=True, text=True)
    if short.returncode != 0:
        raise ValueError(f'unknown revision {rev!r}')
    short = short.stdout.strip()
    base = os.environ.get('PYTHONPATH', '')
    with tempfile.TemporaryDirectory(prefix='wmm-rev-') as tmp:
        wt = Path(tmp) / short
        subprocess.run(['git', 'worktree', 'add', '--detach', '-q', str(wt), short], cwd=REPO, check=True)
        try:
            problems = interfaces_extend(_interfaces(wt), _interfaces(REPO))
            if problems:
                raise ValueError(f'the interfaces of {short} do not run on this workspace: ' + '; '.join(problems))
            for p in PACKAGES:
                shim = wt / p / p / 'entry_points.py'
                if not shim.exists():
                    shim.write_text(entry_point_shim((wt / p / 'setup.py').read_text()))
            path = os.pathsep.join([str(wt / p) for p in PACKAGES] + ([base] if base else []))
            for p in PACKAGES:       # the revision must import every package from its worktree
                f = subprocess.run([sys.executable, '-c', f'import {p}; print({p}.__file__)'], capture_output=True,
                                   text=True, env=dict(os.environ, PYTHONPATH=path), check=True).stdout.strip()
                if not f.startswith(str(wt)):
                    raise RuntimeError(f'{p} of {short} imports from {f}, not from the worktree {wt}')
            yield short, path
        finally:
            subprocess.run(['git', 'worktree', 'remove', '--force', str(wt)], cwd=REPO)
