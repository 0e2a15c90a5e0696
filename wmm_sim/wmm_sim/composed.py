"""Composed lockstep: the sim graph's nodes in ONE process, stepped by one loop (issue 15).

Executable ``composed_sim`` (node-free itself). It runs the very :class:`~wmm_control.graph_spec.NodeSpec` s
of :func:`wmm_sim.graph.sim_graph` - the sim, both controllers, the weld supervisor and the recorder - as
separate rclpy
``Node`` s with their own names, parameters (each node gets its spec's ``--ros-args`` as node-local
``cli_args``: the same ``-r __node:=``, ``-p`` and ``--params-file`` a process would get), services
and topics. Nothing of the nodes changes; only the deployment does. ``make sim`` uses it by default
in lockstep (``--processes``: one process per node), ``sim.launch.py`` with ``composed:=true``.

Why: a lockstep step is a round trip through the three nodes. Across processes each delivery wakes
a process (the DDS floor, ``bench/bench_dds_floor.py``); in one process the deliveries are
intra-process and the cost left is rclpy's dispatch. rclpy's executors rebuild their wait set over
every entity of every node for each callback (``SingleThreadedExecutor``: slower composed than as
three processes), and ``rclpy.experimental.EventsExecutor`` (7.1.6) stops delivering callbacks in a
loop that mixes ``spin_once`` with work done outside it (doc/ARCHITECTURE.md "Composed lockstep").
So the loops here run the nodes' callbacks themselves:

- ``bus`` (the default): a message from one node to another node of this process goes through the
  in-process bus (:mod:`wmm_sim.inprocess_bus`: one copy per publish, delivered in publish order, the
  recorder handed the CDR bytes), and to DDS only when a reader outside the process is matched
  (``ros2 topic echo``, a recorder of its own); the subscriptions without a publisher in the process (the
  e-stops) are waited on with one wait set. rclpy has no intra-process delivery, and through DDS each
  message costs its conversion, serialisation, the write, a wake-up and a take: ~0.9 ms of a 1.4 ms
  step (``bench/bench_composed.py`` step accounting);
- ``wait``: every message through DDS, what the sim node already does for its own commands
  (:class:`wmm_control.nodes.direct_wait.DirectWait`): ONE wait set over the subscriptions of the step
  (the sim's commands and series, the controllers' sensors, feedback and e-stop), plus the recorder's
  direct drain.

In both, an ordinary executor runs the timers and the services (and /clock) every ``SPIN_EVERY_S`` of
wall time in between, and everything before t_0 and after the weld.

Determinism: the controllers' synced trigger depends on the stamps only (never on arrival order), so
the composed run produces the same series as the per-process one, sample for sample
(``wmm_sim/test/test_composed.py``).

Command line: ``composed_sim --specs-json '<json list of NodeSpec fields>' [--loop LOOP] [--ros-args ...]``; the
JSON is what :func:`composed_spec` writes from ``sim_graph`` (``run_sim``, the launch file).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, replace
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from wmm_control.graph_spec import NodeSpec

PACKAGE = 'wmm_sim'
EXECUTABLE = 'composed_sim'
# wall time between executor turns (timers: supervisors, the recorder's discovery/flush; services)
SPIN_EVERY_S = 0.02
# one executor turn (services, /clock; it rebuilds a wait set over every entity) every this many turns
SERVICE_EVERY = 2
# the bus's lookup of readers outside the process (a graph query per publisher, ~30 of them: ~1 % of a
# make sim step when it was every turn) every this many turns: 0.1 s, against the seconds discovery takes
REFRESH_EVERY = 5
# loop 'bus': deliveries per turn before the loop looks at the clock (a lockstep weld never empties
# the queue while it steps: each answer's delivery publishes the next step)
BUS_BATCH = 64
# (package, executable) of the nodes the composed process can hold
COMPOSABLE = (('wmm_sim', 'sim'), ('wmm_control', 'manipulator_controller'),
              ('wmm_control', 'platform_controller'), ('wmm_sim', 'recorder'), ('wmm_control', 'weld_supervisor'))
# how the composed nodes are stepped. 'bus' (default): node-to-node messages go through the in-process bus
# (wmm_sim.inprocess_bus), DDS only for readers outside the process; 'wait': every message through DDS,
# one wait set over the step's subscriptions; 'single' / 'events': that rclpy executor spins every node
# (the benchmark's comparison only)
LOOPS = ('bus', 'wait', 'single', 'events')
DEFAULT_LOOP = 'bus'
#: the loops offered to users (make sim --loop, sim.launch.py loop:=)
USER_LOOPS = ('bus', 'wait')
# loop 'bus': how often [s of wall time] the composed graph looks for publishers outside the process on
# the topics its in-process bus feeds (they are not heard there: see wmm_sim.inprocess_bus)
OUTSIDE_CHECK_S = 1.0
# parameters a node gets in the composed process unless its spec sets them: the recorder writes its bag
# from a child process (wmm_sim.bag.writer_process), since here its MCAP writing would be on the step's
# path while the second core idles (bench_composed: make sim's weld cycle stepping, writer in the process
# vs in a child, same run)
IN_PROCESS_PARAMETERS: Dict[Tuple[str, str], Dict[str, object]] = {('wmm_sim', 'recorder'): {'writer_process': True}}


class ComposeError(ValueError):
    """The graph cannot be composed (a node the composed process does not know, real time)."""


# ---------------------------------------------------------------------------------- specs (ROS-free)
def spec_to_dict(spec: NodeSpec) -> dict:
    d = asdict(spec)
    d['params_files'] = list(spec.params_files)
    d['arguments'] = list(spec.arguments)
    return d


def spec_from_dict(d: dict) -> NodeSpec:
    return NodeSpec(package=d['package'], executable=d['executable'], name=d['name'],
                    parameters=dict(d.get('parameters', {})), params_files=tuple(d.get('params_files', ())),
                    remaps=dict(d.get('remaps', {})), arguments=tuple(d.get('arguments', ())),
                    required=bool(d.get('required', True)), namespace=str(d.get('namespace', '')))


def check_composable(specs: Sequence[NodeSpec]) -> None:
    for s in specs:
        if (s.package, s.executable) not in COMPOSABLE:
            raise ComposeError(f'{s.package}/{s.executable} ({s.name}) cannot run in the composed process '
                               f'(composable: {", ".join(f"{p}/{e}" for p, e in COMPOSABLE)})')
        if s.package == PACKAGE and s.executable == 'sim' and (
                s.parameters.get('mode', 'lockstep') != 'lockstep' or s.parameters.get('hil')):
            raise ComposeError('the composed deployment is lockstep only (real time and --hil: one process '
                               'per node)')


def composed_spec(specs: Sequence[NodeSpec], loop: str = DEFAULT_LOOP) -> NodeSpec:
    """The one NodeSpec (process) that runs ``specs`` composed. No node name and no parameters of its
    own (a process-wide ``__node:=`` / parameter file would apply to every node in it): the member
    specs travel as JSON in its arguments."""
    check_composable(specs)
    if loop not in LOOPS:
        raise ComposeError(f'loop {loop!r}: one of {LOOPS}')
    args = ('--specs-json', json.dumps([spec_to_dict(s) for s in specs], separators=(',', ':')), '--loop', loop)
    return NodeSpec(PACKAGE, EXECUTABLE, '', arguments=args, required=True)


def deploy(specs: Sequence[NodeSpec], composed: bool, loop: str = DEFAULT_LOOP,
           recorder_apart: bool = False) -> List[NodeSpec]:
    """What to start for the graph ``specs``: with ``composed`` (lockstep only) the one composed
    process (``recorder_apart``: the recorder as a process of its own beside it; a node it cannot hold:
    a process of its own beside it too), else one process per node (the specs themselves). ``run_sim``
    and ``sim.launch.py``."""
    if not composed:
        return list(specs)
    # a node the composed process does not know (a later addition to sim_graph) runs beside it
    inside = [s for s in specs if (s.package, s.executable) in COMPOSABLE
              and not (recorder_apart and s.executable == 'recorder')]
    return [composed_spec(inside, loop)] + [s for s in specs if s not in inside]


def member_specs(spec: NodeSpec) -> List[NodeSpec]:
    """The node specs inside a :func:`composed_spec` (for tools that read the graph: check_graph, tests)."""
    args = list(spec.arguments)
    return [spec_from_dict(d) for d in json.loads(args[args.index('--specs-json') + 1])]


# ---------------------------------------------------------------------------------- the process
def _factory(spec: NodeSpec) -> Callable:
    key = (spec.package, spec.executable)
    if key == ('wmm_sim', 'sim'):
        from wmm_sim.nodes.sim_node import SimNode
        return SimNode
    if key == ('wmm_control', 'manipulator_controller'):
        from wmm_control.nodes.manipulator_controller import ManipulatorControllerNode
        return ManipulatorControllerNode
    if key == ('wmm_control', 'platform_controller'):
        from wmm_control.nodes.platform_controller import PlatformControllerNode
        return PlatformControllerNode
    if key == ('wmm_sim', 'recorder'):
        from wmm_sim.nodes.recorder import Recorder
        return Recorder
    if key == ('wmm_control', 'weld_supervisor'):
        # a lockstep participant like the controllers (trigger synced: its step subscriptions go through
        # the loop's wait set); its action server and the goal's task run in the executor's turns
        from wmm_control.nodes.weld_supervisor import WeldSupervisorNode
        return WeldSupervisorNode
    raise ComposeError(f'{key} is not composable')


def _clock_sub(node):
    """The /clock subscription of ``node``'s TimeSource (use_sim_time), or None."""
    return getattr(getattr(node, '_time_source', None), '_clock_sub', None)


class ComposedGraph:
    """The nodes of ``specs`` in this process (rclpy initialised by the caller) and the one loop.

    ``run()`` returns the sim's exit code. ``loop``: 'bus' (default: the in-process bus, see the module
    docstring), 'wait' (every message through DDS, one wait set over the step's subscriptions),
    'single' / 'events' (that rclpy executor spins every node: for the benchmark's comparison)."""

    def __init__(self, specs: Sequence[NodeSpec], loop: str = DEFAULT_LOOP, context=None):
        check_composable(specs)
        self.loop = loop
        self.nodes: Dict[str, object] = {}
        self.sim = None
        self.recorder = None
        self.controllers: List[object] = []
        self._context = context
        from wmm_control.nodes.common import build_node
        try:
            for s in specs:
                cls = _factory(s)
                extra = IN_PROCESS_PARAMETERS.get((s.package, s.executable))
                if extra:
                    s = replace(s, parameters={**extra, **s.parameters})
                kwargs = dict(cli_args=s.ros_arguments())
                if context is not None:
                    kwargs['context'] = context
                node = build_node(cls, **kwargs)
                self.nodes[s.name] = node
                if s.executable == 'sim':
                    self.sim = node
                elif s.executable == 'recorder':
                    self.recorder = node
                else:
                    self.controllers.append(node)
        except BaseException:
            self.destroy()
            raise
        if self.sim is None:
            self.destroy()
            raise ComposeError('a composed graph needs the sim node')
        self.executor = self._make_executor('events' if loop == 'events' else 'single')
        for n in self.nodes.values():
            self.executor.add_node(n)
        self._wait = None    # loop 'wait': over the step's subscriptions; 'bus': over those DDS still feeds
        self.bus = None
        if loop == 'bus':
            # before anything publishes: from here on, node-to-node messages in this process go through it
            from wmm_sim.inprocess_bus import InProcessBus
            self.bus = InProcessBus([p for n in self.nodes.values() for p in n.publishers],
                                    self.step_subscriptions() + self.clock_subscriptions(), recorder=self.recorder)
            if self.bus.rest:     # the e-stops: no publisher in the process, still DDS
                from wmm_control.nodes.direct_wait import DirectWait
                self._wait = DirectWait(self.sim, self.bus.rest)
        # loop 'bus', stepping: the subscriptions DDS feeds are taken after every batch of deliveries once
        # their topic has a publisher (_published_rest); until then only at each turn (_turn), which still
        # takes a message whose publisher came and went between two turns (``ros2 topic pub --once``).
        # Why: 8 e-stop subscriptions with nobody publishing cost ~17 us of a make sim step in empty takes
        self._published_rest: List = []
        self._silent_rest: Dict[str, List] = {}
        for s in (self.bus.rest if self.bus is not None else ()):
            self._silent_rest.setdefault(s.topic_name, []).append(s)
        self._outside_warned: set = set()
        self._outside_checked = 0.0
        self.spins = 0
        self.cpu_at_start: Optional[float] = None   # process CPU time [s] at t_0 and at the end of the weld
        self.cpu_at_end: Optional[float] = None

    def _make_executor(self, name: str):
        kw = {'context': self._context} if self._context is not None else {}
        if name == 'events':
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(**kw)
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(**kw)

    def step_subscriptions(self) -> list:
        """The subscriptions a lockstep step goes through: the sim's per-step ones and every controller
        subscription except its TimeSource's /clock (best effort, depth 1: the executor's turn)."""
        subs = list(self.sim._step_subs)
        for c in self.controllers:
            ts = _clock_sub(c)
            subs += [s for s in c.subscriptions if s is not ts]
        return subs

    def clock_subscriptions(self) -> list:
        """The /clock subscriptions of the nodes' TimeSources (use_sim_time). Loop 'bus' feeds them from
        the sim's /clock publish, so every node's clock is the step's time when its step callbacks run
        (through DDS they were taken at the executor's turns, up to ``SERVICE_EVERY * SPIN_EVERY_S`` of
        wall time late) and /clock goes to DDS only for a reader outside the process."""
        return [ts for n in self.nodes.values() if n is not self.sim for ts in (_clock_sub(n),) if ts is not None]

    def _run_timers(self) -> int:
        """Every ready timer of every node (the supervisors and the recorder's discovery/flush, a few per
        second), called here rather than through the executor's wait-set rebuild."""
        from wmm_control.nodes.direct_wait import call_ready_timers
        return call_ready_timers(self.nodes.values())

    def _turn(self) -> None:
        """Between steps, every SPIN_EVERY_S: the ready timers, then one executor turn (services, /clock,
        the recorder's newly discovered topics), which rebuilds its wait set once."""
        self._run_timers()
        if self.bus is not None:
            if self.spins % REFRESH_EVERY == 0:
                self.bus.refresh()      # readers outside the process that discovery found since
            self.bus.discard_dds_copies()     # before the executor's turn would spend itself on them
            if self._silent_rest:
                self._take_silent_rest()
        self.spins += 1
        if self.spins % SERVICE_EVERY == 0:
            self.executor.spin_once(timeout_sec=0.0)

    def _take_silent_rest(self) -> None:
        """Loop 'bus', each turn: what DDS brought the subscriptions whose topic had no publisher yet; a
        topic that has one now is taken after every batch from here on (one graph query per topic)."""
        for topic in list(self._silent_rest):
            subs = self._silent_rest[topic]
            if subs[0].get_publisher_count() > 0:
                del self._silent_rest[topic]
                self._published_rest.extend(subs)
            self._wait.take_all(subs)

    def bus_report(self) -> str:
        """Loop 'bus': one line of what the in-process bus did (printed at the end of the process)."""
        b = self.bus
        if b is None:
            return ''
        return (f'{EXECUTABLE}: in-process bus: {b.delivered} deliveries, {b.dds_publishes} publishes also '
                f'written to DDS (readers outside the process), {b.discarded} DDS copies discarded')

    def _check_outside(self, now: float) -> None:
        """Loop 'bus': say so (once per topic) when a publisher outside the process writes to a topic the
        bus feeds; the composed lockstep does not hear it (``--processes`` does)."""
        if now - self._outside_checked < OUTSIDE_CHECK_S:
            return
        self._outside_checked = now
        for topic, n in self.bus.outside_publishers().items():
            if topic not in self._outside_warned:
                self._outside_warned.add(topic)
                self.sim.get_logger().warn(
                    f'{n} publisher(s) outside the composed process on {topic}: the in-process bus feeds its '
                    f'subscribers from the process\'s own publisher only, so they are not heard (run with '
                    f'--processes, or --loop wait, to hear them)')

    def _run_bus(self, last_spin: float) -> float:
        """One turn of loop 'bus': the queued deliveries (a bounded batch, so that timers and services
        keep their turns), else a short wait on the subscriptions DDS still feeds; returns last_spin."""
        bus = self.bus
        if bus.match_each_publish == self.sim.stepping:   # the lookups cached while stepping (refreshed by _turn)
            bus.match_each_publish = not self.sim.stepping
            bus.refresh()
        n = bus.run(limit=BUS_BATCH)
        if self.sim.stepping:
            if n == 0:
                if self._wait is not None:
                    self._wait.wait(0.005)
                else:
                    self.executor.spin_once(timeout_sec=0.005)
            elif self._published_rest:
                # the e-stops with a publisher: what DDS has brought (no wait: see take_all)
                self._wait.take_all(self._published_rest)
            if self.recorder is not None:
                self.recorder.drain()
            now = time.monotonic()
            if now - last_spin >= SPIN_EVERY_S:
                last_spin = now
                self._turn()
                self._check_outside(now)
            return last_spin
        if self.recorder is not None:
            self.recorder.drain()
        bus.discard_dds_copies()
        self.executor.spin_once(timeout_sec=0.0 if bus.queue or n else 0.05)
        return last_spin

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> int:
        import rclpy
        from wmm_control.nodes.common import shutdown_in_progress
        from wmm_control.nodes.direct_wait import DirectWait
        sim = self.sim
        done = sim.done_future
        ok = (lambda: self._context.ok()) if self._context is not None else rclpy.ok
        rec = self.recorder
        last_spin = 0.0
        while ok() and not done.done() and not should_stop():
            try:
                if self.cpu_at_start is None and sim.started:
                    self.cpu_at_start = time.process_time()     # CPU of the weld itself (bench)
                if self.cpu_at_end is None and sim.finished:
                    self.cpu_at_end = time.process_time()
                if self.bus is not None:
                    last_spin = self._run_bus(last_spin)
                    continue
                if self.loop == 'wait' and sim.stepping:
                    if self._wait is None:
                        self._wait = DirectWait(sim, self.step_subscriptions())
                    self._wait.wait(0.01)
                    if rec is not None:
                        rec.drain()
                    now = time.monotonic()
                    if now - last_spin >= SPIN_EVERY_S:
                        last_spin = now
                        self._turn()
                    continue
                if rec is not None and rec.drain():
                    self.executor.spin_once(timeout_sec=0.0)
                    continue
                self.executor.spin_once(timeout_sec=0.01 if self.loop == 'events' else 0.05)
            except RuntimeError:
                if not shutdown_in_progress():
                    raise
        if done.done():
            if self.bus is not None:
                self.bus.run()
            if rec is not None:
                rec.drain()
            sim.flush()
            return sim.exit_code
        return sim.interrupted()

    def destroy(self, exit_status: Optional[int] = None) -> None:
        """Close the recorder, then (``exit_status``: the composed executable's, once the bag is
        closed) arm the teardown deadline of :mod:`wmm_control.exit_deadline`, then destroy the nodes.
        The executor is shut down BEFORE destroying the nodes: an rclpy 7.1
        executor whose last turn ran a waitable (the Weld action's server or client) keeps its wait-set
        generator suspended inside the ``with`` over every entity handle, so ``destroy_node`` only marks
        the handles and the DDS endpoints stay alive, seen by every later participant, until that
        generator is collected (measured: a second composed weld in the same process heard the first
        one's publishers and sent to its readers). ``Executor.shutdown`` drops the generator."""
        executor = getattr(self, 'executor', None)      # none yet when a node's constructor failed
        if executor is not None:
            executor.shutdown(timeout_sec=0)
        if self.recorder is not None:
            try:
                self.recorder.drain()
            except Exception:  # noqa: BLE001 - context gone
                pass
            self.recorder.close()
        if exit_status is not None:
            from wmm_control.exit_deadline import teardown_deadline
            teardown_deadline(exit_status)
        for n in list(self.nodes.values()):
            try:
                n.destroy_node()
            except Exception:  # noqa: BLE001 - already torn down by the shutdown
                pass
        self.nodes.clear()


def parse_argv(argv: Sequence[str]) -> Tuple[List[NodeSpec], str]:
    from rclpy.utilities import remove_ros_args
    p = argparse.ArgumentParser(prog=EXECUTABLE, description='the lockstep sim graph composed in one process')
    p.add_argument('--specs-json', required=True, help='JSON list of NodeSpec fields (wmm_sim.composed)')
    p.add_argument('--loop', choices=LOOPS, default=DEFAULT_LOOP,
                   help=f'how the nodes are stepped (default {DEFAULT_LOOP})')
    a = p.parse_args(remove_ros_args(list(argv))[1:])
    try:
        specs = [spec_from_dict(d) for d in json.loads(a.specs_json)]
    except (ValueError, KeyError, TypeError) as exc:
        raise ComposeError(f'--specs-json: {exc}') from None
    return specs, a.loop


def main(argv: Optional[Sequence[str]] = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from wmm_control.nodes.common import ConfigError as ControllerConfigError, STOP, init_ros
    from wmm_sim.nodes.sim_node import ConfigError as SimConfigError
    argv = list(sys.argv if argv is None else argv)
    try:
        specs, loop = parse_argv(argv)
        check_composable(specs)
    except ComposeError as exc:
        print(f'{EXECUTABLE}: {exc}', file=sys.stderr, flush=True)
        return 2
    init_ros(argv)
    graph = None
    code = 0
    try:
        graph = ComposedGraph(specs, loop=loop)
        graph.run(should_stop=lambda: STOP.requested)
        code = graph.sim.exit_code if graph.sim.done_future.done() else graph.sim.interrupted()
    except (SimConfigError, ControllerConfigError, ComposeError) as exc:
        print(f'{EXECUTABLE}: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        # interrupted while the graph was being built: nothing simulated, a clean exit all the same
        code = graph.sim.interrupted() if graph is not None and graph.sim is not None else 0
    finally:
        if graph is not None:
            if graph.bus is not None:
                print(graph.bus_report(), flush=True)
            if graph.recorder is not None:
                print(graph.recorder.report_text(), flush=True)
            graph.destroy(exit_status=code)
        rclpy.try_shutdown()
    return code


__all__ = ['ComposedGraph', 'composed_spec', 'deploy', 'member_specs', 'check_composable', 'ComposeError', 'main']

if __name__ == '__main__':
    sys.exit(main())
