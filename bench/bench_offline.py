"""Offline throughput: plant + controller + bag writing steps per second, per law.

Runs the shipped scenarios (Sim 1 rmc, Sim 2 vsc, Sim 4 vsc/mcc) through
:func:`jem_bringup.runner.offline.run_offline` -- the code ``jem_sim run --offline``
runs -- cut to ``--end-time`` simulated seconds, and divides the steps by the wall time
(the bag is written to a temporary folder and deleted). ``--profile`` prints a cProfile
excerpt of one law instead.

Each law is measured on both paths of the runner: the fused C++ closed loop with the
chunk encoder (the default, ``offline_steps_per_s``) and the per-step Python loop
(``offline_per_step_steps_per_s``); and the loop alone without a bag: the fused loop's
``jem_core.run_closed_loop`` calls (``offline_core_steps_per_s``) beside the per-step
loop's measure, controller step, effort check and plant step
(``offline_core_per_step_steps_per_s``).

    python bench/bench_offline.py [--end-time 2.0] [--repeats 2] [--profile vsc] [--smoke]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from jem_bringup.runner import offline
from jem_bringup.runner.offline import run_offline
from jem_bringup.runner.plant_setup import plant_setup
from jem_bringup.runner.scenario import load_scenario
from jem_controller.controller_params import build_config, resolve_values

SCENARIOS = Path(__file__).resolve().parents[1] / "params" / "scenarios"
LAW_SCENARIO = {"rmc": "sim1.yaml", "vsc": "sim2.yaml", "mcc": "sim4.yaml"}
# ``run()`` arguments of a smoke run (``--smoke``, ``run_all.py --smoke``): every code
# path in well under a second; the figures mean nothing.
SMOKE = {"end_time_s": 0.05, "repeats": 1}


def _prepare(law: str, end_time_s: float):
    scenario = load_scenario(SCENARIOS / LAW_SCENARIO[law])
    config = build_config(resolve_values(scenario.controller))
    setup = plant_setup(scenario.plant, end_time_s)
    return scenario, config, setup


def offline_rate(law: str, end_time_s: float, fused: bool = True) -> tuple[float, int, str]:
    """(steps per wall second, steps, outcome) of one offline run of the law's scenario."""
    scenario, config, setup = _prepare(law, end_time_s)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_offline(scenario, Path(tmp) / "bench", setup=setup, config=config, fused=fused)
        wall = time.perf_counter() - t0
    return result.steps / wall, result.steps, result.outcome


def core_rate(law: str, end_time_s: float, fused: bool = True) -> tuple[float, int]:
    """(steps per wall second, steps) of the closed loop alone, no bag and no messages:
    the fused loop's chunks, or the per-step loop's measure, controller step, effort check
    and plant step. Set-up (model, controller, buffers) is not timed."""
    import jem_core
    from jem_controller.controller import Controller

    scenario, config, setup = _prepare(law, end_time_s)
    plant, sensors = setup.build()
    controller = Controller(setup.controller_model(scenario.controller), config, plant.q)
    n_states = setup.n_states
    steps = 0
    if fused:
        chunk = offline.CHUNK_STEPS
        record = np.empty((chunk, jem_core.RECORD_SIZE))
        flags = np.empty(chunk, dtype=np.int32)
        tau = np.zeros(9)
        limit = np.asarray(setup.config.plant.torque_limit, dtype=np.float64)
        run = jem_core.run_closed_loop
        pc, cc = plant._plant._core, controller._core
        t0 = time.perf_counter()
        while steps < n_states:
            n, stop = run(
                pc,
                cc,
                tau,
                limit,
                steps,
                n_states,
                setup.dt_ns,
                0,
                record,
                flags,
                min(chunk, n_states - steps),
            )
            steps += n
            if stop:
                break
        wall = time.perf_counter() - t0
        return steps / wall, steps
    tau = setup.initial_tau()
    t0 = time.perf_counter()
    for k in range(n_states):
        meas = sensors.measure(plant, tau)
        steps += 1
        out = controller.step(
            k * setup.dt_ns * 1e-9, meas.output_position, meas.output_velocity, meas.motor_position
        )
        if out.diverged is not None or k + 1 == n_states:
            break
        tau = setup.applied_tau(out.tau)
        plant.step(tau)
    wall = time.perf_counter() - t0
    return steps / wall, steps


def profile(law: str, end_time_s: float, top: int = 25) -> str:
    """cProfile of one offline run, the ``top`` functions by own time, as text."""
    scenario, config, setup = _prepare(law, end_time_s)
    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        prof.enable()
        run_offline(scenario, Path(tmp) / "bench", setup=setup, config=config)
        prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(top)
    return buf.getvalue()


def run(end_time_s: float = 2.0, repeats: int = 2, core_end_time_s: float | None = None) -> dict:
    """{"<law>": steps/s, ...} of each path and the run lengths: the issue's
    ``offline_steps_per_s`` (full bag, fused loop) and ``offline_core_steps_per_s`` (the
    fused loop alone, no bag, ``core_end_time_s``, default ``end_time_s``), each with the
    per-step path's figure beside it.

    Each figure is the median of ``repeats`` runs, the laws and paths interleaved so that
    a change of the machine's load falls on all of them alike.
    """
    core_end = end_time_s if core_end_time_s is None else core_end_time_s
    names = ("fused", "per_step", "core", "core_per_step")
    samples: dict[str, dict[str, list[float]]] = {
        n: {law: [] for law in LAW_SCENARIO} for n in names
    }
    steps: dict[str, int] = {}
    core_steps: dict[str, int] = {}
    for _ in range(repeats):
        for law in LAW_SCENARIO:
            rate, n, _ = offline_rate(law, end_time_s, fused=True)
            samples["fused"][law].append(rate)
            steps[law] = n
            rate, _, _ = offline_rate(law, end_time_s, fused=False)
            samples["per_step"][law].append(rate)
            rate, core_steps[law] = core_rate(law, core_end, fused=True)
            samples["core"][law].append(rate)
            rate, _ = core_rate(law, core_end, fused=False)
            samples["core_per_step"][law].append(rate)
    med = {n: {law: statistics.median(v) for law, v in d.items()} for n, d in samples.items()}
    return {
        "offline_steps_per_s": med["fused"],
        "offline_per_step_steps_per_s": med["per_step"],
        "offline_core_steps_per_s": med["core"],
        "offline_core_per_step_steps_per_s": med["core_per_step"],
        "steps": steps,
        "core_steps": core_steps,
        "end_time_s": end_time_s,
        "core_end_time_s": core_end,
        "repeats": repeats,
        "statistic": "median of the repeats",
        "includes": "process-internal start-up: model load, controller set-up, bag open/close "
        "(the core figures: the loop only)",
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--end-time", type=float, default=2.0, help="simulated seconds per law")
    ap.add_argument("--repeats", type=int, default=2, help="runs per law and path (median)")
    ap.add_argument("--profile", choices=sorted(LAW_SCENARIO), help="print a profile of one law")
    ap.add_argument("--smoke", action="store_true", help="a short run that only checks the code")
    args = ap.parse_args(argv)
    if args.smoke:
        args.end_time, args.repeats = SMOKE["end_time_s"], SMOKE["repeats"]
    if not args.end_time > 0.0:
        print("bench_offline: --end-time must be > 0", file=sys.stderr)
        return 2
    if args.repeats < 1:
        print("bench_offline: --repeats must be >= 1", file=sys.stderr)
        return 2
    if args.profile:
        print(profile(args.profile, args.end_time))
        return 0
    r = run(args.end_time, args.repeats)
    for law, rate in r["offline_steps_per_s"].items():
        print(f"{law}: {rate:8.0f} steps/s ({r['steps'][law]} steps)")
        print(
            f"{law} per-step loop: {r['offline_per_step_steps_per_s'][law]:8.0f} steps/s; "
            f"core (no bag): fused {r['offline_core_steps_per_s'][law]:8.0f}, per-step "
            f"{r['offline_core_per_step_steps_per_s'][law]:8.0f} steps/s "
            f"({r['core_steps'][law]} steps)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
