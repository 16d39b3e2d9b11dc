"""Joint sensors: encoders (output side) and resolvers (motor side)."""

from __future__ import annotations

import numpy as np
import pytest

from jem_description.model import ACTIVE, PASSIVE, Q0, load_model
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams
from jem_dynamics_sim.sensors import Measurement, SensorParams, Sensors


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture
def plant(model) -> FlexibleJointPlant:
    """Deflected and moving, so that every channel carries information."""
    rng = np.random.default_rng(20)
    q0 = Q0 + rng.uniform(-0.01, 0.01, 12)
    v0 = rng.uniform(-0.05, 0.05, 12)
    p = FlexibleJointPlant(model, PlantParams(), q0, v0, q_motor_macro=Q0[PASSIVE])
    for _ in range(10):
        p.step(np.full(9, 3.0))
    return p


TAU = np.linspace(-9.0, 9.0, 9)  # [N m]


def test_default_sensors_report_the_exact_state(plant):
    m = Sensors().measure(plant, TAU)
    assert isinstance(m, Measurement)
    for arr in (m.output_position, m.output_velocity, m.motor_position, m.motor_velocity):
        assert arr.shape == (12,)
    assert np.array_equal(m.output_position, plant.q)
    assert np.array_equal(m.output_velocity, plant.v)
    # motor side: held angle and zero velocity on 1-3, rigid (= output) on 4-12
    assert np.array_equal(m.motor_position[PASSIVE], Q0[PASSIVE])
    assert np.array_equal(m.motor_velocity[PASSIVE], np.zeros(3))
    assert np.array_equal(m.motor_position[ACTIVE], plant.q[ACTIVE])
    assert np.array_equal(m.motor_velocity[ACTIVE], plant.v[ACTIVE])
    assert np.array_equal(m.joint_effort, plant.joint_torques(TAU))
    assert np.array_equal(m.joint_effort[ACTIVE], TAU)


def test_deflection_is_output_minus_motor_on_joints_1_to_3(plant):
    m = Sensors().measure(plant, TAU)
    assert np.array_equal(m.deflection, plant.q[PASSIVE] - Q0[PASSIVE])
    assert np.array_equal(m.deflection, plant.deflection)
    assert np.abs(m.deflection).max() > 1e-4  # the fixture is deflected [rad]
    # The spring torque the encoders imply is the effort reported on 1-3.
    spring = -8000.0 * m.deflection - 10.0 * m.output_velocity[PASSIVE]
    assert np.allclose(m.joint_effort[PASSIVE], spring, rtol=1e-12)


def test_measurement_does_not_alias_the_plant(plant):
    m = Sensors().measure(plant, TAU)
    m.output_position[:] = 0.0
    m.motor_position[:] = 0.0
    assert np.abs(plant.q).max() > 0.1


def test_quantisation(plant):
    res = 2.0 * np.pi / 2**20  # a 20-bit encoder [rad]
    m = Sensors(SensorParams(output_resolution_rad=res, motor_resolution_rad=4 * res)).measure(
        plant, TAU
    )
    counts = m.output_position / res
    assert np.allclose(counts, np.round(counts), rtol=0.0, atol=1e-6)
    assert np.abs(m.output_position - plant.q).max() <= 0.5 * res * (1 + 1e-9)
    assert not np.array_equal(m.output_position, plant.q)
    motor_counts = m.motor_position / (4 * res)
    assert np.allclose(motor_counts, np.round(motor_counts), rtol=0.0, atol=1e-6)
    assert np.array_equal(m.output_velocity, plant.v)  # velocities are not quantised


def test_noise_is_seeded_independent_and_of_the_stated_size(plant):
    params = SensorParams(output_noise_rad=1e-4, motor_noise_rad=2e-4, seed=7)
    a, b = Sensors(params), Sensors(params)
    samples = [a.measure(plant, TAU) for _ in range(400)]
    again = b.measure(plant, TAU)
    assert np.array_equal(again.output_position, samples[0].output_position)  # reproducible
    out = np.array([s.output_position - plant.q for s in samples])
    mot = np.array([s.motor_position - plant.q_motor for s in samples])
    assert np.std(out) == pytest.approx(1e-4, rel=0.05)
    assert np.std(mot) == pytest.approx(2e-4, rel=0.05)
    corr = np.corrcoef(out.ravel(), mot.ravel())[0, 1]
    assert abs(corr) < 0.05  # encoders and resolvers are independent
    other = Sensors(SensorParams(output_noise_rad=1e-4, seed=8)).measure(plant, TAU)
    assert not np.array_equal(other.output_position, samples[0].output_position)


@pytest.mark.parametrize(
    "kwargs", [{"output_resolution_rad": -1.0}, {"motor_noise_rad": float("nan")}]
)
def test_bad_sensor_params(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        SensorParams(**kwargs)
