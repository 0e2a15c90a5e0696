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
from typing import Callable, Optional, Sequence

from wmm_control import topics
from wmm_control.exit_deadline import teardown_deadline
from wmm_control.weld_cli import EXIT_COMPLETED, EXIT_FAILED, EXIT_NO_SERVER, EXIT_USAGE, PROG, \
    UsageError, parse_args, progress_bar, progress_text, record_lines, result_text

REJECTION_WAIT_S = 3.0      # for the rejection's /diagnostics status (published at the rejection)
GOAL_RESEND_S = 3.0         # no goal response this long: re-send the same goal id (see GoalSend)
RECORD_WAIT_S = 2.0         # after the result: the longest wait for the weld record's final announcement
RESULT_RESEND_S = 2.0       # a terminal status without a result this long: ask for the result again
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


class GoalSend:
    """Whether our goal was taken, from its goal responses and the action's status topic.

    ``server_is_ready()`` only says our request writers matched the server's readers. Discovery is
    pairwise, so the server's response writer may not yet have matched our fresh reader, and a goal
    response sent before that is dropped: the goal runs on the robot while a plain client waits
    forever. So the goal carries our own id; without a response after ``resend_s`` the same id is sent
    again (the server refuses a known id, and takes it if the first copy never came), and the id in
    ``<action>/_action/status`` also says the goal was accepted. A rejection counts once no copy can
    still be the accepted one: at once for a lone request, after ``status_wait_s`` without our id in
    the status otherwise.
    """

    def __init__(self, now: float, resend_s: float = GOAL_RESEND_S, status_wait_s: float = REJECTION_WAIT_S):
        self.resend_s, self.status_wait_s = resend_s, status_wait_s
        self.sent = 1
        self.last_send = now
        self.first_rejection: Optional[float] = None

    def decide(self, now: float, responses: Sequence[bool], in_status: bool) -> str:
        """``responses``: ``accepted`` of each goal response received so far; ``in_status``: our id seen
        in the status topic. One of ``accepted``, ``accepted (status)``, ``rejected``, ``resend``,
        ``wait``."""
        if any(responses):
            return 'accepted'
        if in_status:
            return 'accepted (status)'
        if responses:
            if self.first_rejection is None:
                self.first_rejection = now
            if self.sent == 1 or now - self.first_rejection >= self.status_wait_s:
                return 'rejected'
            return 'wait'
        if now - self.last_send >= self.resend_s:
            self.sent += 1
            self.last_send = now
            return 'resend'
        return 'wait'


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
        self.goal_status = watch_goal_status(node, name)     # lost goal/result responses: GoalSend
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from wmm_msgs.msg import WeldRecordInfo
        self.records = {}             # record name -> the latest announcement of it (latched topic)
        node.create_subscription(WeldRecordInfo, topics.local(topics.WELD_RECORD),
                                 lambda m: self.records.__setitem__(m.name, m),
                                 QoSProfile(depth=topics.WELD_RECORD_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))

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
    code = EXIT_FAILED          # what an exception on the way out leaves (it is raised all the same)
    try:
        kwargs = {'namespace': opts.namespace} if opts.namespace else {}
        node = rclpy.create_node(f'weld_client_{os.getpid()}', **kwargs)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        bar = opts.progress if opts.progress is not None else sys.stdout.isatty()
        code = run(WeldClient(node, opts, _Out(bar, opts.length)), executor, signals)
        return code
    finally:
        teardown_deadline(code)     # the result is printed: a DDS teardown that hangs must not keep us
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
    handle = _send_goal(wc, executor, goal, t0)
    if handle is None:
        _err('no goal response: the action server went away')
        return EXIT_FAILED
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


def watch_goal_status(node, action_name: str) -> dict:
    """A dict ``goal id bytes -> GoalStatus.status`` kept current from ``<action>/_action/status``."""
    from action_msgs.msg import GoalStatusArray
    from rclpy.qos import qos_profile_action_status_default
    seen: dict = {}

    def on_status(arr) -> None:
        for st in arr.status_list:
            seen[bytes(st.goal_info.goal_id.uuid)] = st.status
    node.create_subscription(GoalStatusArray, action_name + '/_action/status', on_status,
                             qos_profile_action_status_default)
    return seen


def send_goal(client, action_type, goal, goal_status: dict, spin: Callable[[float], None],
              give_up: Callable[[], bool], feedback_callback=None, logger=None):
    """Our goal's handle (accepted or not), or None once ``give_up()``; ``goal_status`` from
    :func:`watch_goal_status`, ``spin(dt)`` runs the node's executor. See :class:`GoalSend`."""
    from rclpy.action.client import ClientGoalHandle
    from unique_identifier_msgs.msg import UUID
    goal_id = UUID(uuid=list(os.urandom(16)))
    key = bytes(goal_id.uuid)

    def send():
        return client.send_goal_async(goal, feedback_callback=feedback_callback, goal_uuid=goal_id)
    futures = [send()]
    decision = GoalSend(time.monotonic())
    while True:
        done = [f.result() for f in futures if f.done()]
        verdict = decision.decide(time.monotonic(), [h.accepted for h in done], key in goal_status)
        if verdict == 'accepted':
            return next(h for h in done if h.accepted)
        if verdict == 'accepted (status)':
            # its goal response was lost: the handle the client would have built from it
            if logger is not None:
                logger.info('goal response lost; the goal is accepted (its id is in the action status)')
            return ClientGoalHandle(client, goal_id, action_type.Impl.SendGoalService.Response(accepted=True))
        if verdict == 'rejected':
            return done[0]
        if verdict == 'resend':
            futures.append(send())
        if give_up():
            return None
        spin(0.05)


def _send_goal(wc: WeldClient, executor, goal, t0: float):
    """A signal now still waits for the answer: an accepted goal must be cancelled."""
    return send_goal(wc.client, wc.Weld, goal, wc.goal_status, lambda dt: executor.spin_once(timeout_sec=dt),
                     lambda: not wc.client.server_is_ready() and time.monotonic() - t0 > wc.opts.timeout,
                     feedback_callback=lambda m: wc.out.feedback(m.feedback), logger=wc.node.get_logger())


def _follow(wc: WeldClient, executor, signals: list, handle) -> int:
    from action_msgs.msg import GoalStatus
    out, Weld = wc.out, wc.Weld
    results = [handle.get_result_async()]
    terminal = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED, GoalStatus.STATUS_ABORTED)
    key = bytes(handle.goal_id.uuid)
    ended_since = None
    cancel = None
    handled = 0
    lost_since = None
    while not any(r.done() for r in results):
        # the result request is idempotent: re-asked if the goal ended and no answer came (a lost reply)
        if wc.goal_status.get(key) in terminal:
            ended_since = time.monotonic() if ended_since is None else ended_since
            if time.monotonic() - ended_since >= RESULT_RESEND_S:
                results.append(handle.get_result_async())
                ended_since = time.monotonic()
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
    res = next(r for r in results if r.done()).result()
    if res.result.verdict:
        # the record's flagged stretches come with its final announcement (latched): wait for it, briefly
        info = None
        deadline = time.monotonic() + RECORD_WAIT_S
        while time.monotonic() < deadline:
            info = next((m for m in wc.records.values() if m.done and m.verdict == res.result.verdict
                         and (m.name == res.result.record or not res.result.record)), None)
            if info is not None:
                break
            executor.spin_once(timeout_sec=0.05)
        for line in record_lines(res.result, info):
            out.line(line)
    out.line(result_text(res.result))       # the last line: the result
    ok = res.status == GoalStatus.STATUS_SUCCEEDED and res.result.outcome == Weld.Result.COMPLETED
    return EXIT_COMPLETED if ok else EXIT_FAILED


if __name__ == '__main__':
    sys.exit(main())
