"""The offline runner's per-step messages as CDR, straight from the plant's and the
controller's arrays.

Why: filling and serialising the eight rclpy messages of a 1 ms step (clock, motor and
joint states, effort, two poses, momentum, status) costs ~100 us; their layout never
changes, so each is a :class:`jem_msgs_py.cdr.FixedLayout` and a step is one
:class:`jem_msgs_py.cdr_batch.CdrBatch` encode per node (~4 us). The prototypes are made
by the constructors the plant node and ``OutputMessages`` use (joint names, frame ids,
the status layout), and the values are the arrays those messages would carry, so the
bytes are the ones ``serialize_message`` gives for the node's messages, padding aside
(``test/test_step_messages.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import Any

import numpy as np
from rosgraph_msgs.msg import Clock

from jem_msgs_py import status, topics
from jem_msgs_py.cdr import FixedLayout
from jem_msgs_py.cdr_batch import CdrBatch
from jem_msgs_py.convert import make_joint_state, make_pose_stamped, make_status
from jem_msgs_py.convert import make_vector3_stamped as make_vector3

Parts = Callable[[Any], tuple[np.ndarray, ...]]


def _status_values(out: Any) -> np.ndarray:
    """The status row as ``OutputMessages`` publishes it (DIVERGED set on a divergent step)."""
    values = np.asarray(out.status, dtype=np.float64)
    if out.diverged is not None:
        values = values.copy()
        values[status.DIVERGED] = 1.0
    return values


class _Group:
    """The recorded subset of one node's messages of a step, in publishing order.

    Each entry: topic, prototype, slots, the slots' values of a step (``parts``) and the
    names of the same values as columns of a closed-loop record (``columns``,
    :mod:`jem_controller.runner.chunk_messages`).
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

    Topic names are resolved in ``namespace`` (the nodes' default ``/jem``).
    """

    def __init__(self, recorded: Collection[str], namespace: str = topics.DEFAULT_NAMESPACE):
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
        zero3, quat = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
        pose = make_pose_stamped(0, topics.BASE_FRAME, zero3, quat)
        self.effort_topic = name(topics.EFFORT_COMMAND)
        self._controller = _Group(
            [
                (
                    self.effort_topic,
                    make_joint_state(0, topics.ACTIVE_JOINT_NAMES, effort=np.zeros(9)),
                    ["header.stamp", "effort"],
                    lambda o: (o.tau,),
                    ("tau",),
                ),
                (
                    name(topics.EE_POSE),
                    pose,
                    ["header.stamp", "pose.position", "pose.orientation"],
                    lambda o: (o.ee_position, o.ee_quaternion_xyzw),
                    ("ee_position", "ee_quaternion_xyzw"),
                ),
                (
                    name(topics.EE_POSE_DESIRED),
                    pose,
                    ["header.stamp", "pose.position", "pose.orientation"],
                    lambda o: (o.ee_position_desired, o.ee_quaternion_desired_xyzw),
                    ("ee_position_desired", "ee_quaternion_desired_xyzw"),
                ),
                (
                    name(topics.MOMENTUM),
                    make_vector3(0, topics.BASE_FRAME, zero3),
                    ["header.stamp", "vector"],
                    lambda o: (o.momentum,),
                    ("momentum",),
                ),
                (
                    name(topics.STATUS),
                    make_status(np.zeros(status.SIZE)),
                    ["data"],
                    lambda o: (_status_values(o),),
                    ("status",),
                ),
            ],
            recorded,
        )

    @property
    def plant_group(self) -> _Group:
        return self._plant

    @property
    def controller_group(self) -> _Group:
        return self._controller

    def plant(self, stamp_ns: int, meas: Any) -> list[tuple[str, bytes]]:
        """``/clock``, motor and joint states of the measurement ``meas`` stamped ``stamp_ns``."""
        return self._plant.encode(stamp_ns, meas)

    def controller(self, stamp_ns: int, out: Any) -> list[tuple[str, bytes]]:
        """The controller's answer ``out`` to the state stamped ``stamp_ns``, as
        ``OutputMessages``: no effort when the step diverged."""
        msgs = self._controller.encode(stamp_ns, out)
        if out.diverged is not None:
            msgs = [(topic, data) for topic, data in msgs if topic != self.effort_topic]
        return msgs
