"""The controller's answer to a state as CDR bytes, and which answers carry the poses.

Why: the node publishes an answer every state at 1 kHz. Filling five rclpy messages and
letting ``publish`` convert them costs ~10 us each; the layouts never change, so each
output is a :class:`jem_msgs_py.cdr.FixedLayout` and ``Publisher.publish`` takes the
bytes (rclpy publishes ``bytes`` raw). The node and the offline runner both encode
through :class:`AnswerEncoder`, so they publish and record the same set of messages.

Rates (``docs/interfaces.md``, "Rates"): ``effort_command`` and ``status`` answer every
state; ``ee_pose``, ``ee_pose_desired`` and ``momentum`` only the states that
:class:`PoseSchedule` picks at ``pose_rate_hz`` of sim time, and always the divergent one.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import Any

import numpy as np

from jem_msgs_py import status, topics
from jem_msgs_py.cdr import FixedLayout, pack_stamp
from jem_msgs_py.convert import make_joint_state, make_pose_stamped, make_status
from jem_msgs_py.convert import make_vector3_stamped as make_vector3
from jem_msgs_py.transforms import RateSchedule

# Published with every answer / at pose_rate_hz (relative names, in publishing order).
ANSWER_TOPICS = (
    topics.EFFORT_COMMAND,
    topics.EE_POSE,
    topics.EE_POSE_DESIRED,
    topics.MOMENTUM,
    topics.STATUS,
)
POSE_TOPICS = frozenset({topics.EE_POSE, topics.EE_POSE_DESIRED, topics.MOMENTUM})


def status_values(out: Any) -> np.ndarray:
    """The status row as published: DIVERGED set on a divergent step (a copy then)."""
    values = np.asarray(out.status, dtype=np.float64)
    if out.diverged is not None:
        values = values.copy()
        values[status.DIVERGED] = 1.0
    return values


class PoseSchedule(RateSchedule):
    """Which answered states carry the poses and the momentum, at ``rate_hz`` of sim time.

    The first state given is due; then the first state at or after each multiple of the
    period since it (integer ns of the stamps, so a lockstep run and the offline runner
    pick the same states, and a controller that skips states still publishes at the
    rate). ``rate_hz`` 0: every state. The schedule of the bags' ``/tf`` too, so one rule
    picks the states of both.
    """


def _layouts() -> dict[str, tuple[FixedLayout, Callable[[Any], tuple[Any, ...]], tuple[str, ...]]]:
    """Per topic: the layout, the slots' values of a ControlOutput, and the names of the same
    values as ``jem_core.OUTPUT_LAYOUT`` fields (the fused runner's record columns)."""
    zero3, quat = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    pose = make_pose_stamped(0, topics.BASE_FRAME, zero3, quat)
    pose_slots = ["header.stamp", "pose.position", "pose.orientation"]
    return {
        topics.EFFORT_COMMAND: (
            FixedLayout(
                make_joint_state(0, topics.ACTIVE_JOINT_NAMES, effort=np.zeros(9)),
                ["header.stamp", "effort"],
            ),
            lambda o: (o.tau,),
            ("tau",),
        ),
        topics.EE_POSE: (
            FixedLayout(pose, pose_slots),
            lambda o: (o.ee_position, o.ee_quaternion_xyzw),
            ("ee_position", "ee_quaternion_xyzw"),
        ),
        topics.EE_POSE_DESIRED: (
            FixedLayout(pose, pose_slots),
            lambda o: (o.ee_position_desired, o.ee_quaternion_desired_xyzw),
            ("ee_position_desired", "ee_quaternion_desired_xyzw"),
        ),
        topics.MOMENTUM: (
            FixedLayout(make_vector3(0, topics.BASE_FRAME, zero3), ["header.stamp", "vector"]),
            lambda o: (o.momentum,),
            ("momentum",),
        ),
        topics.STATUS: (
            FixedLayout(make_status(np.zeros(status.SIZE)), ["data"]),
            lambda o: (status_values(o),),
            ("status",),
        ),
    }


class AnswerEncoder:
    """CDR bytes of the answer to each state, topic by topic, in publishing order.

    ``name`` maps a relative topic name to the name returned (the node keeps the relative
    ones, the offline runner resolves them); ``wanted`` (names as returned) limits the
    output to those topics (the offline runner's recorded set; None: all). Stateful: the
    poses follow one :class:`PoseSchedule` over the calls. The bytes are rclpy's for the
    same messages, padding aside (``test/test_step_messages.py``).
    """

    def __init__(
        self,
        pose_rate_hz: float,
        name: Callable[[str], str] = str,
        wanted: Collection[str] | None = None,
    ) -> None:
        layouts = _layouts()
        self.effort_topic = name(topics.EFFORT_COMMAND)
        self.schedule = PoseSchedule(pose_rate_hz)
        # (topic, is a pose topic, layout, values of a ControlOutput, record column names)
        self.entries = [
            (name(t), t in POSE_TOPICS, *layouts[t])
            for t in ANSWER_TOPICS
            if wanted is None or name(t) in wanted
        ]

    def encode(self, stamp_ns: int, out: Any) -> list[tuple[str, bytes]]:
        """The answer ``out`` to the state stamped ``stamp_ns``: no effort when the step
        diverged (a divergent torque is never commanded), the poses when due or diverged."""
        diverged = out.diverged is not None
        poses = self.schedule.due(stamp_ns) or diverged
        stamp = pack_stamp(stamp_ns)
        return [
            (topic, layout.pack(stamp, parts(out)))
            for topic, is_pose, layout, parts, _ in self.entries
            if (poses or not is_pose) and not (diverged and topic == self.effort_topic)
        ]
