"""Layout of ``/jem/controller/status`` (std_msgs/Float64MultiArray).

One flat array per control step so that a bag, a plot or ``ros2 topic echo``
reads it without a custom message. Indices are part of the wire contract:
append new fields at the end, never reorder.
"""

from __future__ import annotations

from enum import IntEnum


class Mode(IntEnum):
    """Active control law (``data[MODE]``)."""

    RMC = 0  # reactionless motion control, eq. (25)
    VSC = 1  # vibration suppression control, eq. (28)
    MCC = 2  # momentum conservation control, eqs. (18)-(20)


MODE_NAMES = {Mode.RMC: "rmc", Mode.VSC: "vsc", Mode.MCC: "mcc"}

MODE = 0  # Mode as float
MEASURE = 1  # normalised switching measure [-] (the supervisor's input)
DET_A = 2  # raw det A = det [J_m; H_Mm] (mixed units, see docs/controller.md)
JM_SIGMA_RATIO = 3  # sigma_min / sigma_max of J_m [-] (kinematic singularity)
EE_POS_ERROR = 4  # |p_d - p| [m]
EE_ORI_ERROR = 5  # |log(R_d R^T)| [rad]
PATH_PROGRESS = 6  # s(t) in [0, 1] of the time scaling
TAU_MAX_ABS = 7  # max |tau_i| [N m]
SIM_TIME = 8  # controller time of the state answered [s]
DIVERGED = 9  # 0 running, 1 divergence detected (run stops)
SIZE = 10

FIELD_NAMES: tuple[str, ...] = (
    "mode",
    "measure",
    "det_a",
    "jm_sigma_ratio",
    "ee_pos_error_m",
    "ee_ori_error_rad",
    "path_progress",
    "tau_max_abs_nm",
    "sim_time_s",
    "diverged",
)
assert len(FIELD_NAMES) == SIZE
