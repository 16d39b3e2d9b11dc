"""Model quantities of the controller against finite differences and Pinocchio references."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from jem_controller.quantities import MINI, QuantityEvaluator, default_model

H = 1e-6  # finite-difference step along the motion [s]


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return default_model()


def random_states(n: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-np.pi, np.pi, 12), rng.uniform(-0.3, 0.3, 12)


def central(f, q, v):
    """d/dt f(q + t v) at t = 0 by a central difference."""
    return (f(q + H * v) - f(q - H * v)) / (2 * H)


def test_inertia_blocks_and_nonlinear_terms(model):
    ev = QuantityEvaluator(model)
    data = model.createData()
    for q, v in random_states(5):
        Q = ev.evaluate(q, v)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(Q.H_M, M[:3, :3], atol=1e-9)
        np.testing.assert_allclose(Q.H_Mm, M[:3, 3:], atol=1e-9)
        np.testing.assert_allclose(Q.H_m, M[3:, 3:], atol=1e-9)
        np.testing.assert_allclose(Q.H_m, Q.H_m.T, atol=1e-12)
        # c_m: inverse dynamics at zero acceleration (zero gravity), rows j4..j12.
        np.testing.assert_allclose(Q.c_m, pin.rnea(model, data, q, v, np.zeros(12))[3:], atol=1e-9)


def test_dH_Mm_qd_matches_finite_differences(model):
    ev = QuantityEvaluator(model)
    for q, v in random_states(5):
        Q = ev.evaluate(q, v)
        fd = central(lambda x, v=v: ev.evaluate(x, v).H_Mm, q, v) @ v[MINI]
        np.testing.assert_allclose(Q.dH_Mm_qd, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def test_ee_jacobian_and_drift_match_finite_differences(model):
    ev = QuantityEvaluator(model)
    data = model.createData()

    def full_jacobian(x):
        return pin.computeFrameJacobian(model, data, x, ev.tool_id, pin.LOCAL_WORLD_ALIGNED)

    for q, v in random_states(5):
        Q = ev.evaluate(q, v)
        # Linear rows: time derivative of the tool position.
        dp = central(lambda x, v=v: ev.evaluate(x, v).ee_position, q, v)
        np.testing.assert_allclose(Q.ee_velocity[:3], dp, atol=1e-8)
        # Angular rows: the rotation rate, omega = vee(dR/dt R^T) in the inertial frame.
        dR = central(lambda x, v=v: ev.evaluate(x, v).ee_rotation, q, v)
        W = dR @ Q.ee_rotation.T
        np.testing.assert_allclose(Q.ee_velocity[3:], [W[2, 1], W[0, 2], W[1, 0]], atol=1e-8)
        np.testing.assert_allclose(Q.J_m, full_jacobian(q)[:, MINI], atol=1e-12)
        fd = central(full_jacobian, q, v) @ v
        np.testing.assert_allclose(Q.dJ_qd, fd, atol=1e-7 * max(1.0, np.abs(fd).max()))


def test_momentum_coupling_and_drift_match_finite_differences(model):
    ev = QuantityEvaluator(model)
    data = model.createData()
    root = ev.mini_root
    mass = sum(model.inertias[i].mass for i in range(root, model.njoints))

    def subtree_com(x):
        pin.centerOfMass(model, data, x, np.zeros(12), np.zeros(12), True)
        return data.oMi[root].act(data.com[root])  # Pinocchio keeps it in joint frame `root`

    for q, v in random_states(5):
        Q = ev.evaluate(q, v)
        # H_bm: mini-arm mass times the subtree-CoM Jacobian, columns j4..j12.
        J_fd = np.column_stack(
            [(subtree_com(q + H * e) - subtree_com(q - H * e)) / (2 * H) for e in np.eye(12)]
        )
        np.testing.assert_allclose(Q.H_bm, mass * J_fd[:, MINI], atol=1e-6)
        np.testing.assert_allclose(Q.p_m, Q.H_bm @ v[MINI], atol=1e-12)
        fd = central(lambda x, v=v: ev.evaluate(x, v).H_bm, q, v) @ v[MINI]
        np.testing.assert_allclose(Q.dH_bm_qd, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


def test_rejects_a_model_of_the_wrong_size():
    model = pin.buildSampleModelManipulator()  # 6 joints
    with pytest.raises(ValueError, match="expected 12"):
        QuantityEvaluator(model)
