"""SIGINT/SIGTERM as KeyboardInterrupt, but never inside rclpy's ``spin_once`` (ROS-free).

Why: a Python signal handler runs between any two bytecodes of the main thread. One that raises
KeyboardInterrupt inside ``Executor.spin_once``, after the executor made a callback's ``Task``
(``Executor._make_handler``) and before it ran it, leaves that task's coroutine never awaited; Python
then warns about it at exit ("coroutine 'Executor._make_handler.<locals>.handler' was never
awaited"), and that warning was the last line a SIGTERM'd ``replay_check`` printed (fresh-clone make
test, test_clean_exits). With :class:`DeferredInterrupt` a signal that arrives inside
``with interrupts.deferred():`` is recorded and raised when the block ends, so the executor's turn
finishes first (its spin has a short timeout: the interrupt waits for at most that).
"""
from __future__ import annotations

import signal
from contextlib import contextmanager
from typing import Iterator, List

__all__ = ['DeferredInterrupt', 'StopRequest']


class DeferredInterrupt:
    """``handler``: the signal handler to install (``signal.signal(SIGTERM, d.handler)``);
    ``signalled``: the signals received, in order."""

    def __init__(self) -> None:
        self.signalled: List[int] = []
        self._depth = 0
        self._pending = False

    def handler(self, signum, frame) -> None:
        self.signalled.append(signum)
        if self._depth:
            self._pending = True       # inside spin_once: raised when the block ends
            return
        raise KeyboardInterrupt

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """A block that a signal does not interrupt; a signal received in it is raised at its end (an
        exception of the block itself goes first: the signal stays in ``signalled``)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if self._pending and not self._depth:
            self._pending = False
            raise KeyboardInterrupt


class StopRequest:
    """SIGINT and SIGTERM (Ctrl-C, ``ros2 launch``'s forward of it, a systemd stop) as a request to
    stop that the executable's loop reads between two turns (:attr:`requested`), never an exception.

    Why: rclpy's own handler shuts the context down the moment the signal comes, under a callback that
    is running (a timer that publishes then fails: "publisher's context is invalid", logged FATAL by
    the executor), and Python's raises KeyboardInterrupt between any two bytecodes, also inside a
    callback the C++ EventsExecutor called (it cannot propagate there: std::terminate, exit -6) or in
    the teardown after a first signal (a terminal's Ctrl-C and the launch's forward of it come twice:
    "process has died [exit code -2]"). Recorded here, the loop ends, the nodes are destroyed and the
    context shut down in that order, once, whatever the number of signals."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signalled: List[int] = []
        self._old = {}

    @property
    def requested(self) -> bool:
        return bool(self.signalled)

    def handler(self, signum, frame) -> None:
        self.signalled.append(signum)

    def install(self) -> 'StopRequest':
        for s in self.SIGNALS:
            old = signal.signal(s, self.handler)
            self._old.setdefault(s, old)
        return self

    def restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()

