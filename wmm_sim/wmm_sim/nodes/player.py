"""Player: publishes a rosbag2 MCAP bag into a live graph (``ros2 bag play`` for this stack).

Plays bags of :mod:`wmm_sim.nodes.recorder` and of ``ros2 bag record -s mcap`` (Jazzy). The CDR bytes
are published as they are (raw publishers), with the bag's timing scaled by ``--rate``, from
``--start`` seconds into the bag for ``--duration`` seconds, for the ``--topics`` chosen, renamed by
``--remap a:=b``, ``--loop``-ed. ``/clock`` (so ``use_sim_time`` nodes follow): replayed from the bag
when it recorded ``/clock``, else generated from the bag time (``--clock auto``, the default).
The bag is read as it plays (1 s of bag time in memory), so its size does not matter.

Replay never reaches an output of the robot by default: "all topics" are the bag's sensor and state
topics of the topic contract (``wmm_control.topics``). Left out are its command topics (``Topic.command``:
the motor commands, ``/wmm/platform/motion``, ``/wmm/weld/command``, ``/wmm/cycle``, ``/wmm/estop``,
``/shop/estop``, in any robot namespace) and every topic the contract does not know (it could be
anything's command; name it with ``--topics`` to play it). Playing a command topic -- named with
``--topics``, remapped onto one (``--remap`` or ``--ros-args -r``), or all of the bag's with the option
alone -- takes ``--play-commands``, and is refused while a driver of the robot (``topics.ROBOT_DRIVERS``,
any namespace) is in the graph: before it creates a command publisher the player watches the graph
until its node set has not changed for ``--graph-settle`` seconds (discovery takes seconds) or for at
most ``--graph-timeout``, and keeps watching while it plays; a driver seen -> one ``player: error:``
line naming it, exit 2, no (further) command published. (The motor drivers also refuse bag-played
commands: not from their expected publisher, and stale.)

Bad input (no such bag, corrupt, unknown message type, missing topic) -> one line
``player: error: ...`` on stderr and exit 2. A damaged bag (truncated / no summary) plays its healthy
part, then reports the damage in one line and exits 3.
"""
from __future__ import annotations

import argparse
import collections
import heapq
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, Iterable, Iterator, List, Optional, Sequence, Tuple

from wmm_control import topics as T
from wmm_sim.bag import BagError, BagReader, DefinitionError, type_hash, upgraders

EXIT_BAD_INPUT = 2
EXIT_DAMAGED = 3


# rosbag2 writes messages in receive order, so log times are (nearly) sorted already: a heap over this
# much bag time puts them in order while holding only that window in memory, never the whole bag
REORDER_WINDOW_NS = 1_000_000_000


@dataclass
class PlayPlan:
    """What to publish: (bag time ns, output topic, cdr bytes) in bag-time order, read from the bag as
    it plays (:meth:`iter_items`), so a bag of any size plays in bounded memory."""

    reader: BagReader
    topics: List[str]                           # input topics, in the bag
    remaps: Dict[str, str]
    types: Dict[str, str]                       # output topic -> type
    qos: Dict[str, List[Dict[str, object]]]     # output topic -> offered profiles in the bag
    start_ns: int                               # bag time that maps to playback start
    end_ns: Optional[int]                       # last bag time to play (None: to the end)
    clock_from_bag: bool
    damage: Optional[str] = None
    hashes: Dict[str, str] = field(default_factory=dict)  # output topic -> recorded RIHS01 hash
    # input topic -> bytes of an older definition made readable by the installed one (bag.upgrade)
    upgrades: Dict[str, Callable[[bytes], bytes]] = field(default_factory=dict)
    commands: List[str] = field(default_factory=list)       # output topics that are command topics
    left_out: Dict[str, str] = field(default_factory=dict)  # bag topic -> LEFT_OUT_COMMAND / _UNKNOWN

    def iter_items(self, window_ns: int = REORDER_WINDOW_NS) -> Iterator[Tuple[int, str, bytes]]:
        """The messages in bag-time order; equal times keep file (= receive) order. A message more than
        ``window_ns`` older than one read before it comes out late (the player sends it at once)."""
        heap: List[Tuple[int, int, str, bytes]] = []
        for seq, m in enumerate(self.reader.messages(self.topics, start_ns=self.start_ns, end_ns=self.end_ns)):
            up = self.upgrades.get(m.topic)
            heapq.heappush(heap, (m.log_time_ns, seq, self.remaps.get(m.topic, m.topic),
                                  m.data if up is None else up(m.data)))
            while heap[0][0] <= m.log_time_ns - window_ns:
                t, _, topic, data = heapq.heappop(heap)
                yield t, topic, data
        while heap:
            t, _, topic, data = heapq.heappop(heap)
            yield t, topic, data

    @property
    def items(self) -> List[Tuple[int, str, bytes]]:
        """All of :meth:`iter_items` as a list (small bags, tests)."""
        return list(self.iter_items())

    @property
    def counts(self) -> Dict[str, int]:
        """Messages per output topic in the played range (one pass over the bag)."""
        return dict(collections.Counter(topic for _, topic, _ in self.iter_items()))


def parse_remaps(items: Sequence[str]) -> Dict[str, str]:
    out = {}
    for item in items:
        src, sep, dst = item.partition(':=')
        if not sep or not src or not dst:
            raise BagError(f'--remap {item!r} is not of the form /from:=/to')
        out[src] = dst
    return out


LEFT_OUT_COMMAND = 'command'     # a command topic of the contract (--play-commands)
LEFT_OUT_UNKNOWN = 'unknown'     # not in the topic contract (name it with --topics)


def commands_refused(topics: Iterable[str]) -> BagError:
    return BagError(f'{", ".join(topics)} would reach the outputs of a live robot: add --play-commands to '
                    f'publish command topics ({", ".join(T.COMMAND_TOPICS)}, in any namespace)')


def plan(reader: BagReader, topics: Optional[Sequence[str]] = None, start_s: float = 0.0,
         duration_s: Optional[float] = None, remaps: Optional[Dict[str, str]] = None,
         clock: str = 'auto', play_commands: bool = False) -> PlayPlan:
    """Select and order the messages to play (ROS-free, so it is unit-testable).

    Without ``topics``: the bag's topics whose output name is a sensor or state topic of the contract
    (with ``play_commands`` its command topics too); the rest is in ``left_out`` with the reason."""
    if start_s < 0 or (duration_s is not None and duration_s <= 0):
        raise BagError('--start must be >= 0 and --duration > 0')
    remaps = remaps or {}
    left_out: Dict[str, str] = {}
    if topics:
        reader.require_topics(topics)
        chosen = list(dict.fromkeys(topics))
    else:
        chosen = []
        for t in sorted(reader.topics):
            spec = T.spec_topic(remaps.get(t, t))
            if spec is None:
                left_out[t] = LEFT_OUT_UNKNOWN
            elif spec.command and not play_commands:
                left_out[t] = LEFT_OUT_COMMAND
            else:
                chosen.append(t)
        if not chosen and left_out:
            raise BagError(f'nothing to play by default: the bag holds only {", ".join(sorted(left_out))} (command '
                           f'topics or not in the topic contract): name what to play with --topics (a command '
                           f'topic also needs --play-commands)')
    commands = [remaps.get(t, t) for t in chosen if T.is_command_topic(remaps.get(t, t))]
    if commands and not play_commands:
        raise commands_refused(commands)
    if reader.start_ns is None:
        raise BagError(f'bag {reader.path} has no messages' + (f' ({reader.damage})' if reader.damage else ''))
    clock_from_bag = clock in ('auto', 'bag') and T.CLOCK in reader.topics
    if clock == 'bag' and not clock_from_bag:
        raise BagError(f'--clock bag: bag {reader.path} has no {T.CLOCK} topic')
    if clock_from_bag and T.CLOCK not in chosen:
        chosen.append(T.CLOCK)
    if clock in ('generate', 'off') and T.CLOCK in chosen and not topics:
        chosen.remove(T.CLOCK)  # replaced by generated clock (or none)
    t0 = reader.start_ns + int(round(start_s * 1e9))
    t1 = None if duration_s is None else t0 + int(round(duration_s * 1e9))
    types = {remaps.get(t, t): reader.topics[t].type for t in chosen}
    qos = {remaps.get(t, t): reader.topics[t].offered_qos_profiles for t in chosen}
    hashes = {remaps.get(t, t): reader.topics[t].type_description_hash for t in chosen}
    ups = {t: fn for t, fn in upgraders(reader).items() if t in chosen}
    return PlayPlan(reader, chosen, remaps, types, qos, t0, t1, clock_from_bag, reader.damage, hashes, ups,
                    commands, left_out)


def drivers_in_graph(nodes: Iterable[Tuple[str, str]]) -> List[str]:
    """The full names of the robot's drivers (``topics.ROBOT_DRIVERS``, any namespace) among the
    ``(name, namespace)`` pairs of a graph's nodes."""
    return sorted({ns.rstrip('/') + '/' + name for name, ns in nodes if name in T.ROBOT_DRIVERS})


@dataclass
class GraphWatch:
    """When the graph has been watched long enough before a command topic is played (ROS-free).

    Fed samples of the graph's ``(name, namespace)`` pairs: refused (the drivers named) as soon as a
    driver is among them; cleared once the node set has not changed for ``settle_s`` (the nodes already
    there take seconds to be discovered), or after ``timeout_s`` of a graph that keeps changing."""

    settle_s: float
    timeout_s: float
    started: Optional[float] = None
    changed: Optional[float] = None
    nodes: frozenset = frozenset()

    def observe(self, now: float, nodes: Iterable[Tuple[str, str]]) -> Tuple[List[str], bool]:
        """(drivers seen, done watching)."""
        nodes = frozenset(nodes)
        if self.started is None:
            self.started = self.changed = now
        elif nodes != self.nodes:
            self.changed = now
        self.nodes = nodes
        drivers = drivers_in_graph(nodes)
        done = bool(drivers) or now - self.changed >= self.settle_s or now - self.started >= self.timeout_s
        return drivers, done


def drivers_refused(drivers: Sequence[str], commands: Sequence[str], playing: bool = False) -> BagError:
    if playing:
        return BagError(f'stopped playing {", ".join(commands)}: the robot\'s driver(s) {", ".join(drivers)} '
                        f'appeared in the graph')
    return BagError(f'refusing to play {", ".join(commands)}: the robot\'s driver(s) {", ".join(drivers)} in the '
                    f'graph (play command topics only into a graph without the robot\'s drivers)')


def publisher_qos(offered: List[Dict[str, object]], depth: int = 100):
    """Offer what the original publishers offered (rosbag2 ``adapt_offer_to_recorded_offers``)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = not offered or all(p.get('reliability') != 'best_effort' for p in offered)
    latched = bool(offered) and all(p.get('durability') == 'transient_local' for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def split_ros_args(argv: Sequence[str]) -> Tuple[List[str], List[str]]:
    """(player arguments, ``--ros-args ...`` part); ``a:=b`` before --ros-args stays ours (--remap)."""
    args = list(argv[1:])
    if '--ros-args' in args:
        i = args.index('--ros-args')
        return args[:i], args[i:]
    return args, []


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='player', description='Publish a rosbag2 MCAP bag into the graph.')
    ap.add_argument('bag', help='bag directory (metadata.yaml + .mcap) or .mcap file')
    ap.add_argument('--rate', type=float, default=1.0, help='playback speed factor (>0, default 1)')
    ap.add_argument('--start', type=float, default=0.0, help='start this many seconds into the bag')
    ap.add_argument('--duration', type=float, default=None, help='play this many seconds of the bag')
    ap.add_argument('--topics', nargs='+', default=None, help='topics to play (default: all)')
    ap.add_argument('--remap', action='append', default=[], metavar='FROM:=TO', help='rename a topic')
    ap.add_argument('--loop', action='store_true', help='start again at the end (until Ctrl-C)')
    ap.add_argument('--loops', type=int, default=None, help='with --loop: stop after this many passes')
    ap.add_argument('--clock', choices=['auto', 'bag', 'generate', 'off'], default='auto',
                    help='/clock: auto = the bag\'s /clock if recorded, else generated from bag time')
    ap.add_argument('--clock-hz', type=float, default=100.0, help='rate of the generated /clock')
    ap.add_argument('--wait-subscribers', type=int, default=0, metavar='N',
                    help='before playing, wait until every played topic has N matched subscriptions')
    ap.add_argument('--wait-timeout', type=float, default=30.0, help='limit of --wait-subscribers [s]')
    ap.add_argument('--delay', type=float, default=0.0, help='sleep before playing [s]')
    ap.add_argument('--play-commands', action='store_true',
                    help='also publish the command topics (' + ', '.join(T.COMMAND_TOPICS) + ', in any '
                    'namespace): left out otherwise, so a bag never reaches an output of a robot by accident; '
                    'refused while a driver of the robot (' + ', '.join(T.ROBOT_DRIVERS) + ') is in the graph')
    ap.add_argument('--graph-settle', type=float, default=3.0, metavar='S',
                    help='before playing a command topic: the graph must not change for this long [s]')
    ap.add_argument('--graph-timeout', type=float, default=15.0, metavar='S',
                    help='before playing a command topic: watch the graph at most this long [s]')
    return ap


def _validate(opts) -> None:
    if not opts.rate > 0:
        raise BagError('--rate must be > 0')
    if not opts.clock_hz > 0:
        raise BagError('--clock-hz must be > 0')
    if not 0 < opts.graph_settle <= opts.graph_timeout:
        raise BagError('--graph-settle must be > 0 and <= --graph-timeout')


def _spin_once(executor, timeout: float) -> None:
    """spin_once that turns a signal-shut-down context (rclpy raises from the wait set) into Ctrl-C.

    Takes the player's own executor, built before playback: ``rclpy.spin_once(node)`` would build the
    global executor lazily, and a Ctrl-C that shuts the context down while that constructor runs makes
    rclpy print an ignored-exception traceback from ``Executor.__del__`` (``_sigint_gc``)."""
    import rclpy
    try:
        executor.spin_once(timeout_sec=timeout)
    except Exception:  # noqa: BLE001 - RCLError / ExternalShutdownException once the context is gone
        if rclpy.ok():
            raise
        raise KeyboardInterrupt from None


def command_outputs(node, the_plan: PlayPlan, clock_mode: str) -> List[str]:
    """The plan's output topics that are command topics once ``node`` resolves them (its namespace and
    its ``--ros-args -r`` remaps applied), before any publisher exists."""
    outputs = list(the_plan.types) + ([T.CLOCK] if clock_mode in ('auto', 'generate') else [])
    return [t for t in dict.fromkeys(outputs)
            if t in the_plan.commands or T.is_command_topic(node.resolve_topic_name(t))]


def watch_for_drivers(node, commands: Sequence[str], settle_s: float, timeout_s: float,
                      period_s: float = 0.1) -> None:
    """Before a command publisher exists: watch the graph (:class:`GraphWatch`); a driver -> BagError."""
    import rclpy
    watch = GraphWatch(settle_s, timeout_s)
    while True:
        if not rclpy.ok():
            raise KeyboardInterrupt
        drivers, done = watch.observe(time.monotonic(), node.get_node_names_and_namespaces())
        if drivers:
            raise drivers_refused(drivers, commands)
        if done:
            return
        time.sleep(period_s)


class Player:
    """Publishes a :class:`PlayPlan` from an rclpy node (created here). With ``commands`` (the command
    topics it publishes, as resolved) it checks the graph for the robot's drivers every
    ``check_period_s`` while it plays, and stops (BagError) when one appears."""

    def __init__(self, node, the_plan: PlayPlan, clock_mode: str, clock_hz: float,
                 commands: Sequence[str] = (), check_period_s: float = 0.2):
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.plan = the_plan
        self._clock_msg = Clock
        self.pubs = {}
        for topic, type_name in the_plan.types.items():
            try:
                cls = T.message_class(type_name)
            except (ImportError, AttributeError, ValueError) as exc:
                raise BagError(f'topic {topic} has type {type_name}, which is not installed here '
                               f'(leave it out with --topics)') from exc
            self.pubs[topic] = node.create_publisher(cls, topic, publisher_qos(the_plan.qos.get(topic, [])))
            recorded = the_plan.hashes.get(topic, '')
            try:
                here = type_hash(type_name)
            except DefinitionError:
                here = ''
            if recorded.startswith('RIHS01_') and here and recorded != here:
                print(f'player: warning: {topic} was recorded with {type_name} {recorded[:15]}..., the installed '
                      f'definition hashes to {here[:15]}... (changed message definition?)', file=sys.stderr)
        self.generate_clock = clock_mode in ('auto', 'generate') and not the_plan.clock_from_bag
        self._clock_pub = (node.create_publisher(Clock, T.CLOCK, publisher_qos([]))
                           if self.generate_clock and T.CLOCK not in self.pubs else None)
        self._clock_period_ns = int(1e9 / clock_hz)
        self.published: Dict[str, int] = {}
        self.commands = list(commands)
        self._check_period_s = check_period_s
        self._next_check = 0.0

    def check_drivers(self) -> None:
        """While command topics are played: a driver of the robot in the graph stops the playback."""
        now = time.monotonic()
        if not self.commands or now < self._next_check:
            return
        self._next_check = now + self._check_period_s
        drivers = drivers_in_graph(self.node.get_node_names_and_namespaces())
        if drivers:
            raise drivers_refused(drivers, self.commands, playing=True)

    def wait_for_subscribers(self, n: int, timeout: float) -> None:
        pubs = list(self.pubs.items()) + ([(T.CLOCK, self._clock_pub)] if self._clock_pub else [])
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(p.get_subscription_count() >= n for _, p in pubs):
                return
            _spin_once(self.executor, 0.05)
        short = [t for t, p in pubs if p.get_subscription_count() < n]
        raise BagError(f'no {n} subscriber(s) on {", ".join(short)} after {timeout:.0f} s')

    def _publish_clock(self, t_ns: int) -> None:
        msg = self._clock_msg()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self._clock_pub.publish(msg)

    def play_once(self, rate: float) -> None:
        import rclpy
        wall0 = time.monotonic()
        last_clock = None
        for t_ns, topic, data in self.plan.iter_items():
            if not rclpy.ok():  # Ctrl-C / SIGTERM: rclpy's handler shut the context down
                raise KeyboardInterrupt
            due = wall0 + (t_ns - self.plan.start_ns) / 1e9 / rate
            while True:
                now = time.monotonic()
                if self._clock_pub is not None:
                    bag_now = self.plan.start_ns + int((now - wall0) * rate * 1e9)
                    bag_now = min(bag_now, t_ns)
                    if last_clock is None or bag_now - last_clock >= self._clock_period_ns:
                        self._publish_clock(bag_now)
                        last_clock = bag_now
                if now >= due:
                    break
                time.sleep(min(due - now, self._clock_period_ns / 1e9 / rate))
            self.check_drivers()
            if self._clock_pub is not None and (last_clock is None or last_clock < t_ns):
                self._publish_clock(t_ns)  # /clock never lags the message being published
                last_clock = t_ns
            self.pubs[topic].publish(data)
            self.published[topic] = self.published.get(topic, 0) + 1


def main(argv: Optional[Sequence[str]] = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    argv = list(sys.argv if argv is None else argv)
    own, ros = split_ros_args(argv)
    opts = build_parser().parse_args(own)
    node = None
    player = None
    code = 1                   # an exception that escapes: Python's own status
    try:
        _validate(opts)
        reader = BagReader(opts.bag)
        the_plan = plan(reader, opts.topics, opts.start, opts.duration, parse_remaps(opts.remap), opts.clock,
                        play_commands=opts.play_commands)
        rclpy.init(args=[argv[0]] + ros,  # our a:=b remaps are ours, not rcl's
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.ALL)
        for why, names in ((LEFT_OUT_COMMAND, 'command topics: play with --play-commands'),
                           (LEFT_OUT_UNKNOWN, 'not in the topic contract: play with --topics')):
            out = [t for t, w in the_plan.left_out.items() if w == why]
            if out:
                print(f'player: left out {", ".join(out)} ({names})', flush=True)
        node = rclpy.create_node('wmm_player')
        commands = [node.resolve_topic_name(t) for t in command_outputs(node, the_plan, opts.clock)]
        if commands and not opts.play_commands:      # remapped onto one by --ros-args -r
            raise commands_refused(commands)
        if commands:
            watch_for_drivers(node, commands, opts.graph_settle, opts.graph_timeout)
        player = Player(node, the_plan, opts.clock, opts.clock_hz, commands)
        if opts.wait_subscribers > 0:
            player.wait_for_subscribers(opts.wait_subscribers, opts.wait_timeout)
        if opts.delay > 0:
            time.sleep(opts.delay)
        passes = 0
        while True:
            player.play_once(opts.rate)
            passes += 1
            if not opts.loop or (opts.loops is not None and passes >= opts.loops):
                break
        summary = ', '.join(f'{t}: {n}' for t, n in sorted(player.published.items()))
        print(f'player: published {sum(player.published.values())} message(s) ({summary})', flush=True)
        if the_plan.damage:
            print(f'player: error: damaged bag, played its healthy part: {the_plan.damage}',
                  file=sys.stderr, flush=True)
            code = EXIT_DAMAGED
            return code
        code = 0
        return code
    except BagError as exc:
        print(f'player: error: {exc}', file=sys.stderr, flush=True)
        code = EXIT_BAD_INPUT
        return code
    except (KeyboardInterrupt, ExternalShutdownException, RuntimeError) as exc:
        # SIGTERM: rclpy's handler shuts the context down under publish() (an RCLError): that is the
        # shutdown asked for; any other RuntimeError is a real error. The error can come just before
        # rclpy.ok() turns false: shutdown_in_progress waits for it (as every node's main does)
        from wmm_control.nodes.common import shutdown_in_progress
        if isinstance(exc, RuntimeError) and not shutdown_in_progress():
            raise
        if player is not None:
            print(f'player: interrupted after {sum(player.published.values())} message(s)', flush=True)
        code = 0      # a requested, clean shutdown: ros2 launch reports it as finished cleanly
        return code
    finally:
        if node is not None:
            # let reliable late messages drain to their readers before the publishers disappear
            end = time.monotonic() + 0.5
            try:
                while player is not None and time.monotonic() < end and rclpy.ok():
                    _spin_once(player.executor, 0.05)
            except KeyboardInterrupt:
                pass
            from wmm_control.exit_deadline import teardown_deadline
            teardown_deadline(code)     # played and printed: a DDS teardown that livelocks must not keep us
            try:
                if player is not None:
                    player.executor.shutdown(timeout_sec=0)
                node.destroy_node()
            except Exception:  # noqa: BLE001 - the context may already be shut down by a signal
                pass
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
