"""Offline throughput: plant + controller + bag writing steps per second, per law.

Runs the shipped scenarios (Sim 1 rmc, Sim 2 vsc, Sim 4 vsc/mcc) through
:func:`jem_controller.runner.offline.run_offline` -- the code ``jem_sim run --offline``
runs -- cut to ``--end-time`` simulated seconds, and divides the steps by the wall time
(the bag is written to a temporary folder and deleted). ``--profile`` prints a cProfile
excerpt of one law instead.

    python bench/bench_offline.py [--end-time 2.0] [--repeats 2] [--profile vsc] [--smoke]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import tempfile
import time
from pathlib import Path

from jem_controller.controller_params import build_config, resolve_values
from jem_controller.runner.offline import run_offline
from jem_controller.runner.plant_setup import plant_setup
from jem_controller.runner.scenario import load_scenario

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


def offline_rate(law: str, end_time_s: float) -> tuple[float, int, str]:
    """(steps per wall second, steps, outcome) of one offline run of the law's scenario."""
    scenario, config, setup = _prepare(law, end_time_s)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_offline(scenario, Path(tmp) / "bench", setup=setup, config=config)
        wall = time.perf_counter() - t0
    return result.steps / wall, result.steps, result.outcome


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


def run(end_time_s: float = 2.0, repeats: int = 2) -> dict:
    """{"<law>": steps/s, ...} and the run lengths: the issue's ``offline_steps_per_s``.

    Each law runs ``repeats`` times, interleaved, and the best rate counts: on a shared
    machine the load only ever slows a run down, so the best is the least disturbed.
    """
    rates: dict[str, float] = dict.fromkeys(LAW_SCENARIO, 0.0)
    steps: dict[str, int] = {}
    for _ in range(repeats):
        for law in LAW_SCENARIO:
            rate, n, _ = offline_rate(law, end_time_s)
            rates[law] = max(rates[law], rate)
            steps[law] = n
    return {
        "offline_steps_per_s": rates,
        "steps": steps,
        "end_time_s": end_time_s,
        "repeats": repeats,
        "includes": "process-internal start-up: model load, controller set-up, bag open/close",
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--end-time", type=float, default=2.0, help="simulated seconds per law")
    ap.add_argument("--repeats", type=int, default=2, help="runs per law, the best counts")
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
