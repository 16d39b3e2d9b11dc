"""Momentum conservation control, eqs. (18)-(20).

Inside the neighbourhood of the vsc singularity, the mini arm controls eight variables: the
six end-effector coordinates and the y and z components of its linear momentum p_m = H_bm qd_m
(the x row is dropped, eq. (19)). With A_x = [J_m; H_bm_yz] (8x9)::

    W_m^ref = G_m (p_bar_yz - p_m,yz)                                 (20)   [N]
    qdd_m   = A_x^+ ([dV_e^ref; W_m^ref] - [dJ qd; dH_bm_yz qd_m])    (18)
    tau     = H_m qdd_m + (D_m + D_mc') qd_m + c_m                    (18)

p_bar is the momentum sampled and held at t_in. The printed (18) places "- dA_x qd" outside the
bracket; dimensionally it belongs inside (it is an acceleration-level drift), which is how it is
implemented. No null-space term is used (the paper: it cannot be used near the singularity).
While A_x has full row rank the eight constraints hold exactly:
J_m qdd_m + dJ qd = dV_e^ref and H_bm_yz qdd_m + dH_bm_yz qd_m = W_m^ref.
"""

from __future__ import annotations

import numpy as np

from jem_controller.laws.base import Law, LawInput, right_pinv
from jem_controller.quantities import Quantities
from jem_msgs_py.status import Mode

YZ = slice(1, 3)  # momentum rows kept by eq. (19)


class MomentumConservationControl(Law):
    """mcc, eq. (18)."""

    name = "mcc"
    mode = Mode.MCC

    def momentum_wrench(self, Q: Quantities, momentum_hold: np.ndarray) -> np.ndarray:
        """Eq. (20): W_m^ref = G_m (p_bar_yz - p_m,yz) (2,) [1/s * kg m/s = N]."""
        return self.gains.G_m * (np.asarray(momentum_hold)[YZ] - Q.p_m[YZ])

    def acceleration(self, Q: Quantities, inp: LawInput) -> np.ndarray:
        if inp.momentum_hold is None:
            raise ValueError("mcc needs the sample-and-held momentum (momentum_hold)")
        A = np.vstack([Q.J_m, Q.H_bm[YZ]])  # (19), rows [m; rad; kg m] per rad
        rhs = np.concatenate(
            [
                inp.ee_acceleration_ref - Q.dJ_qd,  # [m/s^2; rad/s^2]
                self.momentum_wrench(Q, inp.momentum_hold) - Q.dH_bm_qd[YZ],  # [N]
            ]
        )
        return right_pinv(A) @ rhs
