"""Vibration suppression control, eqs. (26)-(28), in three null-space forms.

End-effector path tracking first, vibration suppression in the null space of J_m. With
N_J = U - J_m^+ J_m, a = dV_e^ref - dJ qd and w = G_M qd_M - dH_Mm qd_m::

    qdd_m = J_m^+ a + n_J                                                     (26)
    tau   = H_m qdd_m + (D_m + D_mc') qd_m + c_m                              (28)

and n_J one of (``ControllerConfig.null_space``)::

    printed             n_J = N_J H_Mm^+       (w + H_Mm J_m^+ dJ qd)         (27)
    restricted          n_J = N_J (H_Mm N_J)^+ (w - H_Mm J_m^+ a)
    restricted_printed  n_J = N_J (H_Mm N_J)^+ (w + H_Mm J_m^+ dJ qd)

All three meet the end-effector constraint J_m qdd_m + dJ qd = dV_e^ref exactly while J_m
has full row rank (n_J lies in ker J_m). ``restricted`` (task priority) also meets (22),
H_Mm qdd_m + dH_Mm qd_m = G_M qd_M, exactly. ``restricted_printed`` meets (22) for the
motion the paper calls the null-space motion, qdd_m - J_m^+ dV_e^ref (whose end-effector
acceleration is J_m qdd + dJ qd = 0, the paper's "end-effector null space constraint"), so
the reaction H_Mm J_m^+ dV_e^ref of the commanded acceleration is left ("almost
reactionless, provided the CoM does not accelerate"). Both restricted forms need
rank(H_Mm N_J) = 3; since rank [J_m; H_Mm] = rank J_m + rank(H_Mm N_J) that is
det [J_m; H_Mm] != 0, so they are singular where det A = 0 (the paper's algorithmic
singularity of vsc). The printed form inverts only J_m and H_Mm, is never singular there,
and meets (22) only as far as H_Mm N_J H_Mm^+ ~ U.
"""

from __future__ import annotations

import numpy as np

from jem_controller.laws.base import Law, LawInput, right_pinv
from jem_controller.quantities import Quantities
from jem_msgs_py.status import Mode


class VibrationSuppressionControl(Law):
    """vsc, eq. (28), with the null-space term of ``null_space``."""

    name = "vsc"
    mode = Mode.VSC

    def acceleration(self, Q: Quantities, inp: LawInput) -> np.ndarray:
        J, H = Q.J_m, Q.H_Mm
        J_pinv = right_pinv(J)  # 9x6
        N_J = np.eye(9) - J_pinv @ J  # projector onto ker J_m
        primary = J_pinv @ (inp.ee_acceleration_ref - Q.dJ_qd)  # (26), [rad/s^2]
        # G_M qd_M [N m s/rad * rad/s = N m] is a torque like the drifts [N m]; the inverse
        # [1/(kg m^2)] turns it into a joint acceleration [rad/s^2].
        if self.null_space == "restricted":
            # (22) for what the primary task leaves: H_Mm N_J z = w - H_Mm qdd_1.
            wrench = self.gains.G_M * Q.qd_M - Q.dH_Mm_qd - H @ primary
        else:  # the bracket of (27) as printed
            wrench = self.gains.G_M * Q.qd_M - Q.dH_Mm_qd + H @ (J_pinv @ Q.dJ_qd)
        inverse = right_pinv(H) if self.null_space == "printed" else right_pinv(H @ N_J)
        return primary + N_J @ (inverse @ wrench)
