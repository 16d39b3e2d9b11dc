"""Run every benchmark in this folder once, print the figures and write bench/results.json.

Figures are measured in one run on one machine, so ratios between them are
meaningful; absolute numbers depend on the machine and its load (printed too).
"""

from __future__ import annotations

import importlib.util
import json
import os
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = ("bench_plant", "bench_controller", "bench_bag", "bench_plant_node")


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> int:
    results: dict[str, object] = {
        "machine": {
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "load_average_1m": os.getloadavg()[0],
        }
    }
    failed = []
    for name in BENCHES:
        print(f"== {name}", flush=True)
        try:
            results[name] = _load(name).run()
        except Exception as exc:  # report and go on: one broken bench must not hide the others
            failed.append(name)
            results[name] = {"error": f"{type(exc).__name__}: {exc}"}
        print(json.dumps(results[name], indent=2), flush=True)
    (HERE / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {HERE / 'results.json'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
