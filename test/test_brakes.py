"""The plant's safe state (jem_dynamics_sim.brakes): braked j4-j12, flexible j1-j3."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from jem_description.model import Q0, load_model
from jem_dynamics_sim.brakes import BrakedArm
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams
from jem_dynamics_sim.sensors import Sensors


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return load_model()


def _moving_arm(model, params=None, steps=200) -> BrakedArm:
    """An arm driven for ``steps`` with a torque, so both sides move."""
    arm = BrakedArm(model, params or PlantParams.from_model(model), Q0)
    tau = np.linspace(-20.0, 20.0, 9)  # [N m]
    for _ in range(steps):
        arm.step(tau)
    return arm


def test_released_arm_is_the_plain_plant_bit_for_bit(model) -> None:
    params = PlantParams.from_model(model)
    arm = BrakedArm(model, params, Q0)
    plant = FlexibleJointPlant(model, params, Q0)
    tau = np.linspace(-5.0, 5.0, 9)
    for _ in range(50):
        arm.step(tau)
        plant.step(tau)
    assert arm.q.tobytes() == plant.q.tobytes() and arm.v.tobytes() == plant.v.tobytes()


def test_engaging_conserves_passive_momentum_and_loses_energy(model) -> None:
    arm = _moving_arm(model)
    q, v = arm.q, arm.v
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    p_before = M[:3] @ v  # generalised momentum of j1-j3 [kg m^2/s]
    e_before = 0.5 * v @ M @ v
    arm.engage()
    v_after = arm.v
    assert np.all(v_after[3:] == 0.0) and arm.q.tobytes() == q.tobytes()
    np.testing.assert_allclose(M[:3] @ v_after, p_before, rtol=1e-12, atol=1e-12)
    assert 0.5 * v_after @ M @ v_after < e_before  # the brakes absorb energy


def test_braked_arm_holds_j4_j12_and_keeps_the_springs(model) -> None:
    params = PlantParams.from_model(model, damping_macro=np.zeros(3))
    arm = _moving_arm(model, params)
    arm.engage()
    locked = arm.q[3:]
    kinetic = []
    for _ in range(500):
        arm.step(np.full(9, 50.0))  # commands are ignored while braked
        assert arm.q[3:].tobytes() == locked.tobytes()
        assert np.all(arm.v[3:] == 0.0)
        kinetic.append(arm.v[:3])
    # The flexible joints still oscillate on their springs (undamped here).
    swing = np.ptp(np.array(kinetic), axis=0)
    assert np.all(swing > 1e-6)


def test_brake_torque_is_what_keeps_the_mini_arm_still(model) -> None:
    arm = _moving_arm(model)
    arm.engage()
    for _ in range(5):
        arm.step(np.zeros(9))
    q, v = arm.q, arm.v
    tau_brake = arm.brake_torque()
    # Forward dynamics of the full arm with tau_brake on j4-j12 (plus the springs
    # and dampers of the plant) gives qdd_m = 0: the brakes exactly hold.
    params = arm.params
    full = FlexibleJointPlant(model, params, q, v0=v, q_motor_macro=arm.q_motor_macro)
    qdd = full.acceleration(q, v, tau_brake)  # qd_m = 0: no damper torque on j4-j12
    np.testing.assert_allclose(qdd[3:], 0.0, atol=1e-9)
    effort = Sensors().measure(arm, np.zeros(9)).joint_effort  # type: ignore[arg-type]
    np.testing.assert_allclose(effort[3:], tau_brake)


def test_release_continues_from_the_braked_state(model) -> None:
    arm = _moving_arm(model)
    arm.engage()
    for _ in range(20):
        arm.step(np.zeros(9))
    q, v = arm.q, arm.v
    arm.release()
    assert not arm.braked
    assert arm.q.tobytes() == q.tobytes() and arm.v.tobytes() == v.tobytes()
    arm.step(np.full(9, 10.0))
    assert np.any(arm.v[3:] != 0.0)  # torque control acts again
