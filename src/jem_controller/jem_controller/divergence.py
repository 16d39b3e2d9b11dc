"""Divergence detection: the conditions that end a run (the paper's Sims 1 and 3 end so).

Checked in order, first hit wins: a non-finite torque, a torque beyond the limit, an
end-effector position error beyond its limit, an orientation error beyond its limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jem_controller.config import DivergenceSpec


@dataclass(frozen=True)
class Divergence:
    """Why and when a run diverged."""

    t: float  # [s]
    reason: str  # one line, e.g. "torque 6021.3 N m on j6 beyond the limit 5000 N m"

    def __str__(self) -> str:
        return f"t={self.t:.3f} s: {self.reason}"


class DivergenceDetector:
    """Latches the first divergence; ``check`` returns it from then on."""

    def __init__(self, spec: DivergenceSpec) -> None:
        self.spec = spec
        self.divergence: Divergence | None = None

    def reason(self, tau: np.ndarray, pos_error_m: float, ori_error_rad: float) -> str | None:
        """The reason the state is diverged, or None (stateless)."""
        spec = self.spec
        tau = np.asarray(tau, dtype=float)
        if not np.isfinite(tau).all():
            bad = int(np.flatnonzero(~np.isfinite(tau))[0])
            return f"non-finite torque on j{bad + 4}"
        i = int(np.argmax(np.abs(tau)))
        if abs(tau[i]) > spec.tau_limit:
            return f"torque {tau[i]:.1f} N m on j{i + 4} beyond the limit {spec.tau_limit:g} N m"
        if not np.isfinite(pos_error_m) or pos_error_m > spec.ee_pos_error_limit_m:
            return (
                f"end-effector position error {pos_error_m:.4g} m beyond "
                f"{spec.ee_pos_error_limit_m:g} m"
            )
        if not np.isfinite(ori_error_rad) or ori_error_rad > spec.ee_ori_error_limit_rad:
            return (
                f"end-effector orientation error {ori_error_rad:.4g} rad beyond "
                f"{spec.ee_ori_error_limit_rad:g} rad"
            )
        return None

    def check(
        self, t: float, tau: np.ndarray, pos_error_m: float, ori_error_rad: float
    ) -> Divergence | None:
        """The latched divergence, detecting it at time t [s] if this step is the first."""
        if self.divergence is None:
            why = self.reason(tau, pos_error_m, ori_error_rad)
            if why is not None:
                self.divergence = Divergence(t=float(t), reason=why)
        return self.divergence
