"""Ctrl-C and SIGTERM as a request to stop that every node loop polls.

rclpy's own handlers shut the ROS context down the moment the signal arrives. Whatever
the node logs after that (its summary, its last diagnostics) then fails to reach
``/rosout`` and rcl prints ``Failed to publish log message to rosout: publisher's context
is invalid`` for each line; a raise from the handler instead would land wherever Python
happens to be (inside rclpy's message conversion it becomes an unrelated
``RuntimeError``). So :func:`jem_msgs_py.params.node_main` starts rclpy without its
handlers and installs these: the first signal only sets a flag; the loops see it
through :func:`running` within one wait (at most 0.1 s), the node finishes with its
context alive, and the context is shut down after the node is destroyed. A second
signal raises ``KeyboardInterrupt``, for a loop that does not come back.
"""

from __future__ import annotations

import signal
import threading
from typing import Any

_requested = threading.Event()
_signals = 0
_force_on_second = True
SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _on_signal(signum: int, _frame: Any) -> None:
    global _signals
    _signals += 1
    _requested.set()
    if _signals > 1 and _force_on_second:
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name} received twice")


def install() -> None:
    """Take SIGINT and SIGTERM for this process (main thread only); clears the flag."""
    global _signals, _force_on_second
    _signals = 0
    _force_on_second = True
    _requested.clear()
    for sig in SIGNALS:
        signal.signal(sig, _on_signal)


def finish_on_every_signal() -> None:
    """Never force: a second signal is only one more request. For a node whose end
    must not be cut short (the recorder closing its bag); SIGKILL still ends it."""
    global _force_on_second
    _force_on_second = False


def request() -> None:
    """Ask the loops to stop, as a signal does."""
    _requested.set()


def requested() -> bool:
    """A stop was asked (by a signal or :func:`request`)."""
    return _requested.is_set()


def running(context: Any = None) -> bool:
    """No stop asked and the ROS ``context`` (default: rclpy's global one) is still up."""
    if _requested.is_set():
        return False
    if context is None:
        import rclpy

        return rclpy.ok()
    return bool(context.ok())


def raise_if_stopped(context: Any = None) -> None:
    """``ExternalShutdownException`` (what rclpy's executors raise at a shutdown) when a
    stop was asked: for loops that wait in ``executor.spin_once``."""
    if not running(context):
        from rclpy.executors import ExternalShutdownException

        raise ExternalShutdownException
