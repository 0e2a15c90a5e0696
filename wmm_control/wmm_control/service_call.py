"""A call of an idempotent ROS 2 service that survives a lost response.

``client.service_is_ready()`` only means our request writer matched the server's request reader.
Discovery is pairwise, so the server's response writer may not yet have matched our response reader;
the server waits ~100 ms for it (rmw_fastrtps) and then drops the response, and a client that sent
once waits for nothing. An idempotent request (a get, a reset of a latch, a refused set) is sent
again every ``resend_s`` until one answer comes. Never for a request that must not run twice (a
lifecycle transition, a goal: see ``weld_client.GoalSend``). ROS-free: ``client`` is any object with
rclpy's ``call_async`` / ``remove_pending_request``, ``spin(dt)`` runs its node for ``dt`` seconds.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Optional, Tuple

RESEND_S = 2.0


def call_resending(client, request, timeout: float, spin: Callable[[float], None],
                   resend_s: float = RESEND_S) -> Tuple[Optional[Any], int]:
    """``(the first response or None after timeout seconds, how many requests were sent)``."""
    deadline = time.monotonic() + timeout
    futures, next_send = [], 0.0
    while True:
        for f in futures:
            if f.done():
                return f.result(), len(futures)
        now = time.monotonic()
        if now >= deadline:
            for f in futures:
                client.remove_pending_request(f)
            return None, len(futures)
        if now >= next_send:
            futures.append(client.call_async(request))
            next_send = now + resend_s
        spin(min(0.05, max(deadline - now, 0.0)))
