"""Command forwarding shared by base_driver and arm_driver: the last line before the motors.

A ROS command reaches the board only if all of these hold (checked in this order; the first that
fails refuses it, zero is sent instead, and the diagnostics name why):

1. the e-stop (``/wmm/estop``) is not pressed (the driver listens itself; pressing it zeroes the
   board at once, without waiting for a command) -- ERROR;
2. the board reports no hardware fault (FLAG_FAULT, OVERCURRENT, ...; see driver_base) -- ERROR;
3. it comes from the expected publisher: the node named by ``expected_publisher`` (read-only;
   default the controller that owns the topic, a relative name resolved in the driver's namespace)
   *as the single publisher of the topic* (graph API ``get_publishers_info_by_topic``, asked for
   every command: rclpy 7.1's MessageInfo carries no publisher GID). A bag player, a second
   controller started by mistake or a stray ``ros2 topic pub`` is refused, and so is the expected
   controller while a second publisher is on the topic -- ERROR naming the nodes;
4. it is not ``safe_stop`` (zero is sent: the controller asked for it) -- WARN;
5. its ``header.stamp`` is within ``command_timeout_s`` of now on the driver's clock (the ROS clock:
   wall time on the robot, ``/clock`` with ``use_sim_time``; an unstamped or replayed command is
   stale) -- ERROR;
6. it is finite, well formed and within ``max_*`` -- WARN.

The drivers do not latch: they hold zero while the e-stop is pressed and while the commands carry
``safe_stop``; the latch (and its reset) is the controllers' (they keep sending ``safe_stop`` until an
explicit reset). No command for ``command_timeout_s`` (monotonic clock) -> one explicit zero (the
board's own watchdog would zero the outputs a little later anyway). Deactivate, port loss and
reconnect send zero. ``command_timeout_s``, ``max_*``, ``expected_publisher`` and
``max_board_watchdog_ms`` are read-only: set from the parameter file at start, refused by
``ros2 param set`` (they must hold even if a controller is replaced, doc/SECURITY.md).
"""
from __future__ import annotations

import collections
import math
import threading
import time
from typing import Deque, List, Optional, Sequence, Tuple

from wmm_drivers.nodes.driver_base import ERROR, OK, WARN


def full_node_name(namespace: str, name: str) -> str:
    return namespace.rstrip('/') + '/' + name.strip('/')


def topic_publishers(node, topic: str) -> List[str]:
    """The full names of ``topic``'s publishers (graph API; ``topic`` relative: in ``node``'s namespace)."""
    infos = node.get_publishers_info_by_topic(topic)
    # a publisher whose node is not discovered yet is listed as _NODE_NAME_UNKNOWN_: refused too
    return sorted(full_node_name(i.node_namespace, i.node_name) if '_UNKNOWN_' not in i.node_name
                  else '(a node not yet discovered)' for i in infos)


def publisher_refusal(pubs: Sequence[str], expected: str, topic: str, what: str) -> str:
    """'' when ``expected`` is the single publisher of ``topic``, else why its messages are refused."""
    if list(pubs) == [expected]:
        return ''
    if len(pubs) > 1:
        return (f'from {topic}: it has {len(pubs)} publishers ({", ".join(pubs)}); only {expected} may '
                f'{what}, as the single publisher')
    return (f'from {", ".join(pubs) or "an unknown publisher"} on {topic}: only {expected} may {what} '
            f'(parameter expected_publisher)')


class MotorCommandForwarder:
    def __init__(self, node, send, n: int, limit_param: str, topic: str, default_publisher: str):
        self.node, self._send, self.n, self.limit_param, self.topic = node, send, n, limit_param, topic
        from wmm_control import topics as _topics
        self._local_topic = _topics.local(topic)
        self.seq = 0
        self.sent = 0
        self.refused = 0
        self.last_refusal = ''
        self.refusal_level = OK
        self.last_cmd_wall: Optional[float] = None
        self.zeroed_for_timeout = True
        self.last_sent: Tuple[float, ...] = (0.0,) * n
        self.recent_seqs: Deque[int] = collections.deque(maxlen=256)   # for last_cmd_sequence checks
        self._lock = threading.Lock()
        node._declare('command_timeout_s', 0.1, 'a command stamped further than this from now is refused; no '
                      'command for this long -> zero sent to the motors [s] (read-only)', (0.005, 10.0),
                      read_only=True)
        node._declare('expected_publisher', default_publisher,
                      'the only node whose commands reach the motors, and only while it is the single publisher '
                      'of the topic (relative: in the driver\'s namespace) (read-only)', read_only=True)
        node._declare('max_board_watchdog_ms', 250, 'configure fails if the motor board announces no watchdog or '
                      'one longer than this [ms] (read-only)', (1, 10000), read_only=True)
        name = node.p('expected_publisher')
        self.expected = name if name.startswith('/') else full_node_name(node.get_namespace(), name)
        self.estop_pressed = False
        from wmm_control.nodes.estop_inputs import EstopInputs
        self._estops = EstopInputs(node, self._on_estop)     # the robot's and the shop's: either
        self.timer = node.create_timer(0.02, self._check_timeout)

    def _on_estop(self, msg, source: str) -> None:
        pressed = self._estops.pressed
        if pressed and not self.estop_pressed:
            self.estop_pressed = True
            self.zero()                    # at the press, not at the next command
            self.node.get_logger().error('e-stop pressed (/wmm/estop): motors zero, commands refused until released')
            self.node.publish_diagnostics()
        elif not pressed and self.estop_pressed:
            self.estop_pressed = False
            self.node.get_logger().info('e-stop released: commands forwarded again (the controllers hold their '
                                        'own latch until reset)')
            self.node.publish_diagnostics()

    # -- the gate ------------------------------------------------------------------------------------
    def _publishers(self) -> List[str]:
        return topic_publishers(self.node, self._local_topic)

    def _stamp_age_s(self, stamp) -> Optional[float]:
        """now - stamp on the driver's clock [s]; None for an unstamped command."""
        ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if ns <= 0:
            return None
        return (self.node.get_clock().now().nanoseconds - ns) * 1e-9

    def forward(self, values: Sequence[float], stamp=None, safe_stop: bool = False) -> None:
        """Called from the ROS subscription with the command's values, stamp and safe_stop flag."""
        node = self.node
        self.last_cmd_wall = time.monotonic()
        self.zeroed_for_timeout = False
        if not node.active:
            return
        if self.estop_pressed:
            self._refuse('while the e-stop is pressed (/wmm/estop)', ERROR)
            return
        if node.board_fault:
            self._refuse(f'while the board reports a fault ({node.board_fault})', ERROR)
            return
        why = publisher_refusal(self._publishers(), self.expected, self.topic, 'command the motors')
        if why:
            self._refuse(why, ERROR)
            return
        if safe_stop:
            self._refuse('with safe_stop set by the controller', WARN, count=False)
            return
        timeout = node.p('command_timeout_s')
        age = None if stamp is None else self._stamp_age_s(stamp)
        if age is None or abs(age) > timeout:
            what = ('unstamped' if age is None else f'stamped {age:.3f} s ago' if age > 0
                    else f'stamped {-age:.3f} s ahead of this clock')
            self._refuse(f'stale command ({what}; command_timeout_s = {timeout:g} s)', ERROR)
            return
        limit = node.p(self.limit_param)
        vals = [float(v) for v in values]
        if len(vals) != self.n or not all(math.isfinite(v) for v in vals):
            self._refuse(f'non-finite or malformed command {values!r}', WARN)
            return
        if any(abs(v) > limit for v in vals):
            self._refuse(f'command {vals} exceeds {self.limit_param} = {limit}', WARN)
            return
        self.last_refusal, self.refusal_level = '', OK
        self.send(vals)

    def _refuse(self, why: str, level: int, count: bool = True) -> None:
        if count:
            self.refused += 1
        if why != self.last_refusal:
            # (rclpy: one call site, one severity)
            if level == ERROR:
                self.node.get_logger().error(f'refused {why}: zero sent instead')
            else:
                self.node.get_logger().warn(f'refused {why}: zero sent instead')
        self.last_refusal, self.refusal_level = why, level
        self.send([0.0] * self.n)

    def send(self, vals: List[float]) -> bool:
        with self._lock:
            self.seq = (self.seq + 1) & 0xFFFFFFFF
            self.recent_seqs.append(self.seq)
            ok = self._send(self.seq, vals)
            if ok:
                self.sent += 1
                self.last_sent = tuple(vals)
            return ok

    def zero(self) -> bool:
        return self.send([0.0] * self.n)

    def _check_timeout(self) -> None:
        node = self.node
        if not node.active or self.zeroed_for_timeout:
            return
        if self.last_cmd_wall is None or time.monotonic() - self.last_cmd_wall > node.p('command_timeout_s'):
            self.zeroed_for_timeout = True
            self.zero()

    def status(self):
        if self.estop_pressed:
            return ERROR, 'e-stop pressed (/wmm/estop): motors zero, commands refused'
        if self.last_refusal:
            return self.refusal_level, f'last command refused ({self.last_refusal}): motors zero'
        if self.zeroed_for_timeout:
            return WARN, 'no command within command_timeout_s: motors zero'
        return OK, 'streaming, forwarding commands'

    def values(self):
        age = 'n/a' if self.last_cmd_wall is None else f'{time.monotonic() - self.last_cmd_wall:.3f}'
        return [('commands_sent', str(self.sent)), ('commands_refused', str(self.refused)),
                ('last_command_age_s', age), ('last_command_sent', ' '.join(f'{v:.4f}' for v in self.last_sent)),
                ('expected_publisher', self.expected), ('estop_pressed', str(self.estop_pressed))]
