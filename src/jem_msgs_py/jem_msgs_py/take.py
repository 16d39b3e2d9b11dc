"""Taking every sample queued on a subscription, without an executor.

rclpy's executor takes one sample per wake-up and rebuilds its wait set each time
(~100 us). A node that polls instead (the realtime plant, the recorder) or must see
its whole backlog at once (the controller answering only the newest state) takes
the queue here, the same ``take_message`` call the executor makes.
"""

from __future__ import annotations

import contextlib
from typing import Any


def take_pending(sub: Any, limit: int | None = None) -> list[tuple[Any, dict[str, Any]]]:
    """Every sample waiting on the rclpy subscription ``sub`` (at most ``limit``), oldest
    first, as ``(message, info)``: the message as the subscription was created for
    (``bytes`` when raw), ``info`` rmw's message info (``received_timestamp``, ...)."""
    samples: list[tuple[Any, dict[str, Any]]] = []
    with sub.handle:
        while limit is None or len(samples) < limit:
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                break
            samples.append(taken)
    return samples


class SubscriptionWaiter:
    """Block until a sample is waiting on one of ``subs``, or a timeout passes.

    Why not an executor: rclpy's builds a new wait set (and re-enters every entity) on
    each wake-up, ~190 us here; this one is made once and refilled with the same few
    handles (a few us), and the thread sleeps in rmw until DDS signals a sample, so an
    idle loop costs nothing and a sample wakes it within ~100 us of its arrival
    (``docs/performance.md``, "Third round"). No SIGINT guard condition: with one
    registered, a controller on SCHED_FIFO crashed (SIGSEGV) once at Ctrl-C, likely as
    rclpy's signal thread triggered it while the woken loop destroyed it; each wait is
    capped at ``MAX_WAIT_S`` instead, so the caller sees a stop request
    (:mod:`jem_msgs_py.stop`) or a shut-down context within that.
    """

    MAX_WAIT_S = 0.1

    def __init__(self, context: Any, subs: list[Any]) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        self._context = context
        self._subs = list(subs)
        self._wait_set = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, context.handle)

    def wait(self, timeout_s: float) -> None:
        """Return when a subscription has a sample (or may have one), or after ``timeout_s``
        (at most ``MAX_WAIT_S``)."""
        ws = self._wait_set
        timeout_ns = int(min(max(timeout_s, 0.0), self.MAX_WAIT_S) * 1e9)
        with contextlib.ExitStack() as stack:
            stack.enter_context(self._context.handle)  # not shut down under the wait
            for sub in self._subs:
                stack.enter_context(sub.handle)
            ws.clear_entities()
            for sub in self._subs:
                ws.add_subscription(sub.handle)
            ws.wait(timeout_ns)

    def destroy(self) -> None:
        """Release the wait set now (before the node's subscriptions are destroyed)."""
        self._wait_set.destroy_when_not_in_use()
