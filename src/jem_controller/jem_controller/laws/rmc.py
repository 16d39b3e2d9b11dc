"""Reactionless motion control, eqs. (23)-(25).

Vibration suppression (the reaction null-space constraint with inertial damping) first, the
end-effector task in the null space of H_Mm::

    qdd_m = H_Mm^+ (G_M qd_M - dH_Mm qd_m) + n_Mm                              (23)
    n_Mm  = (U - H_Mm^+ H_Mm) J_m^+ (dV_e^ref - dJ qd + J_m H_Mm^+ dH_Mm qd_m)   (24)
    tau   = H_m qdd_m + (D_m + D_mc') qd_m + c_m                               (25)

With H_Mm (3x9) of full row rank, H_Mm (U - H_Mm^+ H_Mm) = 0, so (25) enforces eq. (22)
exactly: H_Mm qdd_m + dH_Mm qd_m = G_M qd_M. The end-effector constraint holds only as far as
J_m (U - H_Mm^+ H_Mm) J_m^+ ~ U, and degrades near det [J_m; H_Mm] = 0, the algorithmic
singularity of rmc (Sim 1).
"""

from __future__ import annotations

import numpy as np

from jem_controller.laws.base import Law, LawInput, right_pinv
from jem_controller.quantities import Quantities
from jem_msgs_py.status import Mode


class ReactionlessMotionControl(Law):
    """rmc, eq. (25)."""

    name = "rmc"
    mode = Mode.RMC

    def acceleration(self, Q: Quantities, inp: LawInput) -> np.ndarray:
        J, H = Q.J_m, Q.H_Mm
        H_pinv = right_pinv(H)  # 9x3 [1/(kg m^2)]
        N_H = np.eye(9) - H_pinv @ H  # projector onto the reaction null space
        primary = H_pinv @ (self.gains.G_M * Q.qd_M - Q.dH_Mm_qd)  # (23)
        task = inp.ee_acceleration_ref - Q.dJ_qd + J @ (H_pinv @ Q.dH_Mm_qd)
        n_Mm = N_H @ (right_pinv(J) @ task)  # (24)
        return primary + n_Mm
