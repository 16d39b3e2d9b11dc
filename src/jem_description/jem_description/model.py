"""The JEM-RMS/SFA kinematic and inertial model: loading and checking the URDF.

The arm is a fixed-base serial chain of 12 revolute joints (paper section 4.1,
Figures 2 and 3): JEM-RMS joints ``j1``..``j6`` carry the Small Fine Arm joints
``j7``..``j12``. Joints 1-3 (shoulder yaw, shoulder pitch, elbow pitch of the
main arm) are the passive flexible "macro" joints; joints 4-12 form the
nine-DOF actuated "mini" arm. The end effector is the frame ``tool``.

Every number of the model lives in the URDF: by default the identified geometry
(``urdf/jem_rms_sfa_identified.urdf``), else the public estimate ``urdf/jem_rms_sfa.urdf``
or any file a ``urdf_path`` names (:mod:`.files`); ``docs/model.md`` gives the basis of
each number. The code below hard-codes no link
data, so a change of the joint-axis assignment or of the link split is a URDF
edit only.
"""

from __future__ import annotations

import os
import pathlib
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from jem_description.files import default_urdf_path as default_urdf_path  # re-exported
from jem_description.files import estimate_urdf_path as estimate_urdf_path  # re-exported
from jem_description.files import resolve_urdf_path

JOINT_NAMES: tuple[str, ...] = tuple(f"j{i}" for i in range(1, 13))
PASSIVE = slice(0, 3)  # joints 1-3: macro arm, passive, flexible
ACTIVE = slice(3, 12)  # joints 4-12: mini arm, actuated
N_JOINTS = 12
N_PASSIVE = 3
TOOL_FRAME = "tool"

# The paper's initial configuration (section 5.1): q_M = [-10, 40, -110] deg,
# q_m = [20, 0, 0, 0, 50, -50, 0, 0, 45] deg.
Q0_DEG: tuple[float, ...] = (-10.0, 40.0, -110.0, 20.0, 0.0, 0.0, 0.0, 50.0, -50.0, 0.0, 0.0, 45.0)
Q0: np.ndarray = np.deg2rad(np.array(Q0_DEG))  # [rad], (12,)
Q0.setflags(write=False)

# Joint types a 1-DOF revolute URDF joint may become in Pinocchio (axis-aligned
# or not). "continuous" joints become RUBX.. (nq = 2) and are refused.
_REVOLUTE_SHORTNAMES = frozenset(
    {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
)


class ModelError(ValueError):
    """The model file is unusable; the message (one line) names the problem."""


def _one_line(text: str) -> str:
    """First meaningful line of a (possibly multi-line) parser message."""
    lines = [s.strip() for s in str(text).splitlines() if s.strip()]
    return lines[0] if lines else "unknown error"


def load_model(urdf_path: str | os.PathLike | None = None) -> pin.Model:
    """Load and check the arm model; gravity is set to zero (orbit).

    Checks: the file exists and parses; the model has exactly the 12 revolute
    joints ``j1``..``j12``, in chain order (each joint's parent is the previous
    one, ``j1`` on the base); it has a frame ``tool`` attached after ``j12``;
    every link carrying a joint has positive mass. ``urdf_path``: a file, a
    ``package://PACKAGE/RELATIVE`` URI, or None or empty for the default model
    (:func:`default_urdf_path`, the identified geometry).

    Raises:
        ModelError: with a one-line message naming the file and the problem.
    """
    try:
        path = resolve_urdf_path(urdf_path)
    except ValueError as exc:
        raise ModelError(str(exc)) from None
    if not path.is_file():
        raise ModelError(f"model file {path}: no such file")
    try:
        # XML checked here first: urdfdom writes a malformed file's parse errors to
        # stderr itself, which would break the one-line error of a bad model.
        ElementTree.parse(path)
    except (ElementTree.ParseError, OSError) as exc:
        raise ModelError(f"model file {path}: does not parse as XML ({_one_line(exc)})") from None
    try:
        model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # Pinocchio raises ValueError or RuntimeError
        raise ModelError(f"model file {path}: does not parse as URDF ({_one_line(exc)})") from None
    _check(model, path)
    model.gravity.setZero()
    return model


def _check(model: pin.Model, path: pathlib.Path) -> None:
    """Structural checks of :func:`load_model` (see there)."""
    names = list(model.names)[1:]  # names[0] is "universe"
    for name in JOINT_NAMES:
        if name not in names:
            raise ModelError(f"model file {path}: joint {name!r} is missing")
    extra = [n for n in names if n not in JOINT_NAMES]
    if extra:
        raise ModelError(f"model file {path}: unexpected moving joint(s) {', '.join(extra)}")
    for k, name in enumerate(JOINT_NAMES, start=1):
        jid = model.getJointId(name)
        if jid != k or model.parents[jid] != k - 1:
            raise ModelError(f"model file {path}: joint {name!r} is out of chain order j1..j12")
        if model.joints[jid].shortname() not in _REVOLUTE_SHORTNAMES:
            raise ModelError(f"model file {path}: joint {name!r} is not a revolute joint")
        if not model.inertias[jid].mass > 0.0:
            raise ModelError(f"model file {path}: the link after joint {name!r} has no mass")
    if model.nq != N_JOINTS or model.nv != N_JOINTS:
        raise ModelError(f"model file {path}: expected nq = nv = 12, got {model.nq}, {model.nv}")
    if not model.existFrame(TOOL_FRAME):
        raise ModelError(f"model file {path}: frame {TOOL_FRAME!r} is missing")
    if model.frames[model.getFrameId(TOOL_FRAME)].parentJoint != N_JOINTS:
        raise ModelError(f"model file {path}: frame {TOOL_FRAME!r} is not attached after j12")


def lock_mini_arm(model: pin.Model, q: np.ndarray) -> pin.Model:
    """Reduced model of joints 1-3 with joints 4-12 locked at ``q[3:]``.

    This is the macro arm carrying the rigid mini arm: its joint-space inertia
    is the block H_M of M(q) (paper eq. 17) at the locked configuration.
    Gravity is zero as in the full model.
    """
    locked = [model.getJointId(name) for name in JOINT_NAMES[ACTIVE]]
    reduced = pin.buildReducedModel(model, locked, np.asarray(q, dtype=float))
    reduced.gravity.setZero()
    return reduced


def total_mass(model: pin.Model) -> float:
    """Sum of the link masses [kg]."""
    return float(sum(inertia.mass for inertia in model.inertias))
