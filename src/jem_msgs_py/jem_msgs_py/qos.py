"""QoS profiles of the wire contract, shared by every node and by the bag tools.

State and command streams are reliable: in lockstep nothing may be dropped, and
in realtime the 1 kHz stream on one host costs little extra for reliability,
while a best-effort recorder would lose samples. ``mode`` is latched
(transient local) so a late subscriber learns the active law.
"""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

STREAM_DEPTH = 1000  # messages; 1 s of a 1 kHz stream, so a busy recorder loses nothing


def stream_qos(reliable: bool = True, depth: int = STREAM_DEPTH) -> QoSProfile:
    """Profile of the 1 kHz state, command and controller output streams."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


STATE_QOS = stream_qos()
COMMAND_QOS = stream_qos()
CONTROLLER_OUTPUT_QOS = stream_qos()
CLOCK_QOS = stream_qos()
MODE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# /tf as tf2_ros's TransformBroadcaster offers it; /tf_static and /robot_description
# latched (tf2_ros's StaticTransformBroadcaster, robot_state_publisher), so a late
# subscriber (Foxglove, ros2 bag play's listeners) gets the arm.
TF_QOS = stream_qos(depth=100)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
