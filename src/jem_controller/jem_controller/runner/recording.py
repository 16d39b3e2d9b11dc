"""Topics of a scenario bag: fully qualified name -> (type, offered QoS), as the nodes publish them.

The offline runner declares these in its bag so that it matches what the
recorder writes in a ROS-graph run (types, and the publishers' QoS so that
``ros2 bag play`` offers the same profiles).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from jem_msgs_py import qos, topics

TOPIC_TYPES: dict[str, tuple[str, Any]] = {
    topics.CLOCK: ("rosgraph_msgs/msg/Clock", qos.CLOCK_QOS),
    topics.resolve(topics.JOINT_STATES): ("sensor_msgs/msg/JointState", qos.STATE_QOS),
    topics.resolve(topics.MOTOR_STATES): ("sensor_msgs/msg/JointState", qos.STATE_QOS),
    topics.resolve(topics.EFFORT_COMMAND): ("sensor_msgs/msg/JointState", qos.COMMAND_QOS),
    topics.resolve(topics.EE_POSE): ("geometry_msgs/msg/PoseStamped", qos.CONTROLLER_OUTPUT_QOS),
    topics.resolve(topics.EE_POSE_DESIRED): (
        "geometry_msgs/msg/PoseStamped",
        qos.CONTROLLER_OUTPUT_QOS,
    ),
    topics.resolve(topics.MOMENTUM): (
        "geometry_msgs/msg/Vector3Stamped",
        qos.CONTROLLER_OUTPUT_QOS,
    ),
    topics.resolve(topics.STATUS): ("std_msgs/msg/Float64MultiArray", qos.CONTROLLER_OUTPUT_QOS),
    topics.resolve(topics.MODE): ("std_msgs/msg/String", qos.MODE_QOS),
    topics.DIAGNOSTICS: ("diagnostic_msgs/msg/DiagnosticArray", qos.DIAGNOSTICS_QOS),
}

ALL_TOPICS: tuple[str, ...] = tuple(TOPIC_TYPES)


def declare_topics(writer: Any, names: Iterable[str]) -> None:
    """``add_topic`` every name of ``names`` known here (in the table's order)."""
    wanted = set(names)
    for name, (msg_type, profile) in TOPIC_TYPES.items():
        if name in wanted:
            writer.add_topic(name, msg_type, profile)
