"""Wait on a fixed set of subscriptions and run their callbacks here, without an executor.

Why: rclpy's executor rebuilds its wait set over every entity of the node (timers, the parameter
services, subscriptions) for each callback it dispatches. On a hot path with a few known
subscriptions (the sim's lockstep step, the DDS floor benchmark) that rebuild was most of the wall
time; a wait set over just those subscriptions, reused, is not. Timers and services still need the
executor: spin it between waits.
"""
from __future__ import annotations

import os
from typing import Iterable, Optional, Sequence

#: WMM_SPIN_LOOP=executor: the processes that drain their inputs through DirectWait (weld_supervisor,
#: recorder) spin their rclpy executor instead, as before 2026-12-18: bench_hil's baseline in the same run
BASELINE_ENV = 'WMM_SPIN_LOOP'


def executor_baseline() -> bool:
    return os.environ.get(BASELINE_ENV, '') == 'executor'


class DirectWait:
    """``wait(timeout_s)``: block until a message is queued on one of ``subscriptions`` (or timeout),
    then take every queued message and call its subscription's callback with it; how many."""

    def __init__(self, node, subscriptions: Sequence):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        self._subs = list(subscriptions)
        self._ws = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, node.context.handle)

    def wait_ready(self, timeout_s: float) -> None:
        """Block until a message is queued on one of the subscriptions (or timeout); take nothing
        (for a caller that takes them its own way, e.g. serialized)."""
        ws = self._ws
        ws.clear_entities()
        for s in self._subs:
            ws.add_subscription(s.handle)
        ws.wait(int(timeout_s * 1e9))

    def wait(self, timeout_s: float) -> int:
        self.wait_ready(timeout_s)
        return self.take_all()

    def take_all(self, subscriptions: Optional[Iterable] = None) -> int:
        """Take every queued message and call its subscription's callback with it, without waiting; how
        many. For a caller that only needs what is already there: an rcl wait with a zero timeout on an
        empty wait set costs ~60 us here (Fast DDS, measured), a take on an empty subscription ~1.5 us.
        ``subscriptions``: only those (of this wait's), default all."""
        n = 0
        for s in (self._subs if subscriptions is None else subscriptions):
            for msg in take_queued(s):
                n += 1
                s.callback(msg)
        return n


def take_queued(sub, raw: bool = False):
    """The messages queued on subscription ``sub`` now, taken one at a time without a wait (the handle is
    not held while the caller handles one); ``raw``: CDR bytes, not deserialised."""
    while True:
        with sub.handle:
            taken = sub.handle.take_message(sub.msg_type, raw)
        if taken is None:
            return
        yield taken[0]


def call_ready_timers(nodes: Iterable) -> int:
    """Call every ready timer of ``nodes`` here (what an executor turn would do for them, without
    rebuilding a wait set over every entity); how many."""
    n = 0
    for node in nodes:
        for tmr in list(node.timers):
            try:
                with tmr.handle:
                    if not tmr.handle.is_timer_ready():
                        continue
                    tmr.handle.call_timer()
            except Exception:  # noqa: BLE001 - destroyed (InvalidHandle) or cancelled meanwhile
                continue
            tmr.callback()
            n += 1
    return n
