"""Taking every sample queued on a subscription, without an executor.

rclpy's executor takes one sample per wake-up and rebuilds its wait set each time
(~100 us). A node that polls instead (the realtime plant, the recorder) or must see
its whole backlog at once (the controller answering only the newest state) takes
the queue here, the same ``take_message`` call the executor makes.
"""

from __future__ import annotations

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
