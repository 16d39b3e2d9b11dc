"""Run every benchmark in this folder once, print the figures and write bench/results.json.

Figures are measured in one run on one machine, so ratios between them are
meaningful; absolute numbers depend on the machine and its load (printed too).
The issue's figures are gathered under ``figures`` at the top of the file, next to
their ``targets``; every bench's own output follows under its name.

    python bench/run_all.py [--out bench/results.json] [--smoke]

``--smoke`` runs every bench with its ``SMOKE`` arguments (a few seconds each, the
ROS ones a second or two of sim): it checks the benches work, its figures mean
nothing, so write them elsewhere than the committed results (``--out``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = (
    "bench_offline",
    "bench_graph",
    "bench_plant",
    "bench_controller",
    "bench_bag",
    "bench_plant_node",
    "bench_sweep",
    "bench_host_jitter",
)
# The figures (docs/performance.md), lifted to the top level: key -> (bench, key).
FIGURES = {
    "controller_step_us": ("bench_controller", "controller_step_us"),
    "controller_step_us_reference": ("bench_controller", "controller_step_us_reference"),
    "plant_step_us": ("bench_plant", "plant_step_us"),
    "plant_step_us_reference": ("bench_plant", "plant_step_us_reference"),
    "offline_steps_per_s": ("bench_offline", "offline_steps_per_s"),
    "offline_core_steps_per_s": ("bench_offline", "offline_core_steps_per_s"),
    "lockstep_realtime_factor": ("bench_graph", "lockstep_realtime_factor"),
    "realtime_jitter_p99_us": ("bench_graph", "realtime_jitter_p99_us"),
    "realtime_jitter_max_us": ("bench_graph", "realtime_jitter_max_us"),
    # The host's floor under the jitter target: the plant's wait with nothing in the loop.
    "host_jitter_p99_us": ("bench_host_jitter", "host_jitter_p99_us"),
    "late_effort_fraction": ("bench_graph", "late_effort_fraction"),
    "bag_loss": ("bench_graph", "bag_loss"),
    "recorder_msgs_per_s": ("bench_graph", "recorder_msgs_per_s"),
    "rss_growth_mb": ("bench_graph", "rss_growth_mb"),
    "sweep_scaling_2_vs_1": ("bench_sweep", "scaling_2_vs_1"),
    "sweep_runs_per_10_min": ("bench_sweep", "runs_per_10_min"),
    "sweep_engine_overhead": ("bench_sweep", "engine_overhead"),
}
TARGETS = {
    "controller_step_us": 30.0,
    "plant_step_us": 15.0,
    "offline_steps_per_s": 20_000,
    "offline_core_steps_per_s": 50_000,
    "lockstep_realtime_factor": 2.0,
    "realtime_jitter_p99_us": 200.0,
    "late_effort_fraction": 0.001,
    "bag_loss": 0,
    "rss_growth_mb": 5.0,
    "sweep_scaling_2_vs_1": 1.8,
    "sweep_runs_per_10_min": 200,
    "sweep_engine_overhead": 0.05,
}


def _load(name: str):
    """Import ``bench/<name>.py`` as module ``name``.

    The module is registered in ``sys.modules`` before it runs: ``@dataclass`` (and
    typing.get_type_hints) look the defining module up there; without it bench_graph's
    dataclass fails with "'NoneType' object has no attribute '__dict__'".
    """
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {HERE / f'{name}.py'}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]  # a half-initialised module must not be found by a later import
        raise
    return module


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "results.json", help="JSON written here")
    ap.add_argument("--smoke", action="store_true", help="short runs that only check the code")
    args = ap.parse_args(argv)
    results: dict[str, object] = {
        "machine": {
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "load_average_1m": os.getloadavg()[0],
        },
        "smoke": args.smoke,
    }
    failed = []
    for name in BENCHES:
        print(f"== {name}", flush=True)
        try:
            module = _load(name)
            results[name] = module.run(**(module.SMOKE if args.smoke else {}))
        except Exception as exc:  # report and go on: one broken bench must not hide the others
            failed.append(name)
            results[name] = {"error": f"{type(exc).__name__}: {exc}"}
        print(json.dumps(results[name], indent=2), flush=True)
    figures = {}
    for key, (bench, sub) in FIGURES.items():
        value = results.get(bench, {})
        figures[key] = value.get(sub) if isinstance(value, dict) else None
    results = {"figures": figures, "targets": TARGETS, **results}
    results["machine"]["load_average_1m_end"] = os.getloadavg()[0]
    print("== figures (targets in docs/performance.md)")
    print(json.dumps(figures, indent=2))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    if failed:
        print(f"run_all: failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
