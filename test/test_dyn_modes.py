"""Small-motion frequencies of the macro arm with the mini arm locked.

The linearised analysis (eigenvalues of H_M^-1 K_M at q0) is compared with a
nonlinear simulation of the same Pinocchio model reduced to joints 1-3
(joints 4-12 locked at q0), integrated by the plant's own RK4.
"""

from __future__ import annotations

import numpy as np
import pytest

from jem_description.model import PASSIVE, Q0, load_model, lock_mini_arm
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams
from jem_dynamics_sim.modal import macro_modes

K_M = np.full(3, 8000.0)  # [N m/rad]


@pytest.fixture(scope="module")
def modes():
    return macro_modes(load_model(), Q0, K_M, damping=np.full(3, 10.0))


def _zero_crossing_frequency(t: np.ndarray, x: np.ndarray) -> float:
    """Frequency [Hz] from the interpolated zero crossings of ``x(t)``."""
    idx = np.nonzero(np.signbit(x[:-1]) != np.signbit(x[1:]))[0]
    tc = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    assert tc.size >= 4, "too few crossings"
    half_periods = np.diff(tc)
    return 1.0 / (2.0 * half_periods.mean())


def test_modes_are_where_the_model_notes_expect_them(modes):
    assert modes.frequency_hz == pytest.approx([0.08, 0.11, 0.19], abs=0.01)
    # D_M = 10 N m s/rad barely damps them: the vibrations ring for minutes.
    assert np.all(modes.damping_ratio < 1e-3)


def test_shapes_are_mass_normalised(modes):
    phi = modes.shapes
    assert np.allclose(phi.T @ modes.H_M @ phi, np.eye(3), atol=1e-12)
    omega2 = (2 * np.pi * modes.frequency_hz) ** 2
    assert np.allclose(phi.T @ np.diag(K_M) @ phi, np.diag(omega2), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_simulated_free_oscillation_matches_the_eigen_analysis(modes, k):
    """Start on mode k (0.1 mrad), no damping; the simulated frequency of the
    modal coordinate matches the linear one to 1e-4 (measured: 4e-6 or better)."""
    model = load_model()
    reduced = lock_mini_arm(model, Q0)
    params = PlantParams(
        stiffness=K_M,
        damping_macro=np.zeros(3),
        damping_mini=np.zeros(0),
        torque_limit=np.zeros(0),
        dt=0.01,  # [s]; omega dt < 0.013, RK4 phase error ~1e-10 per step
    )
    phi = modes.shapes[:, k]
    q0 = Q0[PASSIVE] + 1e-4 * phi / np.abs(phi).max()
    plant = FlexibleJointPlant(reduced, params, q0, q_motor_macro=Q0[PASSIVE])
    f_lin = modes.frequency_hz[k]
    n = int(3.0 / f_lin / params.dt)  # three periods
    t = np.arange(n + 1) * params.dt
    eta = np.empty(n + 1)  # modal coordinate phi^T H_M dq [kg^0.5 m]
    weights = phi @ modes.H_M
    no_torque = np.zeros(0)
    for i in range(n + 1):
        eta[i] = weights @ plant.deflection
        plant.step(no_torque)
    f_sim = _zero_crossing_frequency(t, eta)
    assert f_sim == pytest.approx(f_lin, rel=1e-4)
    # Started on a pure mode, the motion stays on it (no leakage to the others).
    others = [j for j in range(3) if j != k]
    assert (
        np.abs(modes.shapes[:, others].T @ modes.H_M @ plant.deflection).max()
        < 1e-3 * np.abs(eta).max()
    )
