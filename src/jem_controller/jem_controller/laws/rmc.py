"""Reactionless motion control, eqs. (23)-(25), in three null-space forms.

Vibration suppression (the reaction null-space constraint with inertial damping) first, the
end-effector task in the null space of H_Mm. With N_H = U - H_Mm^+ H_Mm,
a = dV_e^ref - dJ qd and w = G_M qd_M - dH_Mm qd_m::

    qdd_m = H_Mm^+ w + n_Mm                                                    (23)
    tau   = H_m qdd_m + (D_m + D_mc') qd_m + c_m                               (25)

and n_Mm one of (``ControllerConfig.null_space``)::

    printed             n_Mm = N_H J_m^+       (a + J_m H_Mm^+ dH_Mm qd_m)     (24)
    restricted          n_Mm = N_H (J_m N_H)^+ (a - J_m H_Mm^+ w)
    restricted_printed  n_Mm = N_H (J_m N_H)^+ (a + J_m H_Mm^+ dH_Mm qd_m)

All three meet eq. (22), H_Mm qdd_m + dH_Mm qd_m = G_M qd_M, exactly while H_Mm has full
row rank (n_Mm lies in ker H_Mm). ``restricted`` (task priority) also meets the end-effector
constraint J_m qdd_m + dJ qd = dV_e^ref exactly. ``restricted_printed`` meets the paper's
two rmc constraints, the reaction null-space constraint H_Mm qdd + dH_Mm qd_m = 0 and the
end-effector constraint, for the reactionless part qdd_m - H_Mm^+ G_M qd_M; the damping
term H_Mm^+ G_M qd_M moves the end effector by J_m H_Mm^+ G_M qd_M. Both restricted forms
need rank(J_m N_H) = 6, which with H_Mm of full rank is det [J_m; H_Mm] != 0: they are
singular there, the algorithmic singularity of rmc (Sim 1). The printed form meets the
end-effector constraint only as far as J_m N_H J_m^+ ~ U and is never singular at det A = 0.
"""

from __future__ import annotations

import numpy as np

from jem_controller.laws.base import Law, LawInput, right_pinv
from jem_controller.quantities import Quantities
from jem_msgs_py.status import Mode


class ReactionlessMotionControl(Law):
    """rmc, eq. (25), with the null-space term of ``null_space``."""

    name = "rmc"
    mode = Mode.RMC

    def acceleration(self, Q: Quantities, inp: LawInput) -> np.ndarray:
        J, H = Q.J_m, Q.H_Mm
        H_pinv = right_pinv(H)  # 9x3 [1/(kg m^2)]
        N_H = np.eye(9) - H_pinv @ H  # projector onto the reaction null space
        primary = H_pinv @ (self.gains.G_M * Q.qd_M - Q.dH_Mm_qd)  # (23)
        if self.null_space == "restricted":
            # The end-effector task for what the primary one leaves: J_m N_H z = a - J_m qdd_1.
            task = inp.ee_acceleration_ref - Q.dJ_qd - J @ primary
        else:  # the bracket of (24) as printed
            task = inp.ee_acceleration_ref - Q.dJ_qd + J @ (H_pinv @ Q.dH_Mm_qd)
        inverse = right_pinv(J) if self.null_space == "printed" else right_pinv(J @ N_H)
        return primary + N_H @ (inverse @ task)
