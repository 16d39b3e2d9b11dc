"""Topic names of the wire contract (DESIGN.md section 4).

Names without a leading slash resolve in the node's namespace, which defaults to
``/jem`` and can be changed with ``--ros-args -r __ns:=/other``; ``/clock`` and
``/diagnostics`` are global by ROS convention. Every name is remappable.
"""

from __future__ import annotations

DEFAULT_NAMESPACE = "/jem"

JOINT_STATES = "joint_states"  # sensor_msgs/JointState, output-side encoders j1..j12
MOTOR_STATES = "motor_states"  # sensor_msgs/JointState, motor-side resolvers j1..j12
EFFORT_COMMAND = "effort_command"  # sensor_msgs/JointState, effort of j4..j12 [N m]
EE_POSE = "controller/ee_pose"  # geometry_msgs/PoseStamped, measured, inertial frame
EE_POSE_DESIRED = "controller/ee_pose_desired"  # geometry_msgs/PoseStamped, on the path
MOMENTUM = "controller/momentum"  # geometry_msgs/Vector3Stamped, mini-arm linear momentum
STATUS = "controller/status"  # std_msgs/Float64MultiArray, layout in jem_msgs_py.status
MODE = "controller/mode"  # std_msgs/String, active law, on change
CLOCK = "/clock"  # rosgraph_msgs/Clock, sim time (lockstep)
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray
# Written into the bags (and served by jem_view) from the joint states: the arm to look at.
TF = "/tf"  # tf2_msgs/TFMessage, jem_base -> link1 -> ... -> link12 (jem_msgs_py.transforms)
TF_STATIC = "/tf_static"  # tf2_msgs/TFMessage, the URDF's fixed joints (link12 -> tool)
ROBOT_DESCRIPTION = "/robot_description"  # std_msgs/String, the URDF, latched

# Node names: also the top-level keys of the params YAML files.
PLANT_NODE = "jem_plant"
CONTROLLER_NODE = "jem_controller"
RECORDER_NODE = "jem_recorder"
REPLAY_NODE = "jem_replay"
HIL_BRIDGE_NODE = "jem_hil_bridge"
HIL_TARGET_NODE = "jem_hil_target"
VIEW_NODE = "jem_view"
NODE_NAMES = (
    PLANT_NODE,
    CONTROLLER_NODE,
    RECORDER_NODE,
    REPLAY_NODE,
    HIL_BRIDGE_NODE,
    HIL_TARGET_NODE,
    VIEW_NODE,
)

# Frame ids stamped on the messages.
BASE_FRAME = "jem_base"  # inertial frame, fixed to the JEM mounting surface; the URDF's root
TOOL_FRAME = "tool"  # the end effector: the frame of controller/ee_pose

JOINT_NAMES: tuple[str, ...] = tuple(f"j{i}" for i in range(1, 13))
PASSIVE_JOINT_NAMES: tuple[str, ...] = JOINT_NAMES[:3]
ACTIVE_JOINT_NAMES: tuple[str, ...] = JOINT_NAMES[3:]


def resolve(name: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Fully qualified name of ``name`` in ``namespace`` (as rcl resolves it)."""
    if name.startswith("/"):
        return name
    return namespace.rstrip("/") + "/" + name
