"""Plant throughput: RK4 steps per second of the flexible-joint plant.

Run: ``python bench/bench_plant.py [--steps 4000] [--repeats 5] [--smoke]`` (prints the
figures), or import and call ``run()`` (returns them as a dict). A scenario is 40 000
steps (40 s at 1 ms).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
import pinocchio as pin

from jem_description.model import Q0, load_model
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams
from jem_dynamics_sim.sensors import Sensors

# ``run()`` arguments of a smoke run (``--smoke``, ``run_all.py --smoke``).
SMOKE = {"n_steps": 100, "repeats": 1}


def _rate(fn, n: int, repeats: int) -> float:
    """Median calls per second of ``fn`` over ``repeats`` runs of ``n`` calls."""
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def _step_times_us(plant: FlexibleJointPlant, tau: np.ndarray, n: int) -> np.ndarray:
    dts = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        plant.step(tau)
        dts[k] = time.perf_counter() - t0
    return dts * 1e6


def run(n_steps: int = 4000, repeats: int = 5) -> dict:
    """Median rates [1/s] of: plant step (substeps 1 and 2), step + sensors, one ABA call;
    ``plant_step_us`` p50 of one step, compiled and reference (interleaved runs)."""
    model = load_model()
    rng = np.random.default_rng(0)
    q0 = Q0 + rng.uniform(-0.01, 0.01, 12)
    tau = rng.uniform(-5.0, 5.0, 9)  # [N m]
    results: dict[str, float] = {}
    times: dict[str, list[np.ndarray]] = {"compiled": [], "reference": []}
    for _ in range(repeats):
        for backend in times:
            plant = FlexibleJointPlant(
                model, PlantParams(backend=backend), q0, q_motor_macro=Q0[:3]
            )
            times[backend].append(_step_times_us(plant, tau, n_steps))
    for backend, runs in times.items():
        all_times = np.concatenate(runs)
        suffix = "" if backend == "compiled" else "_reference"
        results[f"plant_step_us{suffix}"] = float(np.median(all_times))
        results[f"plant_step_p95_us{suffix}"] = float(np.percentile(all_times, 95))
    results["plant_speedup"] = results["plant_step_us_reference"] / results["plant_step_us"]
    for substeps in (1, 2):
        plant = FlexibleJointPlant(model, PlantParams(substeps=substeps), q0, q_motor_macro=Q0[:3])
        results[f"steps_per_s_substeps{substeps}"] = _rate(
            lambda p=plant: p.step(tau), n_steps, repeats
        )
    plant = FlexibleJointPlant(model, PlantParams(), q0, q_motor_macro=Q0[:3])
    sensors = Sensors()

    def step_and_measure() -> None:
        sensors.measure(plant, tau)
        plant.step(tau)

    results["steps_with_sensors_per_s"] = _rate(step_and_measure, n_steps, repeats)
    data = model.createData()
    v = np.zeros(12)
    t12 = np.zeros(12)
    results["aba_calls_per_s"] = _rate(
        lambda: pin.aba(model, data, q0, v, t12), 4 * n_steps, repeats
    )
    results["scenario_40s_estimate_s"] = 40_000 / results["steps_per_s_substeps1"]
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000, help="plant steps per timed run")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs, the median counts")
    ap.add_argument("--smoke", action="store_true", help="a short run that only checks the code")
    args = ap.parse_args(argv)
    if args.smoke:
        args.steps, args.repeats = SMOKE["n_steps"], SMOKE["repeats"]
    if args.steps < 1 or args.repeats < 1:
        print("bench_plant: --steps and --repeats must be >= 1", file=sys.stderr)
        return 2
    r = run(args.steps, args.repeats)
    print(
        f"plant step p50: {r['plant_step_us']:.1f} us compiled, "
        f"{r['plant_step_us_reference']:.1f} us reference (x{r['plant_speedup']:.1f})"
    )
    print(f"plant steps/s (RK4, 1 sub-step):  {r['steps_per_s_substeps1']:10.0f}")
    print(f"plant steps/s (RK4, 2 sub-steps): {r['steps_per_s_substeps2']:10.0f}")
    print(f"plant step + sensors per s:       {r['steps_with_sensors_per_s']:10.0f}")
    print(f"pinocchio aba calls/s:            {r['aba_calls_per_s']:10.0f}")
    print(f"40 s scenario, plant only:        {r['scenario_40s_estimate_s']:10.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
