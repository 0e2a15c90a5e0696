"""``ros2 run wmm_control weld [--speed 7.5mm/s] [--length 0.4] [--schedule NAME] [--namespace NAME]``:
weld one seam through the weld supervisor's ``Weld`` action (issue 13 item 7).

- Sends the goal to ``wmm/weld``, relative, so it follows this client's namespace: ``--namespace
  robot1`` (or ``--ros-args -r __ns:=/robot1``) reaches ``/robot1/wmm/weld``. Speeds in mm/s or m/s
  (:mod:`wmm_control.weld_cli`); no ``--speed`` = the schedule's speed, resolved by the supervisor
  from the robot's schedule file.
- Shows the feedback: a progress bar (phase, distance, speed, e1/e2/e3, arc) on a terminal, one
  plain line per phase change and at most one a second otherwise (``--bar`` / ``--lines`` force one).
- Ctrl-C (SIGINT) and SIGTERM cancel the goal: the supervisor's controlled stop (ramp down, crater
  fill, post flow) from wherever the cycle is; the client waits for the result and prints it. A second
  signal counts only once the cancel was accepted (so the copy of a Ctrl-C that ``ros2 run`` forwards
  is not a second one) and leaves at once: the supervisor finishes the stop by itself. (Leaving without
  a cancel would not stop the weld: a goal outlives its client.)
- A rejected goal prints the reason. A ROS 2 goal response carries none: the supervisor publishes it
  on ``/diagnostics`` (its status's ``last_rejection``, with a ``rejections`` counter and the
  ``action`` it serves); the client reads the counter before sending and the first status of its
  supervisor whose counter moved after the rejection. (Chosen over a service: no new interface, and
  an operator tool such as rqt_robot_monitor shows the same line.)

Exit status: 0 only on COMPLETED; 1 aborted, cancelled, rejected or the server lost; 2 bad usage;
3 no action server within ``--timeout``.
"""
from __future__ import annotations

import os
import signal
import sys
import time
from typing import Optional, Sequence

from wmm_control import topics
from wmm_control.weld_cli import EXIT_COMPLETED, EXIT_FAILED, EXIT_NO_SERVER, EXIT_USAGE, PROG, \
    UsageError, parse_args, progress_bar, progress_text, result_text

REJECTION_WAIT_S = 3.0      # for the rejection's /diagnostics status (published at the rejection)
FIRST_STATUS_WAIT_S = 2.0   # for a first status (the supervisor publishes 1 Hz and on change)
LINE_PERIOD_S = 1.0         # plain lines: at most one a second besides the phase changes


def _err(text: str) -> None:
    print(f'{PROG}: {text}', file=sys.stderr, flush=True)


class _Out:
    """Progress output: a bar rewritten in place on a TTY, plain lines otherwise."""

    def __init__(self, bar: bool, length: float):
        self.bar, self.length = bar, length
        self.phase = ''
        self.last_line = -1e9
        self.open_bar = False

    def feedback(self, fb) -> None:
        now = time.monotonic()
        if self.bar:
            end = '\n' if fb.phase != self.phase and self.phase else ''
            sys.stdout.write(end + '\r' + progress_bar(fb, self.length) + '\x1b[K')
            sys.stdout.flush()
            self.open_bar = True
        elif fb.phase != self.phase or now - self.last_line >= LINE_PERIOD_S:
            print(progress_text(fb, self.length), flush=True)
            self.last_line = now
        self.phase = fb.phase

    def line(self, text: str) -> None:
        if self.open_bar:
            sys.stdout.write('\n')
            self.open_bar = False
        print(text, flush=True)


class WeldClient:
    def __init__(self, node, opts, out: _Out):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.action import ActionClient
        from wmm_msgs.action import Weld
        self.node, self.opts, self.out = node, opts, out
        self.Weld = Weld
        name = topics.local(topics.WELD_ACTION)
        self.action_name = node.resolve_topic_name(name)
        self.client = ActionClient(node, Weld, name)
        self.status = None            # the last /diagnostics status of our supervisor
        node.create_subscription(DiagnosticArray, topics.local(topics.DIAGNOSTICS), self._on_diag, 50)

    def _on_diag(self, arr) -> None:
        for st in arr.status:
            values = {kv.key: kv.value for kv in st.values}
            if values.get('action') == self.action_name:
                self.status = values

    def rejections(self) -> Optional[int]:
        try:
            return int(self.status['rejections']) if self.status is not None else None
        except (KeyError, ValueError):
            return None


def main(argv: Optional[Sequence[str]] = None) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args
    argv = list(sys.argv if argv is None else argv)
    try:
        opts = parse_args(remove_ros_args(argv)[1:])
    except UsageError as exc:
        _err(f'error: {exc}')
        return EXIT_USAGE
    signals = []

    def on_signal(signum, _frame):
        signals.append(signum)
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:
        _err(f'error: bad ROS arguments: {str(exc).splitlines()[0]}')
        return EXIT_USAGE
    node = None
    try:
        kwargs = {'namespace': opts.namespace} if opts.namespace else {}
        node = rclpy.create_node(f'weld_client_{os.getpid()}', **kwargs)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        bar = opts.progress if opts.progress is not None else sys.stdout.isatty()
        return run(WeldClient(node, opts, _Out(bar, opts.length)), executor, signals)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)


def _spin_until(executor, pred, deadline: float, signals=None) -> bool:
    while not pred():
        if time.monotonic() >= deadline or (signals is not None and signals):
            return pred()
        executor.spin_once(timeout_sec=0.05)
    return True


def run(wc: WeldClient, executor, signals: list) -> int:
    opts, out, Weld = wc.opts, wc.out, wc.Weld
    t0 = time.monotonic()
    if not _spin_until(executor, wc.client.server_is_ready, t0 + opts.timeout, signals):
        if signals:
            _err('interrupted before a goal was sent')
            return EXIT_FAILED
        _err(f'no action server {wc.action_name} within {opts.timeout:g} s (is the weld supervisor running'
             + (f' in {opts.namespace}' if opts.namespace else '') + '?)')
        return EXIT_NO_SERVER
    _spin_until(executor, lambda: wc.status is not None, time.monotonic() + FIRST_STATUS_WAIT_S, signals)
    if signals:
        _err('interrupted before a goal was sent')
        return EXIT_FAILED
    before = wc.rejections()
    goal = Weld.Goal(travel_speed=float(opts.speed), length=float(opts.length), schedule=opts.schedule)
    speed = f'{opts.speed * 1e3:g} mm/s' if opts.speed > 0 else "the schedule's speed"
    length = f'{opts.length:g} m' if opts.length > 0 else 'to the seam end'
    out.line(f'weld: {wc.action_name}: schedule {opts.schedule}, {speed}, {length}')
    sent = wc.client.send_goal_async(goal, feedback_callback=lambda m: out.feedback(m.feedback))
    # the goal response: a signal now still waits for it (an accepted goal must be cancelled)
    while not sent.done():
        if not wc.client.server_is_ready() and time.monotonic() - t0 > opts.timeout:
            break
        executor.spin_once(timeout_sec=0.05)
    if not sent.done():
        _err('no goal response: the action server went away')
        return EXIT_FAILED
    handle = sent.result()
    if not handle.accepted:
        def moved():
            n = wc.rejections()
            return n is not None and (before is None or n > before) and wc.status.get('last_rejection')
        if _spin_until(executor, moved, time.monotonic() + REJECTION_WAIT_S):
            out.line(f'REJECTED: {wc.status["last_rejection"]}')
        else:
            out.line(f'REJECTED (the reason did not reach /diagnostics within {REJECTION_WAIT_S:g} s: see the '
                     f'weld supervisor\'s log)')
        return EXIT_FAILED
    return _follow(wc, executor, signals, handle)


def _follow(wc: WeldClient, executor, signals: list, handle) -> int:
    from action_msgs.msg import GoalStatus
    out, Weld = wc.out, wc.Weld
    result = handle.get_result_async()
    cancel = None
    handled = 0
    lost_since = None
    while not result.done():
        if len(signals) > handled:
            handled = len(signals)
            if cancel is None:
                name = signal.Signals(signals[-1]).name
                out.line(f'{name}: cancelling the weld (controlled stop); waiting for the result '
                         f'(again to leave without waiting)')
                cancel = handle.cancel_goal_async()
            elif cancel.done():
                out.line('leaving without the result: the supervisor finishes the controlled stop')
                return EXIT_FAILED
        if wc.client.server_is_ready():
            lost_since = None
        elif lost_since is None:
            lost_since = time.monotonic()
        elif time.monotonic() - lost_since > wc.opts.timeout:
            out.line(f'lost the action server {wc.action_name} for {wc.opts.timeout:g} s: no result')
            return EXIT_FAILED
        executor.spin_once(timeout_sec=0.05)
    res = result.result()
    out.line(result_text(res.result))
    ok = res.status == GoalStatus.STATUS_SUCCEEDED and res.result.outcome == Weld.Result.COMPLETED
    return EXIT_COMPLETED if ok else EXIT_FAILED


if __name__ == '__main__':
    sys.exit(main())
