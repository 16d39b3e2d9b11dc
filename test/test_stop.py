"""jem_msgs_py.stop: the first signal asks the loops to stop, a second one forces it."""

from __future__ import annotations

import os
import signal
import time

import pytest

from jem_msgs_py import stop


class _Context:
    def __init__(self, up: bool) -> None:
        self.up = up

    def ok(self) -> bool:
        return self.up


def _signal_self(sig: int) -> None:
    os.kill(os.getpid(), sig)
    time.sleep(0.01)  # the handler runs in the main thread at the next bytecode


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_first_signal_only_asks_and_a_second_forces(sig: int) -> None:
    stop.install()
    assert stop.running(_Context(True)) and not stop.requested()
    _signal_self(sig)
    assert stop.requested() and not stop.running(_Context(True))
    with pytest.raises(KeyboardInterrupt):
        _signal_self(sig)


def test_a_node_that_must_finish_is_never_forced() -> None:
    stop.install()
    stop.finish_on_every_signal()
    for _ in range(3):
        _signal_self(signal.SIGINT)
    assert stop.requested()
    stop.install()  # the next node's main starts afresh
    assert not stop.requested()


def test_a_shut_down_context_is_a_stop_too() -> None:
    stop.install()
    assert not stop.running(_Context(False))
    from rclpy.executors import ExternalShutdownException

    with pytest.raises(ExternalShutdownException):
        stop.raise_if_stopped(_Context(False))
    stop.raise_if_stopped(_Context(True))  # up and not asked: nothing
