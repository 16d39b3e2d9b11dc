"""Singularity measures of the laws, computed from :class:`~jem_controller.quantities.Quantities`.

A = [J_m; H_Mm] (9x9) is the matrix of the paper's det A (section 4.3). Its rows carry
different units: three linear-velocity rows [m/rad], three angular rows [rad/rad = 1] and three
coupling-inertia rows [kg m^2], so det A has units m^3 kg^3 m^6 = kg^3 m^9 and its raw value
depends on the choice of units. The normalised measures remove that:

- ``det_a`` raw det A [kg^3 m^9] (what the paper plots).
- ``det_a_rownorm`` |det(D A)| with D = diag(1/|row_i|): each row scaled to unit length,
  in [0, 1] by Hadamard's inequality (1 for orthogonal rows) [-].
- ``det_a_relative`` |det A(q) / det A(q_0)| relative to the start [-] (needs the start value).
- ``a_sigma_ratio`` sigma_min / sigma_max of D A [-] (a conditioning measure of the same matrix).
- ``vs_sigma_ratio`` sigma_min / sigma_max of D_H H_Mm N_J, N_J = U - J_m^+ J_m [-]: the
  vibration-suppression task as it is left in the null space of the end-effector task; since
  rank A = rank J_m + rank(H_Mm N_J), it vanishes exactly where det A does (with J_m of full
  rank), but it is not contaminated by the conditioning of J_m.
- ``hmm_sigma_ratio`` sigma_min / sigma_max of the row-normalised H_Mm (3x9) [-]: the only
  inverse of vsc (27) besides J_m^+ is H_Mm^+, which blows up where H_Mm loses rank.
- ``jm_sigma_ratio`` sigma_min / sigma_max of J_m with its angular rows scaled by a length
  ``l_ref`` [m] (kinematic singularity; ``l_ref`` = 1 m by default) [-].
- ``ax_sigma_ratio`` sigma_min / sigma_max of the row-normalised mcc matrix
  A_x = [J_m; H_bm_yz] (8x9) [-].

Cost: :func:`compute_measures` takes five SVDs and a determinant (~200 us); the controller
needs per step only the supervisor's measure and the two the status array carries (det A and
the J_m conditioning), so it calls :func:`status_measures` (one determinant and one SVD
of J_m for ``jm_sigma_ratio`` or ``vs_sigma_ratio``, ~40 us) and forms the full set only
on demand.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from jem_controller.quantities import Quantities


@dataclass(frozen=True)
class Measures:
    """All candidate measures at one state; see the module docstring for definitions."""

    det_a: float
    det_a_rownorm: float
    det_a_relative: float
    a_sigma_ratio: float
    vs_sigma_ratio: float
    hmm_sigma_ratio: float
    jm_sigma_ratio: float
    ax_sigma_ratio: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def row_normalised(A: np.ndarray) -> np.ndarray:
    """D A with D = diag(1/|row_i|) (rows of zero norm left as they are)."""
    norms = np.linalg.norm(A, axis=1)
    norms[norms == 0.0] = 1.0
    return A / norms[:, None]


def sigma_ratio(A: np.ndarray) -> float:
    """sigma_min / sigma_max of A (min over the smaller dimension), 0 for a zero matrix."""
    s = np.linalg.svd(A, compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0.0 else 0.0


def matrix_a(Q: Quantities) -> np.ndarray:
    """A = [J_m; H_Mm] (9x9), rows [m; 1; kg m^2] per rad."""
    return np.vstack([Q.J_m, Q.H_Mm])


def det_a(Q: Quantities) -> float:
    """det A = det [J_m; H_Mm] [kg^3 m^9] (section 4.3)."""
    return float(np.linalg.det(np.vstack([Q.J_m, Q.H_Mm])))


def jm_sigma_ratio(J_m: np.ndarray, l_ref: float = 1.0) -> float:
    """sigma_min / sigma_max of J_m (6x9), angular rows scaled by ``l_ref`` [m] [-]."""
    if l_ref != 1.0:
        J_m = J_m.copy()
        J_m[3:] *= l_ref  # angular rows [rad/rad] -> [m/rad]
    return sigma_ratio(J_m)


def _kernel_basis_svd(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Singular values s_J of J_m and the rows of V^T spanning ker J_m (full SVD)."""
    _, s_J, Vt = np.linalg.svd(J)
    rank = int(np.sum(s_J > s_J[0] * 1e-12)) if s_J[0] > 0 else 0
    return s_J, Vt[rank:]


def _vs_ratio(H: np.ndarray, V2t: np.ndarray) -> float:
    """vs_sigma_ratio from the kernel basis: H_Mm N_J has the singular values of H_Mm V2."""
    HV2 = H @ V2t.T  # 3 x (9 - rank)
    return sigma_ratio(row_normalised(HV2)) if HV2.shape[1] >= 3 else 0.0


def status_measures(
    Q: Quantities, name: str, det_a_start: float | None = None
) -> tuple[float, float, float]:
    """(det A, jm_sigma_ratio, the measure ``name``): what one controller step uses.

    Shares the work between the three: ``vs_sigma_ratio`` takes the full SVD of J_m, whose
    singular values also give ``jm_sigma_ratio`` (as in :func:`compute_measures`); otherwise
    ``jm_sigma_ratio`` takes a values-only SVD. Same values as :func:`compute_measures`
    (to round-off of the values-only SVD).
    """
    det = det_a(Q)
    if name == "vs_sigma_ratio":
        s_J, V2t = _kernel_basis_svd(Q.J_m)
        jm = float(s_J[-1] / s_J[0]) if s_J[0] > 0 else 0.0
        return det, jm, _vs_ratio(Q.H_Mm, V2t)
    jm = jm_sigma_ratio(Q.J_m)
    if name == "jm_sigma_ratio":
        return det, jm, jm
    return det, jm, compute_measure(Q, name, det_a_start, det=det)


def compute_measure(
    Q: Quantities,
    name: str,
    det_a_start: float | None = None,
    l_ref: float = 1.0,
    det: float | None = None,
) -> float:
    """One measure of :class:`Measures` by field name, without computing the others.

    ``det`` is det A when the caller has it already. The det A-based measures,
    ``jm_sigma_ratio`` and ``vs_sigma_ratio`` are formed directly; the other names fall
    back to :func:`compute_measures` (same values).
    """
    if name == "jm_sigma_ratio":
        return jm_sigma_ratio(Q.J_m, l_ref)
    if name == "vs_sigma_ratio":
        return _vs_ratio(Q.H_Mm, _kernel_basis_svd(Q.J_m)[1])
    if name in ("det_a", "det_a_relative", "det_a_rownorm"):
        d = det_a(Q) if det is None else det
        if name == "det_a":
            return d
        if name == "det_a_relative":
            if det_a_start is None or det_a_start == 0.0:
                return float("nan")
            return abs(d / det_a_start)
        row_norms = np.linalg.norm(np.vstack([Q.J_m, Q.H_Mm]), axis=1)
        return abs(d) / float(np.prod(row_norms)) if np.all(row_norms > 0) else 0.0
    return float(getattr(compute_measures(Q, det_a_start, l_ref), name))


def compute_measures(
    Q: Quantities, det_a_start: float | None = None, l_ref: float = 1.0
) -> Measures:
    """All measures at Q; ``det_a_start`` is det A at the first state (nan when not given)."""
    J, H = Q.J_m, Q.H_Mm
    A = np.vstack([J, H])
    det_a = float(np.linalg.det(A))
    row_norms = np.linalg.norm(A, axis=1)
    # det(D A) = det A / prod |row_i|: no need to form D A for the determinant.
    det_a_rownorm = abs(det_a) / float(np.prod(row_norms)) if np.all(row_norms > 0) else 0.0
    # One full SVD of J_m gives its conditioning and an orthonormal basis V2 of ker J_m
    # (N_J = V2 V2^T), so H_Mm N_J has the singular values of the 3x3 H_Mm V2 and the same
    # row norms.
    s_J, V2t = _kernel_basis_svd(J)
    if l_ref == 1.0:
        jm_ratio = float(s_J[-1] / s_J[0]) if s_J[0] > 0 else 0.0
    else:
        J_scaled = J.copy()
        J_scaled[3:] *= l_ref  # angular rows [rad/rad] -> [m/rad]
        jm_ratio = sigma_ratio(J_scaled)
    if det_a_start is None or det_a_start == 0.0:
        relative = float("nan")
    else:
        relative = abs(det_a / det_a_start)
    return Measures(
        det_a=det_a,
        det_a_rownorm=det_a_rownorm,
        det_a_relative=relative,
        a_sigma_ratio=sigma_ratio(A / np.where(row_norms > 0, row_norms, 1.0)[:, None]),
        vs_sigma_ratio=_vs_ratio(H, V2t),
        hmm_sigma_ratio=sigma_ratio(row_normalised(H)),
        jm_sigma_ratio=jm_ratio,
        ax_sigma_ratio=sigma_ratio(row_normalised(np.vstack([J, Q.H_bm[1:3]]))),
    )
