"""The offline runner's per-step messages as CDR, straight from the plant's and the
controller's arrays.

Why: filling and serialising the eight rclpy messages of a 1 ms step (clock, motor and
joint states, effort, two poses, momentum, status) costs ~100 us; their layout never
changes, so each is a :class:`jem_msgs_py.cdr.FixedLayout`: the plant's messages are
one :class:`jem_msgs_py.cdr_batch.CdrBatch` encode, the controller's the node's own
encoder (:class:`jem_controller.answer_wire.AnswerEncoder`, so the offline bag holds
the messages the node publishes, at the same rates). The prototypes are made by the
constructors the plant node uses (joint names, frame ids), and the values are the arrays
those messages would carry, so the bytes are the ones ``serialize_message`` gives for
the nodes' messages, padding aside (``test/test_step_messages.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import Any

import numpy as np
from rosgraph_msgs.msg import Clock

from jem_controller.answer_wire import ANSWER_TOPICS, AnswerEncoder
from jem_msgs_py import topics
from jem_msgs_py.cdr import FixedLayout
from jem_msgs_py.cdr_batch import CdrBatch
from jem_msgs_py.convert import make_joint_state

Parts = Callable[[Any], tuple[np.ndarray, ...]]


def step_topics(namespace: str = topics.DEFAULT_NAMESPACE) -> frozenset[str]:
    """Every topic a step can write (``/clock``, the plant's states, the controller's answer)."""
    relative = (topics.MOTOR_STATES, topics.JOINT_STATES, *ANSWER_TOPICS)
    return frozenset({topics.CLOCK, *(topics.resolve(t, namespace) for t in relative)})


class _Group:
    """The recorded subset of one node's messages of a step, in publishing order.

    Each entry: topic, prototype, slots, the slots' values of a step (``parts``) and the
    names of the same values as columns of a closed-loop record (``columns``,
    :mod:`jem_bringup.runner.chunk_messages`).
    """

    def __init__(
        self,
        entries: list[tuple[str, Any, list[str], Parts, tuple[str, ...]]],
        recorded: Collection[str],
    ):
        chosen = [e for e in entries if e[0] in recorded]
        self.topics = [topic for topic, *_ in chosen]
        self._parts = [parts for _, _, _, parts, _ in chosen]
        self.columns = [columns for *_, columns in chosen]
        self.layouts = [FixedLayout(proto, slots) for _, proto, slots, _, _ in chosen]
        self._batch = CdrBatch(self.layouts)

    def encode(self, stamp_ns: int, source: Any) -> list[tuple[str, bytes]]:
        data = self._batch.encode(stamp_ns, [parts(source) for parts in self._parts])
        return list(zip(self.topics, data, strict=True))


class StepMessages:
    """CDR of the plant's and the controller's messages of each step, for ``recorded`` topics.

    Topic names are resolved in ``namespace`` (the nodes' default ``/jem``);
    ``pose_rate_hz`` is the controller's parameter (0: poses with every answer).
    """

    def __init__(
        self,
        recorded: Collection[str],
        namespace: str = topics.DEFAULT_NAMESPACE,
        pose_rate_hz: float = 0.0,
    ) -> None:
        def name(topic: str) -> str:
            return topics.resolve(topic, namespace)

        zeros12 = np.zeros(len(topics.JOINT_NAMES))
        state = make_joint_state(0, topics.JOINT_NAMES, zeros12, zeros12, zeros12)
        state_slots = ["header.stamp", "position", "velocity", "effort"]
        self._plant = _Group(
            [
                (topics.CLOCK, Clock(), ["clock"], lambda m: (), ()),
                (
                    name(topics.MOTOR_STATES),
                    state,
                    state_slots,
                    lambda m: (m.motor_position, m.motor_velocity, m.joint_effort),
                    ("q_motor", "v_motor", "effort"),
                ),
                (
                    name(topics.JOINT_STATES),
                    state,
                    state_slots,
                    lambda m: (m.output_position, m.output_velocity, m.joint_effort),
                    ("q", "v", "effort"),
                ),
            ],
            recorded,
        )
        self._controller = AnswerEncoder(pose_rate_hz, name=name, wanted=recorded)
        self.effort_topic = self._controller.effort_topic

    @property
    def plant_group(self) -> _Group:
        return self._plant

    @property
    def answers(self) -> AnswerEncoder:
        """The controller's encoder (its entries and its pose schedule, shared over the run)."""
        return self._controller

    def plant(self, stamp_ns: int, meas: Any) -> list[tuple[str, bytes]]:
        """``/clock``, motor and joint states of the measurement ``meas`` stamped ``stamp_ns``."""
        return self._plant.encode(stamp_ns, meas)

    def controller(self, stamp_ns: int, out: Any) -> list[tuple[str, bytes]]:
        """The controller's answer ``out`` to the state stamped ``stamp_ns``, as the node
        publishes it (:class:`jem_controller.answer_wire.AnswerEncoder`): no effort when
        the step diverged, the poses and the momentum at ``pose_rate_hz``."""
        return self._controller.encode(stamp_ns, out)
