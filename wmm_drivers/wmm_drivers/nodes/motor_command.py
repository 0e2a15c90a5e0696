"""Command forwarding shared by base_driver and arm_driver: validation, staleness, zero on faults.

A ROS command is checked (finite, within ``max_*``) and sent once; a bad one sends zero instead and
is counted. No command for ``command_timeout_s`` -> one explicit zero (the board's own watchdog
would zero the outputs a little later anyway). Deactivate, port loss and reconnect send zero.
"""
from __future__ import annotations

import math
import threading
import time
from typing import List, Optional, Sequence, Tuple

from wmm_drivers.nodes.driver_base import OK, WARN


class MotorCommandForwarder:
    def __init__(self, node, send, n: int, limit_param: str):
        self.node, self._send, self.n, self.limit_param = node, send, n, limit_param
        self.seq = 0
        self.sent = 0
        self.refused = 0
        self.last_refusal = ''
        self.last_cmd_wall: Optional[float] = None
        self.zeroed_for_timeout = True
        self.last_sent: Tuple[float, ...] = (0.0,) * n
        self._lock = threading.Lock()
        node._declare('command_timeout_s', 0.1, 'no command for this long -> zero sent to the motors [s]',
                      (0.005, 10.0))
        self.timer = node.create_timer(0.02, self._check_timeout)

    def forward(self, values: Sequence[float]) -> None:
        """Called from the ROS subscription with the commanded values."""
        node = self.node
        self.last_cmd_wall = time.monotonic()
        self.zeroed_for_timeout = False
        if not node.active:
            return
        limit = node.p(self.limit_param)
        vals = [float(v) for v in values]
        if len(vals) != self.n or not all(math.isfinite(v) for v in vals):
            self._refuse(f'non-finite or malformed command {values!r}')
            return
        if any(abs(v) > limit for v in vals):
            self._refuse(f'command {vals} exceeds {self.limit_param} = {limit}')
            return
        self.last_refusal = ''
        self.send(vals)

    def _refuse(self, why: str) -> None:
        self.refused += 1
        if why != self.last_refusal:
            self.node.get_logger().error(f'refused {why}: zero sent instead')
        self.last_refusal = why
        self.send([0.0] * self.n)

    def send(self, vals: List[float]) -> bool:
        with self._lock:
            self.seq = (self.seq + 1) & 0xFFFFFFFF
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
        if self.last_refusal:
            return WARN, f'last command refused ({self.last_refusal}): motors zero'
        if self.zeroed_for_timeout:
            return WARN, 'no command within command_timeout_s: motors zero'
        return OK, 'streaming, forwarding commands'

    def values(self):
        age = 'n/a' if self.last_cmd_wall is None else f'{time.monotonic() - self.last_cmd_wall:.3f}'
        return [('commands_sent', str(self.sent)), ('commands_refused', str(self.refused)),
                ('last_command_age_s', age), ('last_command_sent', ' '.join(f'{v:.4f}' for v in self.last_sent))]
