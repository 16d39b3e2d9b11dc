"""Linearised vibration modes of the macro arm with the mini arm locked.

With joints 4-12 rigid and held, small motions of joints 1-3 about the motor
angles obey (paper eq. 17, top rows, velocity terms dropped)::

    H_M(q) dq_M'' + D_M dq_M' + K_M dq_M = 0

so the undamped modes solve K_M phi = omega^2 H_M phi. With the Cholesky
factor H_M = L L^T this is the symmetric problem
(L^-1 K_M L^-T) psi = omega^2 psi, phi = L^-T psi (mass-normalised:
phi^T H_M phi = 1), and the modal damping ratio is
zeta = phi^T D_M phi / (2 omega) (exact if D_M is proportional, a first-order
estimate otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from jem_description.model import PASSIVE


@dataclass(frozen=True)
class MacroModes:
    """Modes sorted by frequency."""

    frequency_hz: np.ndarray  # (3,) [Hz]
    shapes: np.ndarray  # (3, 3) [rad], column k is mode k, mass-normalised
    damping_ratio: np.ndarray  # (3,) [-]
    H_M: np.ndarray  # (3, 3) [kg m^2] macro block of M(q)


def macro_modes(
    model: pin.Model,
    q: np.ndarray,
    stiffness: np.ndarray,
    damping: np.ndarray | None = None,
) -> MacroModes:
    """Modes of joints 1-3 at configuration ``q`` (12,) [rad].

    Args:
        stiffness: K_M diagonal [N m/rad].
        damping: D_M diagonal [N m s/rad] (default zero).
    """
    data = model.createData()
    M = pin.crba(model, data, np.asarray(q, dtype=float))
    H_M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
    H_M = H_M[PASSIVE, PASSIVE]
    K = np.diag(np.asarray(stiffness, dtype=float))
    D = np.diag(np.zeros(3) if damping is None else np.asarray(damping, dtype=float))
    L = np.linalg.cholesky(H_M)
    Linv = np.linalg.inv(L)
    omega2, psi = np.linalg.eigh(Linv @ K @ Linv.T)  # ascending
    phi = Linv.T @ psi
    omega = np.sqrt(omega2)  # [rad/s]
    zeta = np.einsum("ik,ij,jk->k", phi, D, phi) / (2.0 * omega)
    return MacroModes(frequency_hz=omega / (2.0 * np.pi), shapes=phi, damping_ratio=zeta, H_M=H_M)
