"""Lockstep trigger of the weld supervisor (ROS-free): step t_k once, on exactly the inputs of t_k.

In lockstep (doc/ARCHITECTURE.md, "Lockstep protocol") the sim publishes the sensor set stamped t_k and
waits for the answers stamped t_k (both controllers' commands and, with the weld cycle, the
supervisor's WeldCommand); the controllers answer t_k from the sensors of t_k and what the others sent
at t_{k-1} (their feedback, the supervisor's CycleCommand). The supervisor does the same: its step
t_k sees

- every **now** stream (the sensors and the weld board's state, stamped t_k by the sim) up to t_k, and
- every **prev** stream (the controllers' commands and the platform's measured motion) up to t_{k-1}:
  they are answers to t_{k-1} and their t_k copies may already be here, racing our own t_k step.

Messages arrive on separate topics in any order, so :class:`StepSync` queues each stream's messages
with their stamps and releases them to the caller's monitor only when the step they belong to runs:
the supervisor's outputs then depend on the stamps alone, never on arrival order (the determinism the
sim's lockstep tests compare sample for sample). A step waits until each now stream has its t_k sample
(or a later one: that one was lost) and each prev stream has reached t_{k-1}; an input missing for more
than ``give_up_s`` of wall time is given up on (a lost message must not stall the robot's graph), which
only a loss makes non-deterministic.
"""
from __future__ import annotations

from collections import deque
from typing import Callable, Deque, Dict, List, Optional, Sequence, Tuple


class StepSync:
    """Queue stamped inputs by stream; :meth:`next_step` says which stamp may be stepped, :meth:`take`
    hands out the inputs that step may see (in stamp order, streams in the order given)."""

    def __init__(self, now: Sequence[str], prev: Sequence[str], give_up_s: float):
        if not give_up_s > 0:
            raise ValueError(f'give_up_s must be > 0, got {give_up_s!r}')
        self.now, self.prev = tuple(now), tuple(prev)
        self.order = {s: i for i, s in enumerate(self.now + self.prev)}
        self.give_up_s = float(give_up_s)
        self.queues: Dict[str, Deque[Tuple[int, Callable[[], None]]]] = {s: deque() for s in self.order}
        self.newest: Dict[str, Optional[int]] = {s: None for s in self.order}
        self.last_step: Optional[int] = None
        self.gave_up = 0                       # steps taken with an input missing (lost or late)
        self._waiting: Optional[Tuple[int, float]] = None    # (stamp, wall time it became the next step)
        # the candidate stamp (the oldest now-stream stamp after the last step), kept up to date by add()
        # and recomputed once per take(): the supervisor asks next_step after each of its 8 inputs a
        # step, and rescanning every queue each time was ~30 us of a 100 Hz composed step
        self._is_now = {s: s in self.now for s in self.order}
        self._now_queues = tuple(self.queues[s] for s in self.now)
        self._cand: Optional[int] = None

    def add(self, stream: str, t: int, apply: Callable[[], None]) -> None:
        """A message of ``stream`` stamped ``t`` [ns]; ``apply()`` feeds it to the monitor. A stamp at or
        before the last step (a repeat of a set already stepped) is applied at the next step."""
        self.queues[stream].append((t, apply))
        n = self.newest[stream]
        if n is None or t > n:
            self.newest[stream] = t
        if self._is_now[stream] and (self.last_step is None or t > self.last_step) and (
                self._cand is None or t < self._cand):
            self._cand = t

    def _scan_candidate(self) -> Optional[int]:
        """The oldest now-stream stamp after the last step, from the queues (after a take or reset)."""
        last = self.last_step
        stamps = [t for q in self._now_queues for t, _ in q if last is None or t > last]
        return min(stamps) if stamps else None

    def _complete(self, t: int) -> bool:
        newest = self.newest
        for s in self.now:
            n = newest[s]
            if n is None or n < t:
                return False
        last = self.last_step
        if last is not None:
            for s in self.prev:
                n = newest[s]
                if n is None or n < last:
                    return False
        return True

    def next_step(self, wall: float) -> Optional[int]:
        """The stamp to step now, or None (nothing new yet, or an input of it may still be in flight)."""
        t = self._cand
        if t is None:
            self._waiting = None
            return None
        if self._complete(t):
            return t
        if self._waiting is None or self._waiting[0] != t:
            self._waiting = (t, wall)
            return None
        if wall - self._waiting[1] > self.give_up_s:
            self.gave_up += 1
            return t
        return None

    def take(self, t: int) -> List[Callable[[], None]]:
        """Mark ``t`` stepped; the inputs it sees: now streams stamped <= t, prev streams stamped < t."""
        out = []
        order, is_now = self.order, self._is_now
        for s, q in self.queues.items():
            if not q:
                continue
            k = order[s]
            if is_now[s]:
                while q and q[0][0] <= t:
                    stamp, fn = q.popleft()
                    out.append((stamp, k, fn))
            else:
                while q and q[0][0] < t:
                    stamp, fn = q.popleft()
                    out.append((stamp, k, fn))
        if len(out) > 1:
            out.sort(key=_by_stamp_then_stream)
        self.last_step = t
        self._waiting = None
        self._cand = self._scan_candidate()
        return [fn for _, _, fn in out]

    def reset(self) -> None:
        for q in self.queues.values():
            q.clear()
        self.newest = {s: None for s in self.order}
        self.last_step = None
        self._waiting = None
        self._cand = None


def _by_stamp_then_stream(item):
    return item[0], item[1]


class SampleBatch:
    """``trigger: sample`` in the supervisor's own process: the messages one drain of its wait set took
    from every input stream, applied in stamp order, each step (a touch-sensor sample) after every
    input stamped at or before it.

    Why: the drain takes each subscription's whole queue in turn (the touch sensor's first). Stepping
    each touch sample as it was taken made every step of a backlog see the other streams as they were
    before the drain: after a 0.2 s scheduling pause the last step's weld-board state was 0.2 s old
    though its newer samples sat in the same drain, and a --hil weld aborted "weld board lost in
    post_flow" (fresh-clone make test, 2026-12-19). Here a step sees what was stamped by then."""

    def __init__(self):
        self._items: List[Tuple[int, int, int, Callable[[], None], bool]] = []

    def add(self, t: int, apply: Callable[[], None], step: bool = False) -> None:
        """A message stamped ``t`` [ns]; ``apply()`` feeds it to the monitor; ``step``: step at ``t``
        after it (the touch sensor's sample)."""
        self._items.append((int(t), 1 if step else 0, len(self._items), apply, bool(step)))

    def __len__(self) -> int:
        return len(self._items)

    def drain(self) -> List[Tuple[int, Callable[[], None], bool]]:
        """(stamp, apply, step) in stamp order (a step after the other inputs of its stamp; arrival
        order otherwise); the batch is empty afterwards."""
        items, self._items = self._items, []
        items.sort(key=lambda x: (x[0], x[1], x[2]))
        return [(t, fn, step) for t, _, _, fn, step in items]


__all__ = ['SampleBatch', 'StepSync']
