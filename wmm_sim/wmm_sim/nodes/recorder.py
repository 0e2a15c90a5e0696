"""Recorder node: writes graph topics into a rosbag2 MCAP bag directory, as ``ros2 bag record -s mcap``.

Generic serialized subscriptions (``raw=True``: the CDR bytes go to the bag untouched), one per topic,
created when the topic's first publisher is discovered (the graph is polled, so topics that appear
later are recorded too). The subscription QoS follows the publishers' offers (reliable if all offer
reliable, transient-local if all do), with a deep keep-last queue so bursts are not dropped. The
offered profiles and the type hash go into the bag as rosbag2 writes them.

The bag is flushed (chunk closed, ``metadata.yaml`` rewritten) every ``flush_period_s``: killed with
SIGKILL, the bag stays readable up to the last flush. Messages received per topic are logged, published
on ``/diagnostics`` and printed at exit.

The parameters of the nodes in ``capture_parameters_of`` (default: both controllers) are read through
their parameter services when they appear and stored as YAML in ``custom_data`` under
``wmm.parameters.<node>`` (``replay_check`` restarts the controllers with them).

Run: ``ros2 run wmm_sim recorder --ros-args -p output:=bags/run1`` (``-p topics:=[...]`` to choose).
In-process: ``rec = Recorder(output='bags/run1')`` is an ordinary rclpy Node; spin it with
``spin(rec, executor)`` (drains the subscriptions directly, faster than executor dispatch) or any
executor, and call ``rec.close()`` at the end (summary + final metadata.yaml).
"""
from __future__ import annotations

import sys
import threading
import time
from datetime import datetime
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from wmm_control import topics as T
from wmm_sim.bag import BagWriteError, BagWriter, DefinitionError, qos_profile_dict
from wmm_sim.bag.writer_process import BagWriterProcess
from wmm_sim.bag.definitions import full_message_definition, type_hash
from wmm_sim.graph import RECORDED_TOPICS

# the robot's topics relative (they follow the recorder's namespace, like the graph it records), the
# global ones absolute; the bag stores the resolved names (what `ros2 topic list` shows)
DEFAULT_TOPICS = tuple(T.local(t) for t in RECORDED_TOPICS)


def default_bag_name(now: Optional[datetime] = None) -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` as ``ros2 bag record`` names a bag directory."""
    return (now or datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def parse_custom_data(items: Sequence[str]) -> Dict[str, str]:
    """``['key=value', ...]`` -> dict; raises ValueError naming a malformed item."""
    out = {}
    for item in items:
        if not item:
            continue
        key, sep, value = item.partition('=')
        if not sep or not key.strip():
            raise ValueError(f'custom_data item {item!r} is not key=value')
        out[key.strip()] = value
    return out


def subscription_qos(offered: List[Dict[str, object]], depth: int) -> QoSProfile:
    """rosbag2's ``adapt_request_to_offers``: reliable/transient-local only if every publisher offers it."""
    reliable = bool(offered) and all(p.get('reliability') == 'reliable' for p in offered)
    latched = bool(offered) and all(p.get('durability') == 'transient_local' for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class Recorder(Node):
    """Record topics into a rosbag2 MCAP bag. Arguments override the ROS parameters of the same name."""

    def __init__(self, output: Optional[str] = None, topics: Optional[Sequence[str]] = None,
                 custom_data: Optional[Dict[str, str]] = None, node_name: str = T.RECORDER, **kwargs):
        super().__init__(node_name, **kwargs)
        self._declare()
        if output is not None:
            self.set_parameters([rclpy.parameter.Parameter('output', value=str(output))])
        if topics is not None:
            self.set_parameters([rclpy.parameter.Parameter('topics', value=list(topics))])
        p = lambda name: self.get_parameter(name).value  # noqa: E731
        self.wanted: List[str] = list(dict.fromkeys(p('topics')))
        extra = parse_custom_data(p('custom_data'))
        extra.update(custom_data or {})
        out = p('output') or default_bag_name()
        self.bag_path = Path(out)
        writer = BagWriterProcess if p('writer_process') else BagWriter
        self.writer = writer(self.bag_path, chunk_size=p('chunk_size'), custom_data=extra)
        self._depth = int(p('queue_depth'))
        self._stores = {}
        self._stamped: Dict[str, Callable] = {}     # topic -> f(cdr, received_ns, source_ns)
        self._use_receive_stamp = not p('use_sim_time')
        self._subs = {}
        self._handed_over: set = set()              # topics the composed process's bus feeds (direct_store)
        self._received: Dict[str, int] = {}
        self._problems: Dict[str, str] = {}
        self._write_error: Optional[str] = None
        self._lock = threading.Lock()
        self._started = time.monotonic()
        self._capture = {n.lstrip('/'): None for n in p('capture_parameters_of') if n}
        from diagnostic_msgs.msg import DiagnosticArray
        self._diag_pub = self.create_publisher(DiagnosticArray, T.local(T.DIAGNOSTICS), T.QOS_DEPTH)
        self.create_timer(p('discovery_period_s'), self._discover)
        self.create_timer(p('flush_period_s'), self._flush)
        self.create_timer(p('report_period_s'), self._report)
        self.create_timer(p('log_period_s'), self._log_counts)
        self.add_on_set_parameters_callback(self._refuse_changes)
        self.get_logger().info(f'recording {len(self.wanted)} topic(s) into {self.bag_path}')
        self._discover()

    # -- parameters ------------------------------------------------------------------------------
    def _declare(self) -> None:
        def d(name, default, description, ptype, lo=None, hi=None, step=0):
            desc = ParameterDescriptor(name=name, type=ptype, description=description)
            if ptype == ParameterType.PARAMETER_DOUBLE:
                desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
            elif ptype == ParameterType.PARAMETER_INTEGER and lo is not None:
                desc.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=step)]
            self.declare_parameter(name, default, desc)
        S, SA = ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_STRING_ARRAY
        D, I = ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER  # noqa: E741
        d('output', '', 'bag directory to create (must not exist); empty: rosbag2_<date-time> here', S)
        d('topics', list(DEFAULT_TOPICS), 'topics to record (recorded when their first publisher appears; relative names follow the recorder\'s namespace)', SA)
        d('custom_data', [''], 'key=value pairs stored in metadata.yaml custom_data', SA)
        d('discovery_period_s', 0.25, 'graph polling period for new publishers [s]', D, 0.01, 10.0)
        d('flush_period_s', 1.0, 'period of chunk flush + metadata.yaml rewrite (crash safety) [s]', D, 0.05, 60.0)
        d('report_period_s', 1.0, 'period of the /diagnostics report [s]', D, 0.1, 60.0)
        d('log_period_s', 10.0, 'period of the received-counts log line [s]', D, 0.5, 3600.0)
        d('chunk_size', 786432, 'MCAP chunk size [bytes]', I, 1024, 64 * 1024 * 1024)
        d('queue_depth', 1000, 'subscription keep-last depth (no drops while the recorder catches up)', I, 1, 100000)
        d('capture_parameters_of', [T.MANIPULATOR_CONTROLLER, T.PLATFORM_CONTROLLER],
          'nodes whose parameters are stored in custom_data (wmm.parameters.<node>, YAML) once they appear',
          SA)
        d('writer_process', False, 'write the bag from a child process (wmm_sim.bag.writer_process): this node '
          'only serialises and pipes, the MCAP is written on another core (the composed sim process sets it)',
          ParameterType.PARAMETER_BOOL)

    def _refuse_changes(self, params) -> SetParametersResult:
        if getattr(self, 'writer', None) is not None:
            return SetParametersResult(successful=False, reason='recorder parameters are fixed once recording')
        return SetParametersResult(successful=True)

    # -- discovery -------------------------------------------------------------------------------
    def _discover(self) -> None:
        self._capture_parameters()
        for topic in self.wanted:
            if topic in self._subs or topic in self._problems:
                continue
            try:
                infos = self.get_publishers_info_by_topic(self.resolve_topic_name(topic))   # + remaps
            except Exception as exc:  # noqa: BLE001 - graph query failing is not fatal
                self.get_logger().warn(f'graph query for {topic} failed: {exc}')
                continue
            infos = [i for i in infos if i.node_name != self.get_name() or topic != T.DIAGNOSTICS] or infos
            if not infos:
                continue
            self._start_topic(topic, infos)

    def _start_topic(self, topic: str, infos) -> None:
        types = sorted({i.topic_type for i in infos})
        type_name = types[0]
        if len(types) > 1:
            self.get_logger().warn(f'{topic} is published with several types {types}; recording {type_name}')
        try:
            msg_cls = T.message_class(type_name)
            definition = full_message_definition(type_name)
        except (ImportError, AttributeError, ValueError, DefinitionError) as exc:
            self._problems[topic] = f'type {type_name} is not installed here ({exc})'
            self.get_logger().error(f'cannot record {topic}: {self._problems[topic]}')
            return
        offered = [qos_profile_dict(i.qos_profile) for i in infos if i.topic_type == type_name]
        hashes = [str(i.topic_type_hash) for i in infos if i.topic_type == type_name]
        digest = next((h for h in hashes if h.startswith('RIHS01_')), None)
        try:
            digest = digest or type_hash(type_name)
        except DefinitionError:
            digest = ''
        bag_topic = self.resolve_topic_name(topic)    # relative names: under the recorder's namespace
        try:
            self.writer.add_topic(bag_topic, type_name, offered, type_description_hash=digest, definition=definition)
        except (OSError, BagWriteError) as exc:     # the writer process gone, the bag's disk full
            if not self._write_error:
                self._fail(exc)
            return
        self._received[topic] = 0

        stamped = self._stamped[topic] = self._stamped_store(topic, bag_topic)

        def store(data, info):
            if info:
                stamped(data, info.get('received_timestamp'), info.get('source_timestamp'))
            else:
                stamped(data, None, None)

        self._stores[topic] = store
        self._subs[topic] = self.create_subscription(msg_cls, topic, store,
                                                     subscription_qos(offered, self._depth), raw=True)
        self.get_logger().info(f'recording {topic} [{type_name}]')

    # -- parameters of other nodes (replay_check restarts the controllers with them) ------------
    def _capture_parameters(self) -> None:
        pending = [n for n, state in self._capture.items() if state is None]
        if not pending:
            return
        present = set(self.get_node_names())
        for name in pending:
            if name not in present:
                continue
            from rclpy.parameter_client import AsyncParameterClient
            client = AsyncParameterClient(self, name)
            if not client.services_are_ready():
                continue
            self._capture[name] = 'listing'
            client.list_parameters(callback=lambda fut, n=name, c=client: self._on_list(n, c, fut))

    def _on_list(self, name, client, fut) -> None:
        try:
            names = sorted(fut.result().result.names)
        except Exception as exc:  # noqa: BLE001 - retry on the next discovery tick
            self.get_logger().warn(f'listing the parameters of {name} failed: {exc}')
            self._capture[name] = None
            return
        client.get_parameters(names, callback=lambda f: self._on_values(name, names, f))

    def _on_values(self, name, names, fut) -> None:
        import yaml
        from rclpy.parameter import parameter_value_to_python
        try:
            values = fut.result().values
        except Exception as exc:  # noqa: BLE001
            self.get_logger().warn(f'reading the parameters of {name} failed: {exc}')
            self._capture[name] = None
            return
        params = {}
        for n, v in zip(names, values):
            value = parameter_value_to_python(v)
            if value is not None:  # array parameters come as array.array / tuples: plain lists for YAML
                params[n] = value.tolist() if hasattr(value, 'tolist') else (
                    list(value) if isinstance(value, tuple) else value)
        try:
            self.writer.set_custom_data(f'wmm.parameters.{name}', yaml.safe_dump(params, sort_keys=True))
        except (OSError, BagWriteError) as exc:
            if not self._write_error:
                self._fail(exc)
            return
        self._capture[name] = 'done'
        self.get_logger().info(f'stored the {len(params)} parameters of {name} in the bag')

    def captured_parameters(self) -> Dict[str, str]:
        return {n: s for n, s in self._capture.items()}

    # -- housekeeping ----------------------------------------------------------------------------
    def _fail(self, exc: BaseException) -> None:
        self._write_error = f'writing {self.bag_path} failed: {exc}'
        self.get_logger().error(self._write_error + ' (recording stopped; the bag holds what was flushed)')

    def _flush(self) -> None:
        if self._write_error:
            return
        try:
            self.writer.flush()
        except (OSError, BagWriteError) as exc:
            self._fail(exc)

    def _stamped_store(self, topic: str, bag_topic: str):
        """``f(cdr, received_ns, source_ns)``: count the message and write it to ``bag_topic``. Log time:
        the receive stamp, or the recorder's clock when it runs on sim time or has none; publish time:
        the source stamp, else the log time. A failed write stops the recording (``_fail``)."""
        write = self.writer.writer_for(bag_topic)
        received = self._received
        # the clock's own handle: Clock.now() builds an rclpy Time (3.4 us against 1.6, measured), and
        # on sim time every message of a recorded step reads it
        clock = self.get_clock().handle
        use_receive_stamp = self._use_receive_stamp

        def stamped(data, t_recv, t_src) -> None:
            received[topic] += 1
            if self._write_error:
                return
            if use_receive_stamp and t_recv:
                t = int(t_recv)
            else:
                with clock:
                    t = clock.get_now().nanoseconds
            try:
                write(t, data, int(t_src) if t_src else t)
            except (OSError, BagWriteError) as exc:  # disk full, bag removed: say so, stop writing
                self._fail(exc)
        return stamped

    def direct_store(self, topic: str):
        """Hand ``topic`` over to the composed process's in-process bus: ``f(cdr, received_ns,
        source_ns)``, what ``store`` does, which the bus calls with its publish time as both stamps. From
        then on :meth:`drain` no longer takes from the topic's subscription (what DDS brings it is a copy
        of a local publish; the bus discards those): ~1.5 us an empty take, 17 topics, every loop turn."""
        self._handed_over.add(topic)
        return self._stamped[topic]

    def drain(self, limit: int = 10000) -> int:
        """Take every queued message of every subscription not handed over (:meth:`direct_store`) directly
        (no executor dispatch, which costs several times the write itself in rclpy); how many."""
        n = 0
        for topic, sub in list(self._subs.items()):
            if topic in self._handed_over:
                continue
            store = self._stores[topic]
            with sub.handle:
                while n < limit:
                    taken = sub.handle.take_message(sub.msg_type, True)
                    if taken is None:
                        break
                    store(taken[0], taken[1])
                    n += 1
        return n

    def counts(self) -> Dict[str, int]:
        """Messages received so far per recorded topic (topics without a publisher yet: absent)."""
        return dict(self._received)

    def _report(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        total = sum(self._received.values())
        waiting = [t for t in self.wanted if t not in self._subs and t not in self._problems]
        level = DiagnosticStatus.WARN if self._problems else DiagnosticStatus.OK
        message = f'recording {len(self._subs)} topic(s), {total} message(s) into {self.bag_path}'
        if self._write_error:
            level, message = DiagnosticStatus.ERROR, self._write_error
        if self._problems:
            message += '; not recordable: ' + ', '.join(sorted(self._problems))
        st = DiagnosticStatus(level=level, name=T.diagnostic_name(self), message=message, hardware_id='wmm')
        st.values = ([KeyValue(key=t, value=str(n)) for t, n in sorted(self._received.items())]
                     + [KeyValue(key=t, value='no publisher yet') for t in waiting]
                     + [KeyValue(key=t, value=why) for t, why in sorted(self._problems.items())])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)

    def _log_counts(self) -> None:
        counts = ', '.join(f'{t} {n}' for t, n in sorted(self._received.items()))
        self.get_logger().info(f'received {sum(self._received.values())} message(s): {counts or "none yet"}')

    def report_text(self) -> str:
        lines = [f'{self.bag_path}: {sum(self._received.values())} message(s) received']
        if self._write_error:
            lines.append(f'  ERROR: {self._write_error}')
        lines += [f'  {t}: {n}' for t, n in sorted(self._received.items())]
        lines += [f'  {t}: no publisher seen' for t in self.wanted if t not in self._subs and t not in self._problems]
        lines += [f'  {t}: NOT RECORDED, {why}' for t, why in sorted(self._problems.items())]
        return '\n'.join(lines)

    def close(self) -> None:
        """Stop recording: destroy subscriptions, write the MCAP summary and the final metadata.yaml."""
        for sub in list(self._subs.values()):
            try:
                self.destroy_subscription(sub)
            except Exception:  # noqa: BLE001 - context may already be shut down
                pass
        try:
            self.writer.close()
        except (OSError, BagWriteError) as exc:
            self._fail(exc)


SPIN_EVERY_S = 0.02     # wall time between executor turns while recording (timers, services, discovery)
# after the first message, wait this long and drain the batch: a drain tries every topic, so draining
# after each single message (1 kHz x 12 topics) cost more per message than the executor loop before
# it (bench_recorder: 4107 of 3.6 M dropped); queue_depth (1000) covers far more than this
BATCH_S = 0.002


def spin(node: Recorder, executor) -> None:
    """Spin the recorder: while messages flow, block in one wait set over the recorded subscriptions,
    let a batch gather, drain it directly, call the ready timers here and give the executor a turn every
    SPIN_EVERY_S (service responses of the parameter capture, parameter services, new topics); once the
    flow stops, block in the executor, which wakes for anything (a message, a response, a timer).

    Why: draining and then spinning the executor after every batch rebuilt the executor's wait set over
    every entity each time messages came, which at 15 topics x 100 Hz was a busy loop (bench_hil: the
    recorder 46 % of a core during a --hil weld, 18 % with this loop). The executor's turns alone paced
    the timers and the capture's responses at one callback per turn, which made the capture miss a
    publisher that lived only briefly (test_record_synthetic_graph_read_back_with_rosbags in a fresh
    clone). (A 2 ms poll here burnt ~half a core idle.)"""
    from wmm_control.nodes.direct_wait import DirectWait, call_ready_timers, executor_baseline
    if executor_baseline():
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.0 if node.drain() else 0.1)
        return
    known: List = []
    waiter = None
    flowing = False
    last = 0.0
    while rclpy.ok():
        subs = list(node._subs.values())
        if subs != known:                      # a topic discovered: a new wait set over all of them
            known, waiter = subs, (DirectWait(node, subs) if subs else None)
        if waiter is None or not flowing:
            executor.spin_once(timeout_sec=0.05)
            flowing = node.drain() > 0
            continue
        waiter.wait_ready(0.05)
        time.sleep(BATCH_S)                    # let a batch gather: one drain per batch, not per message
        flowing = node.drain() > 0
        call_ready_timers((node,))
        now = time.monotonic()
        if now - last >= SPIN_EVERY_S:
            last = now
            executor.spin_once(timeout_sec=0.0)


def main(argv: Optional[Sequence[str]] = None) -> int:
    import argparse
    from wmm_control.nodes.common import shutdown_is_normal
    from rclpy.utilities import remove_ros_args
    argv = list(sys.argv if argv is None else argv)
    ap = argparse.ArgumentParser(prog='recorder', description='Record topics into a rosbag2 MCAP bag.')
    ap.add_argument('--executor', choices=('single',), default='single',
                    help='rclpy executor (EventsExecutor hangs with raw message-info subscriptions here)')
    ap.parse_args(remove_ros_args(argv)[1:])   # --help, and a clear error for unknown options
    rclpy.init(args=argv, signal_handler_options=rclpy.signals.SignalHandlerOptions.ALL)
    node = None
    code = 0
    try:
        with shutdown_is_normal():
            node = Recorder()
            from rclpy.executors import SingleThreadedExecutor
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            spin(node, executor)
    except Exception as exc:  # noqa: BLE001 - one clear line, not a traceback
        print(f'recorder: error: {exc}', file=sys.stderr, flush=True)
        code = 2
    finally:
        from wmm_control.exit_deadline import teardown_deadline
        if node is not None:
            node.close()
            print(node.report_text(), flush=True)
        teardown_deadline(code)         # the bag is closed: a DDS teardown that livelocks must not keep us
        if node is not None:
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001
                pass
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
