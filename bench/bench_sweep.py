"""The sweep engine: scaling 2 workers vs 1, throughput of full runs, engine overhead.

The same samples (Sim 2, vsc, ``--end-time`` s each, a controller-model error of a few
per cent so no two are alike) go through :func:`jem_bringup.sweep.run_samples` on a
local Dask cluster of 1 worker and of 2 workers. The task times its own run inside the
worker, so

- ``scaling_2_vs_1``: throughput (samples / wall s, cluster start included) of 2 workers
  over 1 worker (target >= 1.8 on 2 cores);
- ``runs_per_10_min``: samples of ``--end-time`` s that 2 workers finish in 10 minutes
  (with ``--end-time 40``: full 40 s runs, target >= 200);
- ``engine_overhead``: wall time of the 1-worker sweep over the sum of its runs' own times,
  minus 1 (start, scheduling, transfer; target <= 0.05);
- ``machine_scaling_2_vs_1``: the ceiling the engine is held to: the same samples in one
  and in two plain processes (no Dask), throughput of two over one. Two runs at once on
  two cores share the memory bandwidth and caches; ``scaling_2_vs_1`` can only approach
  this figure.

    python bench/bench_sweep.py [--end-time 40] [--runs 6] [--smoke]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from jem_bringup.sweep import run_samples
from jem_bringup.sweep.sample import run_sample

SIM2 = str(Path(__file__).resolve().parents[1] / "params" / "scenarios" / "sim2.yaml")
SMOKE = {"end_time_s": 0.2, "runs": 2}


def timed_run(sample: dict[str, Any]) -> dict[str, Any]:
    """run_sample and the wall time it took in the worker [s] (``task_s``)."""
    t0 = time.perf_counter()
    row = run_sample(sample)
    row["task_s"] = time.perf_counter() - t0
    return row


def _samples(n: int, end_time_s: float) -> list[dict[str, Any]]:
    return [
        {
            "id": f"{i:03d}",
            "scenario": SIM2,
            "end_time": end_time_s,
            "controller_model": {"mass": [0.01 * (i % 5)] * 12},
        }
        for i in range(n)
    ]


def _sweep(workers: int, samples: list[dict[str, Any]]) -> tuple[float, float, list[str]]:
    """(wall s, sum of the tasks' own s, outcomes)."""
    t0 = time.perf_counter()
    rows = run_samples(samples, task=timed_run, workers=workers)
    wall = time.perf_counter() - t0
    return wall, sum(r.get("task_s", 0.0) for r in rows), [str(r["outcome"]) for r in rows]


def _plain(processes: int, samples: list[dict[str, Any]]) -> float:
    """Wall s of ``samples`` through ``processes`` plain worker processes (no engine), the
    pool started before the clock (as a cluster is not: this is the machine's ceiling)."""
    import concurrent.futures
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(processes, mp_context=ctx) as pool:
        list(pool.map(run_sample, [dict(s, end_time=0.01) for s in samples[:processes]]))
        t0 = time.perf_counter()
        list(pool.map(run_sample, samples))
        return time.perf_counter() - t0


def run(end_time_s: float = 40.0, runs: int = 6) -> dict[str, Any]:
    """The figures (see the module docstring); ``runs`` samples per worker."""
    one = _samples(runs, end_time_s)
    two = _samples(2 * runs, end_time_s)
    wall_1, work_1, outcomes_1 = _sweep(1, one)
    wall_2, work_2, outcomes_2 = _sweep(2, two)
    rate_1, rate_2 = len(one) / wall_1, len(two) / wall_2
    plain_1, plain_2 = _plain(1, one), _plain(2, two)
    return {
        "machine_scaling_2_vs_1": (len(two) / plain_2) / (len(one) / plain_1),
        "end_time_s": end_time_s,
        "samples_1_worker": len(one),
        "samples_2_workers": len(two),
        "wall_s_1_worker": wall_1,
        "wall_s_2_workers": wall_2,
        "run_s_mean": work_1 / len(one),
        "scaling_2_vs_1": rate_2 / rate_1,
        "runs_per_10_min": rate_2 * 600.0,
        "engine_overhead": wall_1 / work_1 - 1.0,
        "engine_overhead_2_workers": wall_2 / (work_2 / 2) - 1.0,
        "outcomes": sorted(set(outcomes_1 + outcomes_2)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--end-time", type=float, default=40.0, help="sim seconds per run")
    ap.add_argument("--runs", type=int, default=6, help="runs per worker")
    ap.add_argument("--smoke", action="store_true", help="a few short runs (checks the code)")
    args = ap.parse_args(argv)
    kwargs = SMOKE if args.smoke else {"end_time_s": args.end_time, "runs": args.runs}
    r = run(**kwargs)
    print(f"runs of {r['end_time_s']:g} s, mean {r['run_s_mean']:.2f} s each (1 worker)")
    print(f"scaling_2_vs_1       {r['scaling_2_vs_1']:.2f}")
    print(f"machine_scaling      {r['machine_scaling_2_vs_1']:.2f} (2 plain processes vs 1)")
    print(f"runs_per_10_min      {r['runs_per_10_min']:.0f}")
    print(f"engine_overhead      {r['engine_overhead']:.3f}")
    print(f"outcomes             {', '.join(r['outcomes'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
