"""The constraints each law enforces, on random states (section 4.2-4.3)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from jem_controller.config import Gains
from jem_controller.laws import (
    LawInput,
    MomentumConservationControl,
    ReactionlessMotionControl,
    VibrationSuppressionControl,
    ee_reference_acceleration,
)
from jem_controller.path import Reference
from jem_controller.quantities import QuantityEvaluator, default_model


@pytest.fixture(scope="module")
def evaluator() -> QuantityEvaluator:
    return QuantityEvaluator(default_model())


def cases(evaluator, n=6, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform(-np.pi, np.pi, 12)
        v = rng.uniform(-0.2, 0.2, 12)
        Q = evaluator.evaluate(q, v)
        inp = LawInput(
            ee_acceleration_ref=rng.normal(size=6) * 0.1,
            momentum_hold=Q.p_m + rng.normal(size=3),
        )
        yield Q, inp


def rel(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12)


def test_vsc_enforces_the_end_effector_acceleration_exactly(evaluator):
    law = VibrationSuppressionControl(Gains())
    for Q, inp in cases(evaluator):
        qdd = law.acceleration(Q, inp)
        assert rel(Q.J_m @ qdd + Q.dJ_qd, inp.ee_acceleration_ref) < 1e-9


def test_vsc_null_space_term_does_not_disturb_the_end_effector(evaluator):
    """(27) lies in ker J_m: with G_M = 0 and no drift the law is the bare J_m^+ solution."""
    law = VibrationSuppressionControl(Gains())
    for Q, inp in cases(evaluator, n=3):
        qdd = law.acceleration(Q, inp)
        primary = np.linalg.pinv(Q.J_m) @ (inp.ee_acceleration_ref - Q.dJ_qd)
        assert np.linalg.norm(Q.J_m @ (qdd - primary)) < 1e-9 * max(1.0, np.linalg.norm(qdd))
        assert np.linalg.norm(qdd - primary) > 1e-6  # it is there and does something


def test_rmc_enforces_the_reaction_null_space_constraint_22(evaluator):
    """(25) enforces H_Mm qdd_m + dH_Mm qd_m = G_M qd_M exactly (H_Mm has full row rank)."""
    gains = Gains()
    law = ReactionlessMotionControl(gains)
    for Q, inp in cases(evaluator):
        qdd = law.acceleration(Q, inp)
        assert rel(Q.H_Mm @ qdd + Q.dH_Mm_qd, gains.G_M * Q.qd_M) < 1e-9


def test_rmc_end_effector_task_is_exact_only_where_the_projection_allows(evaluator):
    """The printed n_Mm uses J_m^+, not (J_m N_H)^+: the EE error is J_m N_H J_m^+ - U."""
    law = ReactionlessMotionControl(Gains())
    ee_residuals = []
    for Q, inp in cases(evaluator, n=3):
        qdd = law.acceleration(Q, inp)
        ee_residuals.append(rel(Q.J_m @ qdd + Q.dJ_qd, inp.ee_acceleration_ref))
        H_pinv = np.linalg.pinv(Q.H_Mm)
        N_H = np.eye(9) - H_pinv @ Q.H_Mm
        task = inp.ee_acceleration_ref - Q.dJ_qd + Q.J_m @ H_pinv @ Q.dH_Mm_qd
        expected = Q.J_m @ (H_pinv @ (Gains().G_M * Q.qd_M - Q.dH_Mm_qd))
        expected = expected + Q.J_m @ N_H @ np.linalg.pinv(Q.J_m) @ task
        np.testing.assert_allclose(Q.J_m @ qdd, expected, atol=1e-9)
    assert max(ee_residuals) > 1e-3  # the printed (24) does not enforce the EE task exactly


def test_mcc_enforces_its_eight_constraints(evaluator):
    gains = Gains()
    law = MomentumConservationControl(gains)
    for Q, inp in cases(evaluator):
        qdd = law.acceleration(Q, inp)
        assert rel(Q.J_m @ qdd + Q.dJ_qd, inp.ee_acceleration_ref) < 1e-9
        w_ref = gains.G_m * (inp.momentum_hold[1:] - Q.p_m[1:])  # eq. (20) [N]
        assert rel(Q.H_bm[1:] @ qdd + Q.dH_bm_qd[1:], w_ref) < 1e-9


def test_mcc_needs_the_held_momentum(evaluator):
    Q, _ = next(cases(evaluator, n=1))
    with pytest.raises(ValueError, match="momentum_hold"):
        MomentumConservationControl(Gains()).acceleration(Q, LawInput(np.zeros(6)))


@pytest.mark.parametrize("sign", ["damping", "printed"])
def test_torque_realises_the_reference_acceleration_on_the_mini_rows(evaluator, sign):
    """Lower rows of (17) with qdd_M = 0: H_m qdd + D_m qd + c_m = tau + D_mc' qd."""
    gains = Gains(D_mc_sign=sign)
    law = VibrationSuppressionControl(gains)
    model = evaluator.model
    data = model.createData()
    for Q, inp in cases(evaluator, n=3):
        qdd, tau = law(Q, inp)
        a = np.concatenate([np.zeros(3), qdd])
        rows = pin.rnea(model, data, Q.q, Q.v, a)[3:] + gains.D_m * Q.qd_m  # plant needs this
        expected_extra = (-1.0 if sign == "damping" else 1.0) * gains.D_mc * Q.qd_m
        np.testing.assert_allclose(tau - rows, expected_extra, atol=1e-8)


def test_ee_reference_is_the_feedforward_on_the_path(evaluator):
    """Eq. (12) with zero error returns dV_e^d, and K_p acts on [dp; log3(R_d R^T)]."""
    gains = Gains()
    Q = evaluator.evaluate(np.full(12, 0.3), np.zeros(12))
    acc = np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    on_path = Reference(Q.ee_position, Q.ee_rotation, np.zeros(6), acc, 0.5)
    np.testing.assert_allclose(ee_reference_acceleration(Q, on_path, gains), acc, atol=1e-12)
    R_d = pin.exp3(np.array([0.0, 0.0, 0.01])) @ Q.ee_rotation
    off = Reference(Q.ee_position + np.array([0.001, 0, 0]), R_d, np.zeros(6), np.zeros(6), 0.5)
    expected = gains.K_p * np.array([0.001, 0, 0, 0, 0, 0.01])
    np.testing.assert_allclose(ee_reference_acceleration(Q, off, gains), expected, atol=1e-10)
