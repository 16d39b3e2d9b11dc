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


# -- the null-space forms (docs/controller.md, "The null-space forms") ---------------------


def test_restricted_vsc_meets_the_end_effector_and_the_vibration_constraint_22(evaluator):
    """N_J (H_Mm N_J)^+, task priority: both constraints hold exactly where det A != 0."""
    gains = Gains()
    law = VibrationSuppressionControl(gains, null_space="restricted")
    for Q, inp in cases(evaluator):
        assert abs(np.linalg.det(np.vstack([Q.J_m, Q.H_Mm]))) > 1e-6  # generic state
        qdd = law.acceleration(Q, inp)
        assert rel(Q.J_m @ qdd + Q.dJ_qd, inp.ee_acceleration_ref) < 1e-9
        assert rel(Q.H_Mm @ qdd + Q.dH_Mm_qd, gains.G_M * Q.qd_M) < 1e-9


def test_restricted_printed_vsc_meets_22_for_the_null_space_motion(evaluator):
    """N_J (H_Mm N_J)^+ with the printed bracket of (27): the end-effector constraint, and
    (22) for qdd - J_m^+ dV_e^ref, the motion with J_m qdd + dJ qd = 0; the reaction of the
    commanded acceleration, H_Mm J_m^+ dV_e^ref, is what is left of (22)."""
    gains = Gains()
    law = VibrationSuppressionControl(gains, null_space="restricted_printed")
    for Q, inp in cases(evaluator):
        qdd = law.acceleration(Q, inp)
        assert rel(Q.J_m @ qdd + Q.dJ_qd, inp.ee_acceleration_ref) < 1e-9
        null_motion = qdd - np.linalg.pinv(Q.J_m) @ inp.ee_acceleration_ref
        assert np.linalg.norm(Q.J_m @ null_motion + Q.dJ_qd) < 1e-9 * np.linalg.norm(Q.dJ_qd)
        assert rel(Q.H_Mm @ null_motion + Q.dH_Mm_qd, gains.G_M * Q.qd_M) < 1e-9
        left = Q.H_Mm @ qdd + Q.dH_Mm_qd - gains.G_M * Q.qd_M
        assert rel(left, Q.H_Mm @ np.linalg.pinv(Q.J_m) @ inp.ee_acceleration_ref) < 1e-8


def test_printed_vsc_meets_22_only_through_its_projection(evaluator):
    """The printed (27) meets the end-effector constraint (above) but (22) only as far as
    H_Mm N_J H_Mm^+ ~ U: its H_Mm qdd is exactly what that projection gives."""
    gains = Gains()
    law = VibrationSuppressionControl(gains)
    assert law.null_space == "printed"
    residuals = []
    for Q, inp in cases(evaluator):
        qdd = law.acceleration(Q, inp)
        J_pinv = np.linalg.pinv(Q.J_m)
        N_J = np.eye(9) - J_pinv @ Q.J_m
        primary = J_pinv @ (inp.ee_acceleration_ref - Q.dJ_qd)
        w = gains.G_M * Q.qd_M - Q.dH_Mm_qd
        expected = Q.H_Mm @ primary + Q.H_Mm @ N_J @ np.linalg.pinv(Q.H_Mm) @ (
            w + Q.H_Mm @ J_pinv @ Q.dJ_qd
        )
        assert rel(Q.H_Mm @ qdd, expected) < 1e-8
        residuals.append(rel(Q.H_Mm @ qdd + Q.dH_Mm_qd, gains.G_M * Q.qd_M))
    assert min(residuals) > 1e-3  # (22) is not met


def test_restricted_rmc_meets_22_and_the_end_effector_constraint(evaluator):
    """N_H (J_m N_H)^+, task priority: both constraints hold exactly where det A != 0."""
    gains = Gains()
    law = ReactionlessMotionControl(gains, null_space="restricted")
    for Q, inp in cases(evaluator):
        qdd = law.acceleration(Q, inp)
        assert rel(Q.H_Mm @ qdd + Q.dH_Mm_qd, gains.G_M * Q.qd_M) < 1e-9
        assert rel(Q.J_m @ qdd + Q.dJ_qd, inp.ee_acceleration_ref) < 1e-9


def test_restricted_printed_rmc_meets_the_papers_two_constraints_for_the_reactionless_part(
    evaluator,
):
    """N_H (J_m N_H)^+ with the printed bracket of (24): (22) exactly, and for
    qdd - H_Mm^+ G_M qd_M both constraints the paper states for rmc, H_Mm qdd + dH_Mm qd_m
    = 0 and J_m qdd + dJ qd = dV_e^ref; the damping term moves the end effector by
    J_m H_Mm^+ G_M qd_M."""
    gains = Gains()
    law = ReactionlessMotionControl(gains, null_space="restricted_printed")
    for Q, inp in cases(evaluator):
        qdd = law.acceleration(Q, inp)
        assert rel(Q.H_Mm @ qdd + Q.dH_Mm_qd, gains.G_M * Q.qd_M) < 1e-9
        damping = np.linalg.pinv(Q.H_Mm) @ (gains.G_M * Q.qd_M)
        reactionless = qdd - damping
        assert np.linalg.norm(Q.H_Mm @ reactionless + Q.dH_Mm_qd) < 1e-9 * np.linalg.norm(
            Q.dH_Mm_qd
        )
        assert rel(Q.J_m @ reactionless + Q.dJ_qd, inp.ee_acceleration_ref) < 1e-9
        assert rel(Q.J_m @ qdd + Q.dJ_qd - inp.ee_acceleration_ref, Q.J_m @ damping) < 1e-8


def test_null_space_form_is_validated(evaluator):
    with pytest.raises(ValueError, match="null_space: 'exact' is not one of printed, restricted"):
        VibrationSuppressionControl(Gains(), null_space="exact")


def test_restricted_vsc_and_rmc_are_one_law_where_det_a_is_non_zero(evaluator):
    """Both task-priority forms meet the same nine equations, [J_m; H_Mm] qdd = [a; w]; with
    det A != 0 that system has one solution, so the priority order no longer matters. The
    restricted_printed forms differ (they leave different terms of (22) or of the end-effector
    constraint)."""
    gains = Gains()
    vsc = VibrationSuppressionControl(gains, "restricted")
    rmc = ReactionlessMotionControl(gains, "restricted")
    vsc_p = VibrationSuppressionControl(gains, "restricted_printed")
    rmc_p = ReactionlessMotionControl(gains, "restricted_printed")
    for Q, inp in cases(evaluator):
        A = np.vstack([Q.J_m, Q.H_Mm])
        b = np.concatenate([inp.ee_acceleration_ref - Q.dJ_qd, gains.G_M * Q.qd_M - Q.dH_Mm_qd])
        exact = np.linalg.solve(A, b)
        assert rel(vsc.acceleration(Q, inp), exact) < 1e-8
        assert rel(rmc.acceleration(Q, inp), exact) < 1e-8
        assert rel(vsc_p.acceleration(Q, inp), rmc_p.acceleration(Q, inp)) > 1e-3


def crossing(evaluator, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A state q* on a straight segment of joint space where det [J_m; H_Mm] changes sign
    (bisected to round-off) and the unit direction of that segment."""
    rng = np.random.default_rng(seed)

    def det_a(q):
        Q = evaluator.evaluate(q, np.zeros(12))
        return np.linalg.det(np.vstack([Q.J_m, Q.H_Mm]))

    while True:
        qa = rng.uniform(-np.pi, np.pi, 12)
        qb = qa + rng.normal(0.0, 0.3, 12)
        if det_a(qa) * det_a(qb) < 0.0:
            break
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if det_a(qa + mid * (qb - qa)) * det_a(qa) > 0.0:
            lo = mid
        else:
            hi = mid
    d = (qb - qa) / np.linalg.norm(qb - qa)
    return qa + lo * (qb - qa), d


def test_restricted_forms_are_singular_where_det_a_vanishes_and_the_printed_are_not(evaluator):
    """The paper: vsc and rmc are singular at det [J_m; H_Mm] = 0 (J_m healthy). Only the
    restricted forms are: |qdd| grows as 1/distance approaching the crossing, while the
    printed forms and mcc (A_x = [J_m; H_bm,yz] holds no det A) stay bounded."""
    gains = Gains()
    q_star, d = crossing(evaluator)
    rng = np.random.default_rng(1)
    v = rng.uniform(-0.05, 0.05, 12)
    inp = LawInput(ee_acceleration_ref=rng.normal(size=6) * 0.1, momentum_hold=np.zeros(3))
    laws = {
        f"{law.name} {form}": law
        for form in ("printed", "restricted", "restricted_printed")
        for law in (
            VibrationSuppressionControl(gains, form),
            ReactionlessMotionControl(gains, form),
        )
    }
    laws["mcc"] = MomentumConservationControl(gains)
    norms: dict[str, list[float]] = {name: [] for name in laws}
    for delta in (1e-2, 1e-4, 1e-6):
        Q = evaluator.evaluate(q_star + delta * d, v)
        s = np.linalg.svd(Q.J_m, compute_uv=False)
        assert s[-1] / s[0] > 1e-3  # no kinematic singularity nearby
        for name, law in laws.items():
            norms[name].append(float(np.linalg.norm(law.acceleration(Q, inp))))
    for name, n in norms.items():
        if "restricted" in name:
            assert n[1] > 30.0 * n[0] and n[2] > 30.0 * n[1], (name, n)  # ~ 1/delta
        else:
            assert max(n) < 2.0 * min(n), (name, n)  # continuous through det A = 0
