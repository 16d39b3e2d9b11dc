"""Desired end-effector path: a straight line with fifth-order time scaling (section 5.1).

p_d(t) = p_0 + L s(tau) u,  tau = clip((t - t_0) / T, 0, 1),  s = 10 tau^3 - 15 tau^4 + 6 tau^5

so s(0) = 0, s(1) = 1 and ds/dtau = d^2s/dtau^2 = 0 at both ends (rest to rest). The
orientation is held at R_0; the desired angular velocity and acceleration are zero.

The orientation error is the rotation vector of R_d R^T (SO(3) log), expressed in the inertial
frame like the angular velocity of the LOCAL_WORLD_ALIGNED Jacobian, so that
xi_d - xi := [p_d - p; log3(R_d R^T)] in eq. (12).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from jem_controller.config import PathSpec


def quintic(tau: float) -> tuple[float, float, float]:
    """s, ds/dtau, d^2s/dtau^2 of the rest-to-rest quintic at tau in [0, 1] (clipped)."""
    tau = min(max(tau, 0.0), 1.0)
    t2 = tau * tau
    t3 = t2 * tau
    s = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


@dataclass(frozen=True)
class Reference:
    """Desired end-effector state at one time; the frame is inertial.

    position [m], rotation (3x3), velocity (6,) [m/s; rad/s], acceleration (6,)
    [m/s^2; rad/s^2], progress s in [0, 1].
    """

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    progress: float


def orientation_error(R_desired: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector e with exp([e]x) R = R_desired, inertial frame (3,) [rad]."""
    return pin.log3(R_desired @ R.T)


class StraightLinePath:
    """Straight line of ``spec.length_m`` along ``spec.direction`` from the initial pose."""

    def __init__(self, spec: PathSpec, p0: np.ndarray, R0: np.ndarray) -> None:
        self.spec = spec
        self.p0 = np.array(p0, dtype=float)
        self.R0 = np.array(R0, dtype=float)
        self.p_end = self.p0 + spec.length_m * spec.direction

    def __call__(self, t: float) -> Reference:
        spec = self.spec
        T = spec.duration_s
        s, ds, dds = quintic((t - spec.start_s) / T)
        u = spec.direction * spec.length_m  # [m]
        # ds and dds vanish outside (0, T) because tau is clipped: rest before and after.
        vel = np.zeros(6)
        acc = np.zeros(6)
        vel[:3] = u * (ds / T)  # [m/s]
        acc[:3] = u * (dds / (T * T))  # [m/s^2]
        return Reference(
            position=self.p0 + s * u,
            rotation=self.R0.copy(),
            velocity=vel,
            acceleration=acc,
            progress=s,
        )
