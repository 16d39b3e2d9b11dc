"""Compiled core of the JEM-RMS/SFA suite: the plant step and the controller step in C++.

The C++ follows the Python reference modules operation by operation
(:class:`jem_dynamics_sim.dynamics.FlexibleJointPlant`, :class:`jem_controller.controller.
Controller` and the modules it calls); their docstrings carry the equations. The packages
select it with ``backend: compiled`` (the default) and keep ``backend: reference`` for
debugging. ``test/test_core_agreement.py`` holds the two together.

:func:`chain` hands a Pinocchio model to the C++ side as arrays (joint parents, types, axes,
placements, inertias and the ``tool`` frame), so a model the Python side built or changed
(a reduced model, a controller model with other parameters) is the model the core uses.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from jem_core._core import (
    OUTPUT_LAYOUT,
    OUTPUT_SIZE,
    RECORD_LAYOUT,
    RECORD_SIZE,
    Chain,
    ControllerCore,
    ControllerSettings,
    Law,
    NullSpace,
    PlantCore,
    SwitchMode,
    run_closed_loop,
)

__all__ = [
    "OUTPUT_LAYOUT",
    "OUTPUT_SIZE",
    "RECORD_LAYOUT",
    "RECORD_SIZE",
    "Chain",
    "ControllerCore",
    "ControllerSettings",
    "Law",
    "NullSpace",
    "PlantCore",
    "SwitchMode",
    "UnsupportedModelError",
    "chain",
    "run_closed_loop",
]

# Joint types a revolute chain may hold, as the C++ enum jem::JointKind numbers them.
_KINDS = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelRevoluteUnaligned": 3}
TOOL_FRAME = "tool"


class UnsupportedModelError(ValueError):
    """The model holds something the compiled core does not model (a non-revolute joint)."""


def chain(model: pin.Model) -> Chain:
    """The compiled core's copy of ``model``: joints, inertias and the ``tool`` frame.

    Raises:
        UnsupportedModelError: a joint that is not a 1-DOF revolute joint, or gravity that is not
            zero (the core models an arm in orbit).
    """
    if np.any(np.asarray(model.gravity.linear) != 0.0):
        raise UnsupportedModelError("the compiled core needs zero gravity (orbit)")
    parents, kinds, axes, placements, masses, levers, rotational, names = ([] for _ in range(8))
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        kind = _KINDS.get(joint.shortname())
        if kind is None:
            raise UnsupportedModelError(
                f"joint {model.names[jid]!r} is a {joint.shortname()}; the compiled core "
                "takes revolute joints only"
            )
        parents.append(int(model.parents[jid]))
        kinds.append(kind)
        axes.append(np.array(joint.extract().axis) if kind == 3 else np.zeros(3))
        placements.append(model.jointPlacements[jid].homogeneous)
        inertia = model.inertias[jid]
        masses.append(float(inertia.mass))
        levers.append(np.array(inertia.lever))
        rotational.append(np.array(inertia.inertia))
        names.append(str(model.names[jid]))
    tool_parent, tool_placement = -1, np.eye(4)
    if model.existFrame(TOOL_FRAME):
        frame = model.frames[model.getFrameId(TOOL_FRAME)]
        tool_parent, tool_placement = int(frame.parentJoint), frame.placement.homogeneous
    return Chain(
        parents,
        kinds,
        axes,
        placements,
        masses,
        levers,
        rotational,
        names,
        tool_parent,
        tool_placement,
    )
