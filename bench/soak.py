"""Soak: a long realtime run of plant, controller and recorder; memory, loss, counters.

The three nodes run as separate processes in a private ROS domain, the plant in
``mode: realtime`` on the wall clock with ``end_time`` = the soak length. Every
``--sample-s`` seconds the resident memory (VmRSS) of each node is read from
``/proc``. At the end:

- memory: per node the first sample after the warm-up, the last one, the growth and
  its least-squares slope [MB/min] (start-up allocations excluded by the warm-up);
- lost messages: joint and motor states the plant published (its last diagnostics,
  recorded in the bag) minus those in the bag, and efforts the plant received minus
  the efforts the controller answered (both counters, from the bag's diagnostics);
- counters: the plant's last diagnostics (safe-state entries, rejected efforts by
  reason, late and missing efforts, overruns, jitter) and the controller's last health
  (answered, rejected, stale);
- exit codes: every node must still run at the end and stop with 0 on SIGINT.

Exit 0 when no node died, nothing was lost and no node grew by more than
``--max-growth-mb``; else 1 with the reasons. Figures are printed as JSON (and
written to ``--json``); nothing is asserted about rates or latency.

The controller runs the paper's Sim 2 (``params/scenarios/sim2.yaml``: vsc, the
paper's gains, 1 m in 20 s, then holding the end point) by default, and the soak also
fails if the controller detects a divergence or the plant enters its safe state: with
these gains the run is a test of the loop's timing too (answers applied late add
delay that the paper's D_mc on j6 does not tolerate for long). ``--gains soft``: a
slow path with soft task gains that tolerate tens of ms of loop delay
(docs/reliability.md), to measure the software alone on a loaded host.

    python bench/soak.py [--minutes 10] [--gains paper|soft] [--sample-s 5]
        [--json soak.json] [--smoke]

``--smoke``: 2 s of realtime, sampled every 0.25 s without warm-up (checks the soak
works; its figures mean nothing, so memory growth, which is the nodes' start-up there,
is not judged unless ``--max-growth-mb`` is given).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_graph import (
    BIN,
    PLANT_TOPICS,
    SCENARIO,
    _bag_figures,
    _env,
    _summary,
    run_realtime_nodes,
)

from jem_msgs_py.bag import BagReader

NODES = ("jem_recorder", "jem_controller", "jem_plant")  # start order: subscribers first
SMOKE = {"minutes": 2.0 / 60.0, "sample_s": 0.25, "warmup_s": 0.0}  # what --smoke sets
# --gains paper: the scenario's gains, with the soak's own timeout and reader count.
PAPER_OVERRIDES = {"state_timeout_ms": 500.0, "wait_for_subscribers": 1}
# --gains soft: soft task gains and D_mc 1 (the shipped D_mc of 1000 N m s/rad on j6 is the
# delay-sensitive term) with the paper's G_M: offline, G_M = 50 lets the j3 mode grow
# by ~2.6x per 10 s until the run diverges at ~135 s; with 5000 the deflections stay
# at their 1e-6 rad level.
CONTROLLER_PARAMS = {
    "path": {"length_m": 0.05, "duration_s": 60.0},
    "gains": {"K_p": [10.0] * 6, "K_d": [5.0] * 6, "G_M": [5000.0] * 3, "D_mc": [1.0] * 9},
    "state_timeout_ms": 500.0,
    # The recorder matched before the first answer, as jem_sim sets it: an effort answered
    # before DDS discovery matched the recorder's reader (1.4 s of them once, under load)
    # would be missing from the bag and fail the "nothing lost" check.
    "wait_for_subscribers": 1,
}


def _controller_health(bag: Path) -> dict[str, str]:
    """The controller's last health values recorded in the bag (``answered``, ...)."""
    last: dict[str, str] = {}
    with BagReader(bag) as reader:
        for msg in reader.decoded(["/diagnostics"]):
            for s in msg.message.status:
                if s.name.startswith("jem_controller"):
                    values = {kv.key: kv.value for kv in s.values}
                    if "answered" in values:
                        last = values
    return last


def _slope_mb_per_min(samples: list[tuple[float, float]]) -> float | None:
    if len(samples) < 3:
        return None
    t = np.array([s[0] for s in samples]) / 60.0  # [min]
    mb = np.array([s[1] for s in samples])
    return float(np.polyfit(t, mb, 1)[0])


def soak(seconds: float, sample_s: float, warmup_s: float, gains: str = "paper") -> dict:
    domain = random.SystemRandom().randrange(1, 200)
    env = _env(domain)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "soak"
        ctl_params = Path(tmp) / "controller.yaml"
        overrides = PAPER_OVERRIDES if gains == "paper" else CONTROLLER_PARAMS
        ctl_params.write_text(yaml.safe_dump({"jem_controller": {"ros__parameters": overrides}}))
        # A later --params-file overrides an earlier one, parameter by parameter.
        ros = ["--ros-args", *(["--params-file", str(SCENARIO)] if gains == "paper" else [])]
        cmds = {
            "jem_recorder": [str(BIN / "jem_recorder"), *ros, "-p", f"output:={bag}"],
            "jem_controller": [str(BIN / "jem_controller"), *ros, "--params-file", str(ctl_params)],
            "jem_plant": [
                str(BIN / "jem_plant"),
                *ros,
                "-p",
                "mode:=realtime",
                "-p",
                f"end_time:={seconds:g}",
                "-p",
                "effort_timeout_ms:=500.0",
                "-p",
                "realtime_min_subscribers:=2",  # the controller and the recorder
            ],
        }
        logs = {name: open(Path(tmp) / f"{name}.log", "w") for name in NODES}  # noqa: SIM115
        try:
            run = run_realtime_nodes(cmds, env, seconds, sample_s, logs, stop_timeout_s=15.0)
        finally:
            for fh in logs.values():
                fh.close()
        rss, died, exit_codes = run.rss, run.died, run.exit_codes
        if run.plant_code is None:
            died["jem_plant"] = -1  # did not stop at its end_time
        elif run.plant_code != 0:
            died["jem_plant"] = run.plant_code
        tails = {name: (Path(tmp) / f"{name}.log").read_text().splitlines()[-3:] for name in died}
        figures = _bag_figures(bag) if (bag / "metadata.yaml").exists() else {}
        health = _controller_health(bag) if figures else {}
        # The controller's time starts at its first answer, up to ~1 ms after the plant's.
        summary = _summary(bag, seconds - 5e-3) if figures and gains == "paper" else None
    plant_values = figures.get("plant", {})
    published = int(plant_values.get("states_published", 0))
    memory = {}
    for name, samples in rss.items():
        after = [(t, mb) for t, mb in samples if t >= warmup_s]
        memory[name] = {
            "first_mb": round(after[0][1], 1) if after else None,
            "last_mb": round(after[-1][1], 1) if after else None,
            "growth_mb": round(after[-1][1] - after[0][1], 2) if len(after) >= 2 else None,
            "slope_mb_per_min": _slope_mb_per_min(after),
        }
    counts = figures.get("counts", {})
    lost = {t: published - counts.get(t, 0) for t in PLANT_TOPICS} if plant_values else {}
    answered = int(health.get("answered", 0))
    efforts_in_bag = counts.get("/jem/effort_command", 0)
    on_time = plant_values.get("on_time")
    return {
        "seconds": seconds,
        "gains": gains,
        "completed": None if summary is None else bool(summary["completed"]),
        "diverged_at": None if summary is None else summary["diverged_at"],
        "max_ee_pos_error_m": None if summary is None else summary["max_ee_pos_error_m"],
        # Efforts the plant took before its next state went out (the last state has none).
        "answered_in_cycle_fraction": (
            int(on_time) / max(published - 1, 1) if on_time is not None else None
        ),
        "memory": memory,
        "states_published": published,
        "bag_lost_states": lost,
        "efforts_answered": answered,
        "efforts_in_bag": efforts_in_bag,
        "efforts_received_by_plant": int(plant_values.get("efforts_received", 0)),
        "plant_counters": plant_values,
        "controller_health": health,
        "died": died,
        "died_log_tails": tails,
        "exit_codes": exit_codes,
    }


def verdict(fig: dict, max_growth_mb: float) -> list[str]:
    """Reasons the soak failed (empty: passed)."""
    problems = [f"{name} died (exit {rc})" for name, rc in fig["died"].items()]
    if fig["diverged_at"] is not None:
        problems.append(f"the controller diverged at {fig['diverged_at']:.3f} s")
    elif fig["completed"] is False:
        problems.append("the run did not complete")
    entries = int(fig["plant_counters"].get("safe_state_entries", 0))
    if fig["gains"] == "paper" and entries:
        problems.append(f"the plant entered its safe state {entries} times")
    problems += [
        f"{name} exited {rc} on SIGINT" for name, rc in fig["exit_codes"].items() if rc != 0
    ]
    if not fig["bag_lost_states"]:
        problems.append("no plant diagnostics in the bag")
    problems += [f"bag lost {n} of {t}" for t, n in fig["bag_lost_states"].items() if n != 0]
    # Every effort the plant received reached the bag too (the recorder lost none); the
    # plant's counter can only be ahead by what was in flight at its last diagnostics.
    if fig["efforts_in_bag"] < fig["efforts_received_by_plant"]:
        problems.append(
            f"bag holds {fig['efforts_in_bag']} efforts, "
            f"the plant received {fig['efforts_received_by_plant']}"
        )
    for name, m in fig["memory"].items():
        if m["growth_mb"] is not None and m["growth_mb"] > max_growth_mb:
            problems.append(f"{name} grew {m['growth_mb']} MB (> {max_growth_mb} MB)")
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="soak length [min]")
    ap.add_argument(
        "--gains",
        choices=("paper", "soft"),
        default="paper",
        help="paper: Sim 2's scenario (default); soft: a slow path, soft task gains",
    )
    ap.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period [s]")
    ap.add_argument("--warmup-s", type=float, default=20.0, help="excluded from growth [s]")
    ap.add_argument("--max-growth-mb", type=float, default=None, help="per node [MB] (default 10)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument("--smoke", action="store_true", help="a 2 s run that only checks the code")
    args = ap.parse_args(argv)
    if args.smoke:
        args.minutes, args.sample_s, args.warmup_s = (
            SMOKE["minutes"],
            SMOKE["sample_s"],
            SMOKE["warmup_s"],
        )
    if args.minutes <= 0 or args.sample_s <= 0:
        print("soak: --minutes and --sample-s must be positive", file=sys.stderr)
        return 2
    fig = soak(args.minutes * 60.0, args.sample_s, args.warmup_s, args.gains)
    max_growth_mb = args.max_growth_mb
    if max_growth_mb is None:
        max_growth_mb = math.inf if args.smoke else 10.0
    fig["problems"] = verdict(fig, max_growth_mb)
    text = json.dumps(fig, indent=2)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    for problem in fig["problems"]:
        print(f"soak: {problem}", file=sys.stderr)
    return 1 if fig["problems"] else 0


if __name__ == "__main__":
    sys.exit(main())
