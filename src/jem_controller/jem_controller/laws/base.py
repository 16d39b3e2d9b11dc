"""Common interface of the control laws and the shared end-effector reference (eq. (12)).

A law maps (quantities, reference) to the mini-arm reference joint acceleration qdd_m^ref
(9,) [rad/s^2]; the torque follows from the lower rows of eq. (17) with qdd_M ~ 0 (the
paper's assumption), in the form shared by eqs. (18), (25) and (28)::

    tau = H_m qdd_m^ref + (D_m + D_mc') qd_m + c_m        [N m]

where D_m qd_m cancels the plant's joint damping and D_mc' = -D_mc ("damping", default) or
+D_mc ("printed"); see :attr:`jem_controller.config.Gains.d_mc_signed`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from jem_controller.config import NULL_SPACES, ConfigError, Gains
from jem_controller.path import Reference, orientation_error
from jem_controller.quantities import Quantities
from jem_msgs_py.status import Mode


def right_pinv(A: np.ndarray) -> np.ndarray:
    """A^+ = A^T (A A^T)^{-1} of a wide matrix of full row rank (m x n, m < n).

    Formed from the QR factorisation A^T = Q R (Q n x m orthonormal, R m x m upper
    triangular): A^+ = Q R^{-T} = (R^{-1} Q^T)^T, one triangular solve. Equal to the SVD
    pseudo-inverse while A has full row rank; its round-off grows with cond(A), where the
    normal equations (solving with the Gram matrix A A^T) grow with cond(A)^2 (H_Mm's
    Gram matrix reaches 1e5 on the paths). An exactly rank-deficient A (a zero on R's
    diagonal) raises ``LinAlgError``, which the controller turns into a non-finite torque
    (a divergence), as the blow-up of the SVD pseudo-inverse near rank loss would be.
    """
    Q, R = np.linalg.qr(A.T)
    return np.linalg.solve(R, Q.T).T  # R is triangular: the LU takes no pivot


def ee_reference_acceleration(Q: Quantities, ref: Reference, gains: Gains) -> np.ndarray:
    """Eq. (12): dV_e^ref = dV_e^d + K_d (V_e^d - V_e) + K_p (xi_e^d - xi_e), (6,).

    Rows [m/s^2; rad/s^2]; the pose error is [p_d - p; log3(R_d R^T)] [m; rad] and V_e is the
    measured tool velocity (all twelve joints) in the inertial frame.
    """
    pose_error = np.concatenate(
        [ref.position - Q.ee_position, orientation_error(ref.rotation, Q.ee_rotation)]
    )
    return (
        ref.acceleration
        + gains.K_d * (ref.velocity - Q.ee_velocity)  # [1/s * m/s], [1/s * rad/s]
        + gains.K_p * pose_error  # [1/s^2 * m], [1/s^2 * rad]
    )


@dataclass(frozen=True)
class LawInput:
    """What a law needs besides the quantities.

    ee_acceleration_ref: dV_e^ref of eq. (12), (6,) [m/s^2; rad/s^2].
    momentum_hold: sample-and-held mini-arm momentum p_m(t_in) (3,) [kg m/s], used by mcc.
    """

    ee_acceleration_ref: np.ndarray
    momentum_hold: np.ndarray | None = None


class Law(ABC):
    """A control law: reference joint acceleration, then the computed torque."""

    name: str
    mode: Mode

    def __init__(self, gains: Gains, null_space: str = "printed") -> None:
        """``null_space``: the form of the null-space term of vsc (27) and rmc (24), one of
        :data:`jem_controller.config.NULL_SPACES` (see those modules); mcc (18) has none
        and ignores it."""
        if null_space not in NULL_SPACES:
            raise ConfigError(f"null_space: {null_space!r} is not one of {', '.join(NULL_SPACES)}")
        self.gains = gains
        self.null_space = null_space

    @abstractmethod
    def acceleration(self, Q: Quantities, inp: LawInput) -> np.ndarray:
        """qdd_m^ref (9,) [rad/s^2]."""

    def torque(self, Q: Quantities, qdd_m: np.ndarray) -> np.ndarray:
        """tau (9,) [N m] = H_m qdd_m + (D_m + D_mc') qd_m + c_m (lower rows of eq. (17))."""
        g = self.gains
        return Q.H_m @ qdd_m + (g.D_m + g.d_mc_signed) * Q.qd_m + Q.c_m

    def __call__(self, Q: Quantities, inp: LawInput) -> tuple[np.ndarray, np.ndarray]:
        """(qdd_m^ref, tau) at the state described by ``Q``."""
        qdd = self.acceleration(Q, inp)
        return qdd, self.torque(Q, qdd)
