"""The compiled core against the reference on the five scenarios, 40 s each (``slow``; two
at a time in worker processes), and on two runs of the public estimate with the restricted
null-space forms (they diverge within 0.2 s; not slow).

For each scenario file, three loops without ROS or bag, as the offline runner steps:

- the reference closed loop (Python plant, Python controller);
- the compiled controller fed the reference loop's states: per step, every output agrees
  with the reference controller's to 1e-12 relative to that output's scale in the run (its
  largest norm: a torque that is zero at rest carries round-off only), with the same mode,
  switch and divergence. Where the normalised det A (the status' switching measure) is
  below 1e-4, the laws invert a matrix that conditioned, which amplifies round-off by the
  inverse of the measure: there the difference is weighted by measure / 1e-4 (measured on
  the default model's Sim 1, which ends at det A = 0: 2.5e-14 up to 0.5 s before, 7.9e-11
  at its last step, measure 1e-7);
- the compiled closed loop (C++ plant, C++ controller): its trajectory agrees with the
  reference one to 1e-9 relative (to the run's largest |q| and |v|) at every step, and it
  diverges, switches and completes at the same steps. In a closed loop the ill-conditioned
  stretch is unstable and its round-off grows: a run that ends at its singularity is
  compared up to where the measure falls below 1e-4, and the two loops must then diverge
  within 10 steps of each other (the default model's Sim 1: compiled 9.225 s, reference
  9.230 s).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from helpers import PARAMS_DIR

from jem_bringup.runner.plant_setup import plant_setup
from jem_bringup.runner.scenario import load_scenario
from jem_controller.controller import Controller
from jem_controller.controller_params import build_config, resolve_values
from jem_dynamics_sim.brakes import BrakedArm
from jem_msgs_py import status

SCENARIOS = ("sim1", "sim2", "sim3", "sim4", "sim4_auto")
STEP_REL = 1e-12
CONDITIONED_MEASURE = 1e-4  # below it, round-off grows as 1 / measure (module docstring)
DIVERGENCE_STEPS = 10  # [steps] apart the two loops may end in the ill-conditioned stretch
TRAJECTORY_REL = 1e-9
FIELDS = (
    "tau",
    "status",
    "ee_position",
    "ee_quaternion_xyzw",
    "ee_position_desired",
    "ee_quaternion_desired_xyzw",
    "momentum",
)


def closed_loop(setup: Any, config: Any, backend: str, shadow: Any = None) -> dict[str, Any]:
    """Run the scenario with ``backend`` for plant and controller; states, outcome, switches.

    ``shadow(t, q, v, out)`` is called with every state and the controller's output.
    """
    plant_cfg = dataclasses.replace(setup.config.plant, backend=backend)
    plant = BrakedArm(setup.model, plant_cfg, setup.config.q0)
    cfg = dataclasses.replace(config, backend=backend)
    controller = None
    qs, vs = [], []
    diverged_at = singular_from = None
    for k in range(setup.n_states):
        q, v = plant.q, plant.v
        qs.append(q)
        vs.append(v)
        t = k * setup.dt_ns * 1e-9
        if controller is None:
            controller = Controller(setup.model, cfg, q)
        out = controller.step(t, q, v)
        if singular_from is None and out.status[status.MEASURE] < CONDITIONED_MEASURE:
            singular_from = k
        if shadow is not None:
            shadow(t, q, v, out)
        if out.diverged is not None:
            diverged_at = k
            break
        if k + 1 == setup.n_states:
            break
        plant.step(setup.applied_tau(out.tau))
    return {
        "q": np.array(qs),
        "v": np.array(vs),
        "diverged_at": diverged_at,
        "singular_from": singular_from,
        "events": [(e.t, e.from_mode, e.to_mode) for e in controller.events],
    }


def agreement(name: str, null_space: str | None) -> dict[str, Any]:
    """Step the three loops of the module docstring on one scenario; what the test checks.

    Returns the first step where the compiled controller's mode, switch or divergence
    differs from the reference (None if never), the largest per-step relative difference
    per output, both runs' divergence steps, events and lengths, and the trajectory's
    largest relative differences in q and v. Plain data: it runs in a worker process.
    """
    scenario = load_scenario(PARAMS_DIR / "scenarios" / f"{name}.yaml")
    setup = plant_setup(scenario.plant)
    config = build_config(resolve_values(scenario.controller))
    if null_space is not None:
        config = dataclasses.replace(config, null_space=null_space)
    shadow: dict[str, Any] = {
        "ctrl": None,
        "mismatch": None,  # first (t, reference, compiled) of mode/switch/divergence
        "diff": dict.fromkeys(FIELDS, 0.0),  # largest weighted |compiled - reference| per field
        "scale": dict.fromkeys(FIELDS, 0.0),  # largest |reference| per field
        "steps": 0,
    }

    def compare(t: float, q: np.ndarray, v: np.ndarray, ref_out: Any) -> None:
        if shadow["ctrl"] is None:
            shadow["ctrl"] = Controller(setup.model, dataclasses.replace(config), q)
        out = shadow["ctrl"].step(t, q, v)
        got = (out.mode, out.switched, out.diverged)
        want = (ref_out.mode, ref_out.switched, ref_out.diverged)
        if got != want and shadow["mismatch"] is None:
            shadow["mismatch"] = (t, want, got)
        measure = float(ref_out.status[status.MEASURE])
        weight = min(1.0, measure / CONDITIONED_MEASURE) if np.isfinite(measure) else 1.0
        for f in FIELDS:
            a, b = getattr(ref_out, f), getattr(out, f)
            diff = weight * float(np.linalg.norm(a - b))
            shadow["diff"][f] = max(shadow["diff"][f], diff)
            shadow["scale"][f] = max(shadow["scale"][f], float(np.linalg.norm(a)))
        shadow["steps"] += 1

    ref = closed_loop(setup, config, "reference", shadow=compare)
    fast = closed_loop(setup, config, "compiled")
    traj = {}
    # Up to the ill-conditioned stretch before a singularity, where round-off grows as
    # 1 / measure through the closed loop (the module docstring): after it, the two loops
    # only need to diverge at nearly the same step (the test). A run that starts in it (the
    # public estimate's restricted runs, 0.02-0.2 s long) is compared whole.
    conditioned = ref["singular_from"] or len(ref["q"])
    for key in ("q", "v"):
        n = min(len(ref[key]), len(fast[key]), conditioned)
        diff = float(np.max(np.linalg.norm(ref[key][:n] - fast[key][:n], axis=1)))
        traj[key] = diff / float(np.max(np.linalg.norm(ref[key], axis=1)))
    return {
        "null_space": config.null_space,
        "mismatch": shadow["mismatch"],
        "step_rel": {f: shadow["diff"][f] / shadow["scale"][f] for f in FIELDS},
        "steps": shadow["steps"],
        "ref": {k: ref[k] for k in ("diverged_at", "singular_from", "events")}
        | {"n": len(ref["q"])},
        "fast": {k: fast[k] for k in ("diverged_at", "singular_from", "events")}
        | {"n": len(fast["q"])},
        "traj_rel": traj,
    }


@pytest.fixture(scope="module")
def long_runs(request: pytest.FixtureRequest) -> dict[str, Any]:
    """The 40 s scenarios selected in this session, computed two at a time in worker
    processes (the reference loop is Python, ~1 ms a step: most of this file's time)."""
    import concurrent.futures
    import multiprocessing

    wanted = sorted(
        {
            item.callspec.params["name"]
            for item in request.session.items
            if item.originalname == "test_compiled_core_reproduces_the_reference_run"
            and item.callspec.params["name"] in SCENARIOS
            and item.callspec.params["null_space"] is None
        }
    )
    ctx = multiprocessing.get_context("spawn")  # no fork of a process holding rclpy/DDS
    with concurrent.futures.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        futures = {name: pool.submit(agreement, name, None) for name in wanted}
        return {name: f.result() for name, f in futures.items()}


@pytest.mark.parametrize(
    "name,null_space",
    [
        *[pytest.param(name, None, marks=pytest.mark.slow, id=name) for name in SCENARIOS],
        # The public estimate's restricted forms diverge within 0.2 s: short runs, not slow.
        pytest.param("estimate/sim2_restricted", None, id="estimate-sim2_restricted"),
        pytest.param("estimate/sim3", "restricted_printed", id="estimate-sim3-restricted_printed"),
    ],
)
def test_compiled_core_reproduces_the_reference_run(
    name: str, null_space: str | None, request: pytest.FixtureRequest
) -> None:
    if name in SCENARIOS and null_space is None:
        got = request.getfixturevalue("long_runs")[name]
    else:
        got = agreement(name, null_space)
    assert got["mismatch"] is None, f"mode/switch/divergence (t, reference, compiled): {got}"
    worst = got["step_rel"]
    assert max(worst.values()) <= STEP_REL, f"per-step relative differences {worst}"
    ref, fast = got["ref"], got["fast"]
    assert fast["events"] == ref["events"]
    assert ref["n"] == got["steps"]
    if ref["diverged_at"] is not None and ref["singular_from"] is not None:
        # Both loops end inside the ill-conditioned stretch, within DIVERGENCE_STEPS.
        assert fast["diverged_at"] is not None and fast["singular_from"] is not None, got
        assert fast["diverged_at"] >= ref["singular_from"], got
        assert abs(fast["diverged_at"] - ref["diverged_at"]) <= DIVERGENCE_STEPS, got
    else:
        assert fast["diverged_at"] == ref["diverged_at"]
        assert fast["n"] == ref["n"]
    # Relative to the scale of the run, as per step (v starts at zero). A restricted run is
    # an unstable loop up to its divergence, which amplifies the per-step round-off (1.0e-9
    # measured on sim3 restricted_printed over its 0.18 s): 10x the bound there.
    traj_rel = TRAJECTORY_REL if got["null_space"] == "printed" else 10.0 * TRAJECTORY_REL
    for key in ("q", "v"):
        assert got["traj_rel"][key] <= traj_rel, f"{key}: {got['traj_rel'][key]:.3g} relative"


@pytest.mark.parametrize("null_space", ["restricted", "restricted_printed"])
def test_restricted_vsc_fails_from_the_start_in_the_public_estimate(null_space: str) -> None:
    """docs/controller.md: on the public estimate H_Mm N_J has one structurally tiny singular
    value (the j6/j7 counter-rotation), so both restricted forms of Sim 2 pass the torque
    limit within 0.3 s, J_m healthy, where the printed vsc completes (test_sim_scenarios)."""
    scenario = load_scenario(PARAMS_DIR / "scenarios" / "estimate" / "sim2.yaml")
    setup = plant_setup(scenario.plant)
    config = dataclasses.replace(
        build_config(resolve_values(scenario.controller)), null_space=null_space
    )
    reasons = []
    run = closed_loop(
        setup, config, "compiled", shadow=lambda t, q, v, out: reasons.append(out.diverged)
    )
    assert run["diverged_at"] is not None and 10 <= run["diverged_at"] <= 300, run["diverged_at"]
    assert "beyond the limit 100 N m" in reasons[-1]
