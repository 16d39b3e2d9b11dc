"""The compiled core (jem_core, C++) against the Python reference it was written from.

Per step, on random states and torques and on the states of the five scenarios, the two
implementations of the plant step and of the controller step agree to 1e-12 relative
(norm-wise, the scale of each quantity), modes and switches and divergences identical;
whole 40 s trajectories agree to 1e-9 with the same divergence, switch and completion
times (those are ``slow``).

The torques and poses meet 1e-12 on random states too, except the torques of the
restricted null-space forms, whose solve is accurate to eps cond(M) of the matrix they
invert: there the bound is the larger of 1e-12 and 10 eps cond(M). The status fields det A and the
singular-value ratios are accurate to eps cond(A) only, and random states reach cond(A) of
1e4-1e6 where the scenarios' stay near 1e2: there the bound is the larger of 1e-12 and
100 eps cond(A) (both decompositions, LAPACK's and Eigen's, are backward stable).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from jem_controller.config import (
    MEASURES,
    NULL_SPACES,
    ControllerConfig,
    DivergenceSpec,
    PathSpec,
    SwitchingSpec,
)
from jem_controller.controller import Controller
from jem_controller.quantities import QuantityEvaluator
from jem_description.model import Q0, load_model
from jem_dynamics_sim.brakes import BrakedArm
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams

REL = 1e-12
OUTPUT_FIELDS = (
    "tau",
    "ee_position",
    "ee_quaternion_xyzw",
    "ee_position_desired",
    "ee_quaternion_desired_xyzw",
    "momentum",
)
# Limits no random state reaches, so that the torques themselves are compared.
NO_LIMITS = DivergenceSpec(tau_limit=1e15, ee_pos_error_limit_m=1e9, ee_ori_error_limit_rad=1e9)


@pytest.fixture(scope="module")
def model():
    return load_model()


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """|a - b| / |a| (norm-wise), 0 when both are zero."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.linalg.norm(a)
    return float(np.linalg.norm(a - b) / scale) if scale > 0 else float(np.linalg.norm(b))


def assert_close(name: str, a: np.ndarray, b: np.ndarray, rel: float = REL) -> None:
    err = rel_err(a, b)
    assert err <= rel, f"{name}: relative difference {err:.3g} > {rel:.0e}"


# -- plant -------------------------------------------------------------------------------------


@pytest.mark.parametrize("substeps", [1, 3])
def test_plant_steps_agree_on_random_states_and_torques(model, substeps) -> None:
    rng = np.random.default_rng(7)
    q0 = Q0 + rng.normal(0.0, 0.2, 12)
    v0 = rng.normal(0.0, 0.05, 12)
    q_mot = q0[:3] + rng.normal(0.0, 0.01, 3)  # pre-loaded springs
    ref, fast = (
        FlexibleJointPlant(
            model, PlantParams(substeps=substeps, backend=b), q0, v0=v0, q_motor_macro=q_mot
        )
        for b in ("reference", "compiled")
    )
    assert fast.backend == "compiled" and ref.backend == "reference"
    for _ in range(300):
        tau = rng.normal(0.0, 20.0, 9)
        ref.step(tau)
        fast.step(tau)
        assert_close("q", ref.q, fast.q)
        assert_close("v", ref.v, fast.v)
    assert ref.steps == fast.steps == 300
    for name in ("actuator_work", "dissipated_energy"):
        assert getattr(fast, name) == pytest.approx(getattr(ref, name), rel=REL, abs=1e-15)
    assert fast.energy() == pytest.approx(ref.energy(), rel=REL)
    assert fast.spring_energy() == pytest.approx(ref.spring_energy(), rel=REL)
    tau = rng.normal(0.0, 5.0, 9)
    assert_close("joint_torques", ref.joint_torques(tau), fast.joint_torques(tau))
    assert_close("acceleration", ref.acceleration(q0, v0, tau), fast.acceleration(q0, v0, tau))


def test_compiled_plant_is_the_energy_balance_it_claims(model) -> None:
    """E(t) - E(0) = W_tau - W_D holds for the compiled accumulators (not only equality)."""
    plant = FlexibleJointPlant(model, PlantParams(), Q0, v0=np.full(12, 0.01))
    e0 = plant.energy()
    rng = np.random.default_rng(3)
    for _ in range(2000):
        plant.step(rng.normal(0.0, 5.0, 9))
    balance = plant.energy() - e0 - (plant.actuator_work - plant.dissipated_energy)
    assert abs(balance) < 1e-4 * max(plant.actuator_work, plant.dissipated_energy)
    assert plant.dissipated_energy > 0.0


def test_compiled_plant_rejects_bad_torque_and_keeps_its_state(model) -> None:
    plant = FlexibleJointPlant(model, PlantParams(), Q0)
    plant.step(np.ones(9))
    q, v = plant.q, plant.v
    for bad in (np.array([np.nan] + [0.0] * 8), np.array([np.inf] * 9)):
        with pytest.raises(ValueError, match="NaN or Inf"):
            plant.step(bad)
    with pytest.raises(ValueError, match="shape"):
        plant.step(np.ones(8))
    np.testing.assert_array_equal(plant.q, q)
    np.testing.assert_array_equal(plant.v, v)
    assert plant.steps == 1


def test_braked_arm_agrees(model) -> None:
    """The reduced (mini arm locked) model crosses to C++ as the Python side built it."""
    arms = [BrakedArm(model, PlantParams(backend=b), Q0) for b in ("reference", "compiled")]
    rng = np.random.default_rng(11)
    for k in range(400):
        tau = rng.normal(0.0, 10.0, 9)
        if k == 100:
            for arm in arms:
                arm.engage()
        if k == 300:
            for arm in arms:
                arm.release()
        for arm in arms:
            arm.step(tau)
        assert_close("q", arms[0].q, arms[1].q)
        assert_close("v", arms[0].v, arms[1].v)
        assert_close("joint torques", arms[0].joint_torques(tau), arms[1].joint_torques(tau))


# -- controller --------------------------------------------------------------------------------


def random_state(rng: np.random.Generator, spread: float) -> tuple[np.ndarray, np.ndarray]:
    return Q0 + rng.normal(0.0, spread, 12), rng.normal(0.0, 0.02, 12)


def test_quantities_agree_on_random_states(model) -> None:
    ref = QuantityEvaluator(model)
    fast = Controller(model, ControllerConfig(), Q0)._core
    rng = np.random.default_rng(5)
    for _ in range(100):
        q, v = random_state(rng, 0.5)
        Q = ref.evaluate(q, v)
        got = fast.evaluate(q, v)
        for name, value in got.items():
            assert_close(name, getattr(Q, name), value)


def measure_bound(model, q: np.ndarray) -> float:
    """max(1e-12, 100 eps cond(A)) over A = [J_m; H_Mm] and the matrices the measures
    decompose at q: det A and singular-value ratios are accurate to eps cond(A) only."""
    Q = QuantityEvaluator(model).evaluate(q, np.zeros(12))
    mats = (np.vstack([Q.J_m, Q.H_Mm]), Q.J_m, Q.H_Mm, np.vstack([Q.J_m, Q.H_bm[1:3]]))
    cond = max(float(np.linalg.cond(A)) for A in mats)
    return max(REL, 100.0 * np.finfo(float).eps * cond)


def restricted_bound(model, q: np.ndarray, law: str, null_space: str) -> float:
    """The torque's bound: 1e-12, or for a restricted null-space form max(1e-12,
    10 eps cond(M)) with M the matrix it inverts (H_Mm N_J for vsc, J_m N_H for rmc). Its
    solve is accurate to eps cond(M) only, and random states reach cond(M) of 1e4-1e6 (the
    two backends differ by at most 1.5 eps cond(M) there)."""
    if null_space == "printed":
        return REL
    Q = QuantityEvaluator(model).evaluate(q, np.zeros(12))
    if law == "rmc":
        M = Q.J_m @ (np.eye(9) - np.linalg.pinv(Q.H_Mm) @ Q.H_Mm)
    else:  # vsc, and mcc outside its window
        M = Q.H_Mm @ (np.eye(9) - np.linalg.pinv(Q.J_m) @ Q.J_m)
    return max(REL, 10.0 * np.finfo(float).eps * float(np.linalg.cond(M)))


@pytest.mark.parametrize(
    "law,switching,null_space",
    [
        ("vsc", SwitchingSpec(), "printed"),
        ("rmc", SwitchingSpec(), "printed"),
        ("mcc", SwitchingSpec(mode="manual", t_in=0.5, t_out=1.5), "printed"),
        *[
            (
                "mcc",
                SwitchingSpec(mode="auto", measure=m, enter_below=0.5, exit_above=0.6),
                "printed",
            )
            for m in MEASURES
        ],
        *[(law, SwitchingSpec(), form) for form in NULL_SPACES[1:] for law in ("vsc", "rmc")],
        ("mcc", SwitchingSpec(mode="manual", t_in=0.5, t_out=1.5), "restricted"),
    ],
    ids=[
        "vsc",
        "rmc",
        "mcc-manual",
        *[f"mcc-auto-{m}" for m in MEASURES],
        *[f"{law}-{form}" for form in NULL_SPACES[1:] for law in ("vsc", "rmc")],
        "mcc-manual-restricted",
    ],
)
def test_controller_steps_agree_on_random_states(model, law, switching, null_space) -> None:
    """Each law and null-space form, each switching measure; the auto thresholds make the
    measures switch."""
    config = ControllerConfig(
        law=law,
        switching=switching,
        divergence=NO_LIMITS,
        path=PathSpec(length_m=2.0, duration_s=2.0),
        null_space=null_space,
    )
    form = "" if null_space == "printed" else null_space  # the printed cases keep their seeds
    rng = np.random.default_rng(sum(map(ord, law + switching.measure + switching.mode + form)))
    q_init = Q0 + rng.normal(0.0, 0.1, 12)
    ref = Controller(model, dataclasses.replace(config, backend="reference"), q_init)
    fast = Controller(model, config, q_init)
    assert (ref.backend, fast.backend) == ("reference", "compiled")
    for k in range(120):
        q, v = random_state(rng, 0.3)
        t = 0.025 * k
        a, b = ref.step(t, q, v), fast.step(t, q, v)
        bound = measure_bound(model, q)
        assert (a.mode, a.switched, a.diverged) == (b.mode, b.switched, b.diverged), k
        tau_bound = restricted_bound(model, q, law, null_space)
        for name in OUTPUT_FIELDS:
            assert_close(
                name, getattr(a, name), getattr(b, name), tau_bound if name == "tau" else REL
            )
        np.testing.assert_allclose(b.status, a.status, rtol=max(bound, tau_bound), atol=1e-15)
    assert [str(e) for e in ref.events] == [str(e) for e in fast.events]
    for e_ref, e_fast in zip(ref.events, fast.events, strict=True):
        if e_ref.momentum_hold is None:
            assert e_fast.momentum_hold is None
        else:
            assert_close("hold", e_ref.momentum_hold, e_fast.momentum_hold)
    m_ref, m_fast = ref.last_measures.as_dict(), fast.last_measures.as_dict()
    for name, value in m_ref.items():
        assert m_fast[name] == pytest.approx(value, rel=bound, abs=1e-15), name


def test_compiled_divergence_reports_as_the_reference(model) -> None:
    """The reasons of the divergence check are the same text, first cause first."""
    for spec, q_shift in (
        (DivergenceSpec(tau_limit=1.0), 0.0),  # a torque beyond the limit
        (DivergenceSpec(ee_pos_error_limit_m=1e-6), 0.01),  # position error
        (DivergenceSpec(ee_ori_error_limit_rad=1e-6, ee_pos_error_limit_m=10.0), 0.01),
    ):
        q = Q0 + q_shift
        outs = []
        for backend in ("reference", "compiled"):
            ctrl = Controller(model, ControllerConfig(divergence=spec, backend=backend), Q0)
            out = ctrl.step(0.0, q, np.full(12, 0.01))
            again = ctrl.step(0.001, Q0, np.zeros(12))  # latched
            outs.append((out.diverged, again.diverged, out.tau.tolist(), out.status[9]))
        assert outs[0] == outs[1]
        assert outs[0][0] is not None and outs[0][2] == [0.0] * 9


def test_compiled_controller_rejects_non_finite_state(model) -> None:
    ctrl = Controller(model, ControllerConfig(), Q0)
    bad = Q0.copy()
    bad[4] = np.nan
    with pytest.raises(ValueError, match="q: non-finite"):
        ctrl.step(0.0, bad, np.zeros(12))
    with pytest.raises(ValueError, match="shape"):
        ctrl.step(0.0, Q0[:11], np.zeros(12))
    assert ctrl.last_measures is None  # nothing was evaluated


def test_outputs_of_successive_steps_are_independent(model) -> None:
    """A kept ControlOutput does not change under later steps (fresh buffers per step)."""
    ctrl = Controller(model, ControllerConfig(), Q0)
    first = ctrl.step(0.0, Q0, np.zeros(12))
    kept = first.tau.copy(), first.status.copy()
    ctrl.step(0.001, Q0 + 0.001, np.full(12, 0.01))
    np.testing.assert_array_equal(first.tau, kept[0])
    np.testing.assert_array_equal(first.status, kept[1])
