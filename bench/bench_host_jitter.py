"""The host's floor for the realtime figures: wake-up lateness of a bare 1 kHz loop.

The realtime plant loop (``plant_node._realtime_loop``) sleeps to absolute deadlines
t_k = t_0 + k * 1 ms with ``time.sleep`` and records each cycle's lateness in a
:class:`~jem_dynamics_sim.cycle_stats.LatenessHistogram`. This bench runs that same loop
with nothing in it but the wait (``bare``), and with one compiled plant step per cycle
(``plant_step``, the plant's computation without ROS), each with the normal scheduler and,
where the system permits it, SCHED_FIFO. What these loops cannot keep, no node can: a
p99 here above the 200 us target says the target belongs to the host, not to the code.

Run: ``python bench/bench_host_jitter.py [--seconds 10] [--rt-priority 50] [--smoke]``
(prints the figures), or import and call ``run()`` (returns them as a dict).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from types import SimpleNamespace

import numpy as np

from jem_description.model import Q0, load_model
from jem_dynamics_sim.cycle_stats import LatenessHistogram
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams
from jem_msgs_py import rt_sched

PERIOD_NS = 1_000_000  # the plant's 1 kHz
# ``run()`` arguments of a smoke run (``--smoke``, ``run_all.py --smoke``).
SMOKE = {"seconds": 0.2}


def _loop(seconds: float, work: Callable[[], None]) -> dict[str, float]:
    """The plant's wait: sleep to each absolute deadline, record the lateness, work."""
    hist = LatenessHistogram(bin_us=10.0, range_us=20_000.0)
    cycles = int(seconds * 1e9 / PERIOD_NS)
    overruns = 0
    deadline = time.monotonic_ns()
    for _ in range(cycles):
        now = time.monotonic_ns()
        if now < deadline:
            time.sleep((deadline - now) * 1e-9)
            now = time.monotonic_ns()
        hist.add(now - deadline)
        if now - deadline > PERIOD_NS:
            overruns += 1
        work()
        deadline += PERIOD_NS
    return {
        "cycles": cycles,
        "p50_us": hist.quantile_us(0.5),
        "p99_us": hist.quantile_us(0.99),
        "p999_us": hist.quantile_us(0.999),
        "max_us": hist.max_ns / 1000.0,
        "overrun_fraction": overruns / max(cycles, 1),
    }


def run(seconds: float = 10.0, rt_priority: int = 50) -> dict:
    """Lateness figures [us] of the bare and the plant-step loop, normal scheduler first,
    then SCHED_FIFO at ``rt_priority`` (0: not tried; refused: the reason)."""
    model = load_model()
    plant = FlexibleJointPlant(model, PlantParams(), Q0.copy(), q_motor_macro=Q0[:3])
    tau = np.zeros(9)
    loops: dict[str, Callable[[], None]] = {
        "bare": lambda: None,
        "plant_step": lambda: plant.step(tau),
    }
    results: dict[str, object] = {"seconds": seconds, "load_average_1m": os.getloadavg()[0]}
    for name, work in loops.items():
        results[name] = _loop(seconds, work)
    results["host_jitter_p99_us"] = results["bare"]["p99_us"]
    if rt_priority > 0:
        # The nodes' own request (jem_msgs_py.rt_sched), so the bench meets the same refusals.
        quiet = SimpleNamespace(info=lambda _m: None, warning=lambda _m: None)
        refused = rt_sched.apply(rt_sched.RtSettings(priority=rt_priority), quiet)
        if refused is None:
            try:
                for name, work in loops.items():
                    results[f"{name}_fifo"] = _loop(seconds, work)
            finally:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        else:
            results["fifo_refused"] = refused
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each loop's run")
    ap.add_argument("--rt-priority", type=int, default=50, help="SCHED_FIFO priority; 0: skip")
    ap.add_argument("--smoke", action="store_true", help="a short run that only checks the code")
    args = ap.parse_args(argv)
    if args.smoke:
        args.seconds = SMOKE["seconds"]
    if not args.seconds > 0 or not 0 <= args.rt_priority <= 99:
        print("bench_host_jitter: --seconds must be > 0, --rt-priority in 0..99", file=sys.stderr)
        return 2
    r = run(args.seconds, args.rt_priority)
    print(f"load average (1 min) at start: {r['load_average_1m']:.2f}")
    print("| loop | cycles | p50 us | p99 us | p99.9 us | max us | overruns |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, fig in r.items():
        if isinstance(fig, dict):
            print(
                f"| {name} | {fig['cycles']} | {fig['p50_us']:.0f} | {fig['p99_us']:.0f}"
                f" | {fig['p999_us']:.0f} | {fig['max_us']:.0f}"
                f" | {100 * fig['overrun_fraction']:.2f} % |"
            )
    if "fifo_refused" in r:
        print(f"SCHED_FIFO refused: {r['fifo_refused']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
