"""Controller step time per law and backend: median and 95th percentile, closed loop.

Runs each law on the plant (Sim 2/Sim 4 settings) for ``steps`` control steps and times
``Controller.step`` alone (the plant step is excluded), for the compiled step (jem_core) and
the Python reference, interleaved law by law in the same run so that their ratio is
meaningful on a noisy machine. Prints one line per law and backend; ``run()`` returns the
figures as a dict for other scripts (``controller_step_us``: the compiled median, worst law).

    python bench/bench_controller.py [--steps 2000] [--smoke]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

from jem_controller.config import ControllerConfig, PathSpec, SwitchingSpec
from jem_controller.controller import Controller
from jem_controller.quantities import QuantityEvaluator
from jem_description.model import Q0, load_model
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams

DT = 1e-3  # [s]
# ``run()`` arguments of a smoke run (``--smoke``, ``run_all.py --smoke``).
SMOKE = {"steps": 20}

CONFIGS = {
    "rmc": ControllerConfig(law="rmc"),
    "vsc": ControllerConfig(law="vsc"),
    # mcc from the first step: the manual window covers the whole benchmark
    "mcc": ControllerConfig(
        law="mcc",
        path=PathSpec(length_m=3.0),
        switching=SwitchingSpec(mode="manual", t_in=0.0, t_out=1e6),
    ),
}
BACKENDS = ("compiled", "reference")


def _time_steps(model, config: ControllerConfig, steps: int) -> np.ndarray:
    plant = FlexibleJointPlant(model, PlantParams.from_model(model), Q0)
    ctrl = Controller(model, config, plant.q)
    dts = np.empty(steps)
    for k in range(steps):
        q, v = plant.q, plant.v
        t0 = time.perf_counter()
        out = ctrl.step(k * DT, q, v)
        dts[k] = time.perf_counter() - t0
        plant.step(out.tau)
    return dts


def run(steps: int = 2000) -> dict:
    """Step times [us]: {"<law>" (compiled), "<law>_reference": {"median_us", "p95_us",
    "steps"}, "quantities": {...}, "controller_step_us": worst compiled median,
    "speedup_<law>": reference / compiled median}."""
    model = load_model()
    result: dict = {}
    for law, cfg in CONFIGS.items():
        for backend in BACKENDS:
            config = dataclasses.replace(cfg, backend=backend)
            dts = _time_steps(model, config, steps) * 1e6
            result[law if backend == "compiled" else f"{law}_reference"] = {
                "median_us": float(np.median(dts)),
                "p95_us": float(np.percentile(dts, 95)),
                "steps": steps,
            }
        result[f"speedup_{law}"] = (
            result[f"{law}_reference"]["median_us"] / result[law]["median_us"]
        )
    result["controller_step_us"] = max(result[law]["median_us"] for law in CONFIGS)
    result["controller_step_us_reference"] = max(
        result[f"{law}_reference"]["median_us"] for law in CONFIGS
    )
    ev = QuantityEvaluator(model)
    v = np.full(12, 0.01)
    dts = np.empty(steps)
    for k in range(steps):
        t0 = time.perf_counter()
        ev.evaluate(Q0, v)
        dts[k] = time.perf_counter() - t0
    result["quantities"] = {
        "median_us": float(np.median(dts * 1e6)),
        "p95_us": float(np.percentile(dts * 1e6, 95)),
        "steps": steps,
    }
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Controller step time per law")
    ap.add_argument("--steps", type=int, default=2000, help="control steps per law")
    ap.add_argument("--smoke", action="store_true", help="a short run that only checks the code")
    args = ap.parse_args(argv)
    if args.smoke:
        args.steps = SMOKE["steps"]
    if args.steps < 10:
        print("bench_controller: --steps must be >= 10", file=sys.stderr)
        return 2
    # Step times scale with the machine's load; print it so the figures can be read.
    print(f"load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    for name, r in run(args.steps).items():
        if isinstance(r, dict):
            print(
                f"{name:14s} median {r['median_us']:7.1f} us  p95 {r['p95_us']:7.1f} us"
                f"  ({r['steps']} steps)"
            )
        else:
            print(f"{name:14s} {r:7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
