"""Model quantities the control laws need, computed with Pinocchio from the measured state.

Notation of the paper, eq. (17): q = [q_M; q_m] with q_M the three passive flexible joints
(j1..j3) and q_m the nine actuated joints of the mini arm (j4..j12)::

    [H_M    H_Mm] [qdd_M]   [D_M qd_M]   [K_M q_M]   [c_M]   [0  ]
    [H_Mm^T H_m ] [qdd_m] + [D_m qd_m] + [   0   ] + [c_m] = [tau]

Everything is expressed in the inertial (base) frame ``jem_base``; gravity is zero (orbit).

One call of :meth:`QuantityEvaluator.evaluate` computes, for one measured state (q, v):

- ``H_M`` (3x3), ``H_Mm`` (3x9), ``H_m`` (9x9) [kg m^2]: blocks of the joint-space inertia
  matrix M(q) (CRBA, symmetrised).
- ``dH_Mm_qd`` (3,) [N m]: (d/dt H_Mm) qd_m along the measured motion, from the identity
  dM/dt = C + C^T of Pinocchio's Coriolis matrix. It is the drift of the macro reaction in
  eq. (22): H_Mm qdd_m + dH_Mm qd_m = G_M qd_M.
- ``c_m`` (9,) [N m]: velocity-dependent (Coriolis/centrifugal) terms of the mini-arm rows of
  eq. (17), i.e. the nonlinear effects at zero gravity.
- ``J_m`` (6x9): end-effector (tool frame) Jacobian of j4..j12 in LOCAL_WORLD_ALIGNED, rows
  [v (m/s per rad/s); omega (rad/s per rad/s)]: linear velocity of the tool point and angular
  velocity, both in the inertial frame.
- ``dJ_qd`` (6,) [m/s^2; rad/s^2]: (d/dt J) qd, the classical tool acceleration at zero joint
  acceleration (all twelve joints moving as measured). With the paper's qdd_M ~ 0 the tool
  acceleration is J_m qdd_m + dJ_qd (eq. (11) with dV_M/dt ~ 0); it reduces to the printed
  dJ_m qd_m when qd_M = 0.
- ``ee_velocity`` (6,): measured tool spatial velocity J qd (all joints), same frame.
- ``H_bm`` (3x9) [kg m]: mini-arm linear-momentum coupling = m_mini * J_com,mini[:, j4..j12],
  the Jacobian of the centre of mass of the subtree rooted at j4 (Pinocchio's
  ``jacobianSubtreeCenterOfMass``), columns of j4..j12.
- ``dH_bm_qd`` (3,) [N]: (d/dt H_bm) qd_m along the measured motion, so that the momentum rate
  is dp_m/dt = H_bm qdd_m + dH_bm_qd (used by mcc, eqs. (18)-(20)).
- ``p_m`` (3,) [kg m/s]: H_bm qd_m, the mini-arm linear (coupling) momentum.
- ``ee_position`` (3,) [m], ``ee_rotation`` (3x3): tool pose in the inertial frame.

The CoM drift: the subtree CoM c(q) is a function of q alone, so its second derivative
B(a, b) = sum_kl d^2c/dq_k dq_l a_k b_l is a symmetric bilinear form, and Pinocchio's subtree
CoM acceleration at zero joint acceleration with velocity y is B(y, y). The drift we need is
(d/dt J_c)[:, m] qd_m = B(qd, x) with x = [0; qd_m], obtained by polarisation:
B(qd, x) = (B(qd + x, qd + x) - B(qd - x, qd - x)) / 4.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from jem_description.model import Q0, load_model

MACRO = slice(0, 3)  # j1..j3, passive flexible
MINI = slice(3, 12)  # j4..j12, actuated
TOOL_FRAME = "tool"
MINI_ROOT_JOINT = "j4"


def default_model(urdf_path: str | os.PathLike | None = None) -> pin.Model:
    """The plant's model (``jem_description.model.load_model``): the controller's model too."""
    return load_model(urdf_path)


def initial_configuration() -> np.ndarray:
    """The paper's initial configuration q0 (12,) [rad] (section 5.1), as the plant uses it."""
    return np.array(Q0, dtype=float)


@dataclass(frozen=True)
class Quantities:
    """Everything a law needs at one measured state; see the module docstring for units."""

    q: np.ndarray
    v: np.ndarray
    H_M: np.ndarray
    H_Mm: np.ndarray
    H_m: np.ndarray
    dH_Mm_qd: np.ndarray
    c_m: np.ndarray
    J_m: np.ndarray
    dJ_qd: np.ndarray
    ee_velocity: np.ndarray
    H_bm: np.ndarray
    dH_bm_qd: np.ndarray
    p_m: np.ndarray
    ee_position: np.ndarray
    ee_rotation: np.ndarray

    @property
    def qd_M(self) -> np.ndarray:
        """Macro joint velocity (3,) [rad/s] (output side = deflection rate, motor held)."""
        return self.v[MACRO]

    @property
    def qd_m(self) -> np.ndarray:
        """Mini-arm joint velocity (9,) [rad/s]."""
        return self.v[MINI]


class QuantityEvaluator:
    """Computes :class:`Quantities` for a 12-joint model; owns its Pinocchio data."""

    def __init__(self, model: pin.Model) -> None:
        if model.nq != 12 or model.nv != 12:
            raise ValueError(f"model has nq={model.nq}, nv={model.nv}; expected 12 revolute joints")
        if not model.existFrame(TOOL_FRAME):
            raise ValueError(f"model has no frame {TOOL_FRAME!r}")
        self.model = model
        self.data = model.createData()
        self._aux = model.createData()  # CoM-drift passes, so they do not clobber self.data
        self.tool_id = model.getFrameId(TOOL_FRAME)
        self.mini_root = model.getJointId(MINI_ROOT_JOINT)
        self._zero = np.zeros(model.nv)
        # Strict lower triangles of the diagonal blocks, filled from the upper (crba's).
        self._il3 = np.tril_indices(3, -1)
        self._il9 = np.tril_indices(9, -1)

    def subtree_com_acceleration(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """B(v, v): mini-arm CoM acceleration at zero joint acceleration (3,) [m/s^2].

        Pinocchio stores subtree CoM quantities of joint i > 0 in the frame of joint i, so
        the acceleration is rotated into the inertial frame.
        """
        pin.centerOfMass(self.model, self._aux, q, v, self._zero, True)
        R = self._aux.oMi[self.mini_root].rotation
        return R @ self._aux.acom[self.mini_root]

    def evaluate(self, q: np.ndarray, v: np.ndarray) -> Quantities:
        """All quantities at the measured output-side state q (12,) [rad], v (12,) [rad/s].

        Pinocchio passes per call: ``crba`` (M), ``computeCoriolisMatrix`` (C, with the
        kinematics, the joint Jacobians and their time variation ``data.dJ`` as by-products:
        the same ov x J columns ``computeJointJacobiansTimeVariation`` forms, so that pass is
        not repeated), the subtree CoM Jacobian from the kinematics already in ``data``, and
        the two CoM-acceleration passes of the polarisation (on ``_aux``).
        """
        model, data = self.model, self.data
        q = np.array(q, dtype=float)  # copies: Quantities keeps the state it was made from
        v = np.array(v, dtype=float)
        v_m = v[MINI]

        # Inertia matrix (CRBA), then the Coriolis matrix with the kinematics, the joint
        # Jacobians and their time variation as by-products (no full computeAllTerms: the
        # nonlinear effects are C v at zero gravity, and the CoM terms come below).
        M = pin.crba(model, data, q)  # the upper triangle only; H_Mm lies in it
        H_M = M[MACRO, MACRO].copy()
        H_M[self._il3] = H_M.T[self._il3]
        H_m = M[MINI, MINI].copy()
        H_m[self._il9] = H_m.T[self._il9]
        H_Mm = M[MACRO, MINI].copy()
        C = pin.computeCoriolisMatrix(model, data, q, v)
        c_m = C[MINI] @ v  # C(q, v) v of the mini rows: the nonlinear effects (no gravity)
        # dM/dt = C + C^T (Pinocchio's C satisfies the skew-symmetry property); only the
        # macro-mini block times qd_m: (C_Mm + C_mM^T) qd_m.
        dH_Mm_qd = C[MACRO, MINI] @ v_m + C[MINI, MACRO].T @ v_m  # [kg m^2/s * rad/s] = [N m]
        oMf = pin.updateFramePlacement(model, data, self.tool_id)
        J = pin.getFrameJacobian(model, data, self.tool_id, pin.LOCAL_WORLD_ALIGNED)
        ee_position = oMf.translation.copy()
        ee_rotation = oMf.rotation.copy()
        dJ = pin.getFrameJacobianTimeVariation(model, data, self.tool_id, pin.LOCAL_WORLD_ALIGNED)
        dJ_qd = dJ @ v

        # Mini-arm momentum coupling: total mass of the j4 subtree times its CoM Jacobian
        # (from the kinematics of computeCoriolisMatrix above).
        Jc = pin.jacobianSubtreeCenterOfMass(model, data, self.mini_root)
        mass = float(data.mass[self.mini_root])  # [kg]
        H_bm = mass * Jc[:, MINI]  # [kg m]
        x = np.zeros_like(v)
        x[MINI] = v_m
        drift = 0.25 * (
            self.subtree_com_acceleration(q, v + x) - self.subtree_com_acceleration(q, v - x)
        )
        dH_bm_qd = mass * drift  # [kg m/s^2] = [N]

        return Quantities(
            q=q,
            v=v,
            H_M=H_M,
            H_Mm=H_Mm,
            H_m=H_m,
            dH_Mm_qd=dH_Mm_qd,
            c_m=c_m,
            J_m=J[:, MINI].copy(),
            dJ_qd=dJ_qd,
            ee_velocity=J @ v,
            H_bm=H_bm,
            dH_bm_qd=dH_bm_qd,
            p_m=H_bm @ v_m,
            ee_position=ee_position,
            ee_rotation=ee_rotation,
        )
