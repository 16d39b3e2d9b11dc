"""Vibration suppression control, eqs. (26)-(28).

End-effector path tracking first, vibration suppression in the null space of J_m::

    qdd_m = J_m^+ (dV_e^ref - dJ qd) + n_J                                    (26)
    n_J   = (U - J_m^+ J_m) H_Mm^+ (G_M qd_M - dH_Mm qd_m + H_Mm J_m^+ dJ qd)  (27)
    tau   = H_m qdd_m + (D_m + D_mc') qd_m + c_m                              (28)

Because U - J_m^+ J_m annihilates under J_m, J_m qdd_m + dJ qd = dV_e^ref holds exactly
while J_m has full row rank. The vibration-suppression constraint (22) holds only
approximately: the printed law uses H_Mm^+ rather than (H_Mm N_J)^+, so vsc never inverts
a matrix that loses rank at det [J_m; H_Mm] = 0; it loses vibration suppression there
instead of blowing up. The only inverse that can blow up is J_m^+ (kinematic singularity).
"""

from __future__ import annotations

import numpy as np

from jem_controller.laws.base import Law, LawInput, right_pinv
from jem_controller.quantities import Quantities
from jem_msgs_py.status import Mode


class VibrationSuppressionControl(Law):
    """vsc, eq. (28)."""

    name = "vsc"
    mode = Mode.VSC

    def acceleration(self, Q: Quantities, inp: LawInput) -> np.ndarray:
        J, H = Q.J_m, Q.H_Mm
        J_pinv = right_pinv(J)  # 9x6
        N_J = np.eye(9) - J_pinv @ J  # projector onto ker J_m
        primary = J_pinv @ (inp.ee_acceleration_ref - Q.dJ_qd)  # (26), [rad/s^2]
        # (27): G_M qd_M [N m s/rad * rad/s = N m] is a torque like the drifts [N m]; H_Mm^+
        # [1/(kg m^2)] turns the sum into a joint acceleration [rad/s^2].
        wrench = self.gains.G_M * Q.qd_M - Q.dH_Mm_qd + H @ (J_pinv @ Q.dJ_qd)
        n_J = N_J @ (right_pinv(H) @ wrench)
        return primary + n_J
