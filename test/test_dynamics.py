"""Flexible-joint plant (paper eq. 17): energy, identities of the rigid-body terms, RK4."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from jem_description.model import ACTIVE, PASSIVE, Q0, load_model
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams

NO_DAMPING = {"damping_macro": np.zeros(3), "damping_mini": np.zeros(9)}


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return load_model()


def _perturbed_state(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """q0 off the spring rest by up to 0.02 rad; velocities up to 0.02 rad/s on
    the macro joints and 0.5 rad/s on the mini arm, so the coupling terms work."""
    rng = np.random.default_rng(seed)
    q = Q0 + rng.uniform(-0.02, 0.02, 12)
    v = np.concatenate([rng.uniform(-0.02, 0.02, 3), rng.uniform(-0.5, 0.5, 9)])
    return q, v


def _random_states(model: pin.Model, n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform(-np.pi, np.pi, model.nq)
        v = rng.uniform(-1.0, 1.0, model.nv)
        yield q, v, rng


def _sym(M: np.ndarray) -> np.ndarray:
    """crba fills only the upper triangle."""
    return np.triu(M) + np.triu(M, 1).T


# -- energy -----------------------------------------------------------------------


def test_energy_is_conserved_without_dampers_over_40_s(model):
    """Kinetic + spring energy, no damping, no torque, 40 000 RK4 steps of 1 ms.

    Tolerance: largest relative drift < 2e-9 (measured 2.9e-10, E0 = 209 J; it is RK4's
    truncation error, which depends on the model and state: a variant model gave 5.7e-9).
    """
    q0, v0 = _perturbed_state()
    plant = FlexibleJointPlant(model, PlantParams(**NO_DAMPING), q0, v0, q_motor_macro=Q0[PASSIVE])
    E0 = plant.energy()
    assert plant.spring_energy() > 0.5  # the springs take part [J]
    tau = np.zeros(9)
    drift = 0.0
    for k in range(40_000):
        plant.step(tau)
        if k % 50 == 49:
            drift = max(drift, abs(plant.energy() - E0))
    assert plant.t == pytest.approx(40.0)
    assert drift / E0 < 2e-9
    assert plant.dissipated_energy == 0.0


def test_energy_drop_equals_dissipated_work(model):
    """With D_M, D_m of the paper: E(0) - E(T) = integral of qd^T D qd dt.

    Two checks over 10 s: the plant's own RK4-integrated dissipation matches
    the energy drop to 1e-8 relative (measured 1.3e-10: E is not an exact
    invariant of the RK4 map); an independent trapezoid rule on the 1 ms
    samples of qd^T D qd matches to 1e-5 relative (measured 7e-7, its O(dt^2)
    error on the ~10 ms decay of the light SFA joints).
    """
    q0, v0 = _perturbed_state(seed=1)
    params = PlantParams()
    plant = FlexibleJointPlant(model, params, q0, v0, q_motor_macro=Q0[PASSIVE])
    D = np.concatenate([params.damping_macro, params.damping_mini])
    E0 = plant.energy()
    tau = np.zeros(9)
    power = [float(v0 @ (D * v0))]
    for _ in range(10_000):
        plant.step(tau)
        v = plant.v
        power.append(float(v @ (D * v)))  # [W]
    drop = E0 - plant.energy()
    assert drop > 0.3 * E0  # the dampers did real work
    assert plant.dissipated_energy == pytest.approx(drop, rel=1e-8)
    trapezoid = params.dt * (sum(power) - 0.5 * (power[0] + power[-1]))  # [J]
    assert trapezoid == pytest.approx(drop, rel=1e-5)


def test_energy_balance_with_torque(model):
    """E(T) - E(0) = W_tau - W_D with a constant torque on joints 4-12."""
    q0, v0 = _perturbed_state(seed=2)
    plant = FlexibleJointPlant(model, PlantParams(), q0, v0, q_motor_macro=Q0[PASSIVE])
    E0 = plant.energy()
    tau = np.random.default_rng(2).uniform(-20.0, 20.0, 9)  # [N m]
    for _ in range(2_000):
        plant.step(tau)
    assert abs(plant.actuator_work) > 1.0
    balance = plant.energy() - E0 - (plant.actuator_work - plant.dissipated_energy)
    assert abs(balance) < 1e-9 * (abs(plant.actuator_work) + E0)


# -- rigid-body identities ---------------------------------------------------------


def test_dM_dt_equals_C_plus_C_transpose(model):
    """d/dt M(q) along qd (central differences of crba) = C + C^T (computeCoriolisMatrix)."""
    data = model.createData()
    eps = 1e-6  # [s]
    for q, v, _ in _random_states(model, 10, seed=3):
        dM = _sym(pin.crba(model, data, q + eps * v)) - _sym(pin.crba(model, data, q - eps * v))
        dM /= 2.0 * eps
        C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        scale = np.abs(dM).max()
        # central differences: O(eps^2) truncation, O(1e-16/eps) rounding (measured 1.7e-9)
        assert np.abs(dM - (C + C.T)).max() < 1e-7 * scale


def test_C_qd_equals_nonlinear_effects(model):
    data = model.createData()
    for q, v, _ in _random_states(model, 10, seed=4):
        C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        nle = pin.nonLinearEffects(model, data, q, v)  # gravity is zero
        assert np.allclose(C @ v, nle, rtol=0.0, atol=1e-10 * max(1.0, np.abs(nle).max()))


def test_forward_and_inverse_dynamics_are_mutual_inverses(model):
    """rnea(q, v, aba(q, v, tau)) = tau and aba(q, v, rnea(q, v, a)) = a."""
    data = model.createData()
    for q, v, rng in _random_states(model, 20, seed=5):
        tau = rng.uniform(-500.0, 500.0, 12)  # [N m]
        a = pin.aba(model, data, q, v, tau)
        assert np.allclose(pin.rnea(model, data, q, v, a), tau, rtol=0.0, atol=1e-9 * 500.0)
        a2 = rng.uniform(-1.0, 1.0, 12)  # [rad/s^2]
        tau2 = pin.rnea(model, data, q, v, a2)
        assert np.allclose(pin.aba(model, data, q, v, tau2), a2, rtol=0.0, atol=1e-9)


def test_plant_acceleration_satisfies_equation_17(model):
    """M qdd + C qd + D qd + K (q - q_mot) = [0; tau] for the plant's qdd."""
    data = model.createData()
    params = PlantParams()
    K = np.concatenate([params.stiffness, np.zeros(9)])
    D = np.concatenate([params.damping_macro, params.damping_mini])
    for q, v, rng in _random_states(model, 10, seed=6):
        q_mot = q[PASSIVE] + rng.uniform(-0.05, 0.05, 3)
        plant = FlexibleJointPlant(model, params, q, v, q_motor_macro=q_mot)
        tau = rng.uniform(-100.0, 100.0, 9)
        a = plant.acceleration(q, v, tau)
        M = _sym(pin.crba(model, data, q))
        lhs = M @ a + pin.nonLinearEffects(model, data, q, v) + D * v
        lhs += K * (q - np.concatenate([q_mot, q[ACTIVE]]))
        rhs = np.concatenate([np.zeros(3), tau])
        assert np.allclose(lhs, rhs, rtol=0.0, atol=1e-8)
        # The measured joint torque is the right-hand side minus the joint's damping
        # on 1-3 (spring + damper torque), the command on 4-12.
        jt = plant.joint_torques(tau)
        assert np.allclose(jt[ACTIVE], tau)
        assert np.allclose(
            jt[PASSIVE], -K[PASSIVE] * (q[PASSIVE] - q_mot) - D[PASSIVE] * v[PASSIVE]
        )


# -- integrator ------------------------------------------------------------------------


def test_rk4_converges_at_fourth_order(model):
    """Halving the sub-step divides the error by about 2^4 = 16."""
    q0, v0 = _perturbed_state(seed=7)
    tau = np.random.default_rng(7).uniform(-20.0, 20.0, 9)

    def run(substeps: int) -> np.ndarray:
        plant = FlexibleJointPlant(model, PlantParams(dt=0.01, substeps=substeps), q0, v0, Q0[:3])
        for _ in range(100):  # 1 s
            plant.step(tau)
        return np.concatenate([plant.q, plant.v])

    ref = run(64)
    errors = [np.abs(run(s) - ref).max() for s in (1, 2, 4)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.5) & (orders < 4.6)), orders


def test_substeps_change_nothing_but_accuracy(model):
    q0, v0 = _perturbed_state(seed=8)
    a = FlexibleJointPlant(model, PlantParams(), q0, v0, Q0[:3])
    b = FlexibleJointPlant(model, PlantParams(substeps=4), q0, v0, Q0[:3])
    tau = np.full(9, 5.0)
    for _ in range(200):
        a.step(tau)
        b.step(tau)
    assert a.t == b.t == pytest.approx(0.2)
    assert np.allclose(a.q, b.q, atol=1e-10)
    assert not np.array_equal(a.q, b.q)


def test_springs_hold_the_motor_angle_at_rest(model):
    """Started at rest on the motor angle with no torque, nothing moves."""
    plant = FlexibleJointPlant(model, PlantParams(), Q0)
    for _ in range(100):
        plant.step(np.zeros(9))
    assert np.array_equal(plant.q, Q0)
    assert np.array_equal(plant.v, np.zeros(12))
    assert np.array_equal(plant.q_motor, Q0)
    assert plant.steps == 100


def test_state_accessors_return_copies(model):
    plant = FlexibleJointPlant(model, PlantParams(), Q0)
    plant.q[0] = 1.0
    plant.v[0] = 1.0
    assert plant.q[0] == Q0[0]
    assert plant.v[0] == 0.0


# -- bad input -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "tau, words",
    [
        (np.zeros(8), "shape"),
        (np.zeros(12), "shape"),
        (1.0, "shape"),
        (np.array([np.nan] + [0.0] * 8), "NaN"),
        (np.array([np.inf] + [0.0] * 8), "Inf"),
    ],
)
def test_bad_torque_is_refused_and_the_state_kept(model, tau, words):
    q0, v0 = _perturbed_state()
    plant = FlexibleJointPlant(model, PlantParams(), q0, v0)
    with pytest.raises(ValueError, match=words):
        plant.step(tau)
    assert np.array_equal(plant.q, q0)
    assert plant.steps == 0
    plant.step(np.zeros(9))  # still usable
    assert plant.steps == 1


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"stiffness": [8000, 8000]}, "stiffness"),
        ({"damping_macro": [10, -1, 10]}, "damping_macro"),
        ({"damping_mini": [np.nan] * 9}, "damping_mini"),
        ({"dt": 0.0}, "dt"),
        ({"substeps": 0}, "substeps"),
        ({"substeps": 1.5}, "substeps"),
        ({"torque_limit": [1.0] * 8}, "torque_limit"),
    ],
)
def test_bad_params_are_refused(kwargs, words):
    with pytest.raises(ValueError, match=words) as err:
        PlantParams(**kwargs)
    assert "\n" not in str(err.value)


def test_default_params_are_the_papers(model):
    p = PlantParams()
    assert np.array_equal(p.stiffness, [8000.0] * 3)
    assert np.array_equal(p.damping_macro, [10.0] * 3)
    assert np.array_equal(p.damping_mini, [10, 10, 10, 8, 8, 8, 8, 8, 8])
    assert p.dt == 1e-3 and p.substeps == 1
    assert np.array_equal(p.torque_limit, model.effortLimit[ACTIVE])
    assert np.array_equal(PlantParams.from_model(model).torque_limit, model.effortLimit[ACTIVE])


def test_bad_initial_state_is_refused(model):
    with pytest.raises(ValueError, match="q0"):
        FlexibleJointPlant(model, PlantParams(), np.zeros(11))
    with pytest.raises(ValueError, match="v0"):
        FlexibleJointPlant(model, PlantParams(), Q0, np.full(12, np.nan))
    with pytest.raises(ValueError, match="damping_mini"):
        FlexibleJointPlant(
            model, PlantParams(damping_mini=np.zeros(8), torque_limit=np.zeros(8)), Q0
        )


def test_params_compare_by_value():
    assert PlantParams() == PlantParams()
    assert hash(PlantParams()) == hash(PlantParams())
    assert PlantParams() != PlantParams(dt=2e-3)
    assert PlantParams() != PlantParams(stiffness=[8000, 8000, 8001])
