"""The ROS graph: lockstep realtime factor, realtime jitter, bag loss, recorder rate, RSS.

Plant, controller and recorder run as separate processes in a private ROS domain, as a
user runs them:

- lockstep: ``jem_sim run SCENARIO --end-time T`` for a short and a long T; the
  realtime factor is (T_long - T_short) / (wall_long - wall_short), so process start-up,
  discovery and the bag's closing cancel out. The recorder's sustained rate is the
  difference of the bags' message counts over the same wall-time difference (it kept up
  with the graph, so this is a lower bound of what it can take).
- realtime: the three nodes started directly (``jem_sim`` runs the plant in lockstep),
  the plant with ``mode:=realtime`` for ``--realtime-s`` seconds. From the plant's last
  diagnostics in the bag: the 1 kHz loop's wake-up lateness p99/max (its jitter), late
  efforts (answers to an older state than the newest published) and cycles without a new
  effort, per step; bag loss is states the plant published minus states in the bag
  (joint and motor states; the realtime plant publishes no ``/clock``). The resident
  memory of each node is sampled from ``/proc`` once a second; its growth is the last
  sample minus the first one 5 s after the plant started (start-up allocations excluded).

    python bench/bench_graph.py [--realtime-s 20] [--rss-minutes 10] [--smoke]
    python bench/bench_graph.py --realtime-only --realtime-s 40 --reference   # Sim 2 whole

The realtime figures also give the share of states answered in their own cycle (the
plant's ``on_time`` over its states), the controller's answered and skipped counts, and
the run's summary (completed, end-effector errors); ``--reference`` adds the errors of
the same run offline (bitwise the lockstep run's) to compare with.

``--rss-minutes 10`` makes the realtime run the issue's 10-minute memory test.
``--smoke`` runs the same code for a fraction of a second of lockstep and 2 s of
realtime (no warm-up): it checks the bench works, its figures mean nothing.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from jem_msgs_py.bag import BagReader
from jem_msgs_py.diagnostics import status_values

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "params" / "scenarios" / "sim2.yaml"
BIN = Path(sys.executable).parent
PLANT_STATUS = "jem_plant: plant"
CONTROLLER_STATUS = "jem_controller"
# What the realtime plant publishes per cycle (/clock only in lockstep: realtime runs on
# the wall clock).
PLANT_TOPICS = ("/jem/joint_states", "/jem/motor_states")
# ``run()`` arguments of a smoke run (``--smoke``, ``run_all.py --smoke``).
SMOKE = {"realtime_s": 2.0, "lockstep_s": (0.1, 0.3), "warmup_s": 0.0, "sample_s": 0.25}


def _domain() -> int:
    """``ROS_DOMAIN_ID`` when set (a domain of one's own on a shared host), else a random one."""
    given = os.environ.get("ROS_DOMAIN_ID", "")
    return int(given) if given.isdigit() else random.SystemRandom().randrange(1, 200)


def _env(domain: int) -> dict[str, str]:
    return dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        RCUTILS_COLORIZED_OUTPUT="0",
        PYTHONUNBUFFERED="1",
    )


def _bag_figures(bag: Path) -> dict:
    """Message counts per topic, the plant's and the controller's last diagnostics values."""
    with BagReader(bag) as reader:
        counts = {name: t.message_count for name, t in reader.topics().items()}
        plant: dict[str, str] = {}
        controller: dict[str, str] = {}
        for m in reader.decoded(["/diagnostics"]):
            values = status_values(m.message, PLANT_STATUS)
            if values:
                plant = values
            values = status_values(m.message, CONTROLLER_STATUS)
            if values and "answered" in values:
                controller = values
    return {"counts": counts, "plant": plant, "controller": controller}


def _summary(bag: Path, end_time_s: float) -> dict:
    """``summary.json``'s figures of a Sim 2 bag (the runner's own code)."""
    from jem_bringup.runner.summary import collect_bag, summarize

    return summarize(
        collect_bag(bag),
        scenario="sim2",
        law="vsc",
        path_length_m=1.0,
        end_time_s=end_time_s,
        dt_s=1e-3,
        wall_s=end_time_s,
    )


def offline_reference(end_time_s: float, env: dict[str, str]) -> dict:
    """The end-effector errors of Sim 2 run offline for ``end_time_s``: bitwise the
    lockstep run's (``test/test_sim_equivalence.py``), without starting the graph."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "offline"
        args = [str(BIN / "jem_sim"), "run", str(SCENARIO), "--out", str(out), "--offline"]
        args += ["--end-time", f"{end_time_s:g}", "--quiet"]
        proc = subprocess.run(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        if proc.returncode != 0:
            raise RuntimeError(f"jem_sim --offline exited {proc.returncode}")
        s = _summary(out, end_time_s)
    return {
        "lockstep_completed": s["completed"],
        "lockstep_max_ee_pos_error_m": s["max_ee_pos_error_m"],
        "lockstep_max_ee_ori_error_rad": s["max_ee_ori_error_rad"],
    }


def _lockstep_run(end_time_s: float, out: Path, env: dict[str, str]) -> tuple[float, dict]:
    args = [str(BIN / "jem_sim"), "run", str(SCENARIO), "--out", str(out)]
    args += ["--end-time", f"{end_time_s:g}", "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.run(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"jem_sim exited {proc.returncode}: {proc.stderr.decode()[-300:]}")
    return wall, _bag_figures(out)


def lockstep(domain: int, short_s: float = 1.0, long_s: float = 4.0) -> dict:
    """Realtime factor and recorder rate of lockstep runs of Sim 2 (vsc)."""
    env = _env(domain)
    with tempfile.TemporaryDirectory() as tmp:
        w1, f1 = _lockstep_run(short_s, Path(tmp) / "short", env)
        w2, f2 = _lockstep_run(long_s, Path(tmp) / "long", env)
    dw = w2 - w1
    n1, n2 = sum(f1["counts"].values()), sum(f2["counts"].values())
    return {
        "lockstep_realtime_factor": (long_s - short_s) / dw,
        "recorder_msgs_per_s": (n2 - n1) / dw,
        "lockstep_wall_s": {f"{short_s:g}": w1, f"{long_s:g}": w2},
        "lockstep_bag_messages": n2,
    }


def _rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0  # kB -> MB
    except OSError:
        return None
    return None


STOP_ORDER = ("jem_plant", "jem_controller", "jem_recorder")


@dataclass
class NodeRun:
    """What :func:`run_realtime_nodes` saw of the node processes."""

    rss: dict[str, list[tuple[float, float]]]  # name -> (s after the start, VmRSS MB)
    died: dict[str, int] = field(default_factory=dict)  # exited before the plant: code
    plant_code: int | None = None  # None: the plant had not stopped by the deadline
    exit_codes: dict[str, int] = field(default_factory=dict)  # after the stop


def run_realtime_nodes(
    cmds: dict[str, list[str]],
    env: dict[str, str],
    seconds: float,
    sample_s: float,
    outputs: dict[str, Any] | None = None,
    stop_timeout_s: float = 10.0,
) -> NodeRun:
    """Start ``cmds`` in order, 1 s apart (the recorder and the controller subscribe
    before the plant); sample each node's resident memory every ``sample_s`` while
    ``jem_plant`` runs (at most ``seconds`` + 60 s); then SIGINT every node still
    running, plant first, and kill one that does not stop within ``stop_timeout_s``.
    ``outputs``: a file per node for its stdout and stderr (default: discarded)."""
    procs: dict[str, subprocess.Popen] = {}
    run = NodeRun(rss={name: [] for name in cmds})
    try:
        for name, cmd in cmds.items():
            out = outputs[name] if outputs else subprocess.DEVNULL
            procs[name] = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)
            time.sleep(1.0)
        t0 = time.monotonic()
        plant = procs["jem_plant"]
        while plant.poll() is None and time.monotonic() - t0 < seconds + 60.0:
            now = time.monotonic() - t0
            for name, proc in procs.items():
                if proc.poll() is not None:
                    run.died.setdefault(name, proc.returncode)
                    continue
                mb = _rss_mb(proc.pid)
                if mb is not None:
                    run.rss[name].append((now, mb))
            time.sleep(sample_s)
        run.plant_code = plant.poll()
        for name, proc in procs.items():
            if name != "jem_plant" and proc.poll() is not None:
                run.died.setdefault(name, proc.returncode)
        run.died.pop("jem_plant", None)  # its end is plant_code
    finally:
        for name in STOP_ORDER:
            proc = procs.get(name)
            if proc is None:
                continue
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=stop_timeout_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            run.exit_codes[name] = proc.returncode
    return run


def realtime(
    domain: int,
    seconds: float,
    warmup_s: float = 5.0,
    sample_s: float = 1.0,
    rt_priority: int = 0,
    pin_cpus: bool = False,
) -> dict:
    """Answers in their own cycle, jitter, late efforts, bag loss, RSS growth, and the
    run's summary (completion, end-effector error) of a realtime run of Sim 2.

    ``rt_priority`` > 0: the plant's and the controller's loops on SCHED_FIFO at that
    priority (their ``realtime_priority`` parameter), where the system permits it.
    ``pin_cpus``: the plant's loop on CPU 0 and the controller's on CPU 1 (their
    ``cpu_affinity``; the recorder and the DDS threads stay unpinned)."""
    env = _env(domain)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "realtime"
        ros = ["--ros-args", "--params-file", str(SCENARIO)]
        sched = ["-p", f"realtime_priority:={rt_priority}"] if rt_priority else []
        pin = {
            name: ["-p", f"cpu_affinity:=[{cpu}]"] if pin_cpus else []
            for name, cpu in (("p", 0), ("c", 1))
        }
        cmds = {
            "jem_recorder": [str(BIN / "jem_recorder"), *ros, "-p", f"output:={bag}"],
            "jem_controller": [str(BIN / "jem_controller"), *ros, *sched, *pin["c"]],
            "jem_plant": [
                str(BIN / "jem_plant"),
                *ros,
                *sched,
                *pin["p"],
                "-p",
                "mode:=realtime",
                "-p",
                f"end_time:={seconds:g}",
                "-p",
                "realtime_min_subscribers:=2",  # the controller and the recorder
            ],
        }
        run = run_realtime_nodes(cmds, env, seconds, sample_s=sample_s)
        if run.plant_code is None:
            raise RuntimeError("jem_plant did not stop at its end_time")
        if run.plant_code != 0:
            raise RuntimeError(f"jem_plant exited {run.plant_code}")
        if run.exit_codes["jem_recorder"] != 0:
            raise RuntimeError(f"jem_recorder exited {run.exit_codes['jem_recorder']}")
        rss = run.rss
        figures = _bag_figures(bag)
        # The realtime controller's time starts at its first answer, up to ~1 ms after the
        # plant's: allow 5 ms at the end.
        summary = _summary(bag, seconds - 5e-3)
    p, c = figures["plant"], figures["controller"]
    if not p:
        raise RuntimeError("no plant diagnostics in the bag")
    steps = max(int(p["steps"]), 1)
    published = int(p["states_published"])
    growth = {}
    for name, samples in rss.items():
        after = [mb for t, mb in samples if t >= warmup_s]
        growth[name] = after[-1] - after[0] if len(after) >= 2 else None
    states = max(published - 1, 1)  # the last state has no next cycle to be answered in
    return {
        "realtime_seconds": seconds,
        # Efforts the plant took before its next state went out (plant counter on_time).
        "answered_in_cycle_fraction": int(p["on_time"]) / states if "on_time" in p else None,
        "controller_answered": int(c["answered"]) if c else None,
        "controller_skipped": int(c["skipped"]) if c else None,
        "controller_exit": run.died.get("jem_controller", run.exit_codes.get("jem_controller")),
        "completed": bool(summary["completed"]),
        "diverged_at": summary["diverged_at"],
        "max_ee_pos_error_m": summary["max_ee_pos_error_m"],
        "max_ee_ori_error_rad": summary["max_ee_ori_error_rad"],
        "realtime_jitter_p99_us": float(p["cycle_late_p99_us"]),
        "realtime_jitter_max_us": float(p["cycle_late_max_us"]),
        "late_effort_fraction": int(p["late"]) / steps,
        "missing_effort_fraction": int(p["missing"]) / steps,
        "overruns": int(p["overruns"]),
        "realtime_steps": steps,
        "bag_loss": sum(published - figures["counts"].get(t, 0) for t in PLANT_TOPICS),
        "bag_loss_by_topic": {t: published - figures["counts"].get(t, 0) for t in PLANT_TOPICS},
        "efforts_received": int(p["efforts_received"]),
        "efforts_applied": int(p["efforts_applied"]),
        "rss_growth_mb": growth,
        "rss_window_s": max(seconds - warmup_s, 0.0),
    }


def run(
    realtime_s: float = 20.0,
    lockstep_s: tuple[float, float] = (1.0, 4.0),
    warmup_s: float = 5.0,
    sample_s: float = 1.0,
) -> dict:
    """The lockstep figures (runs of ``lockstep_s`` [s]) and the realtime ones."""
    domain = _domain()
    return {
        **lockstep(domain, *lockstep_s),
        **realtime(domain, realtime_s, warmup_s, sample_s),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realtime-s", type=float, default=20.0, help="realtime run length [s]")
    ap.add_argument("--rss-minutes", type=float, default=None, help="realtime run of N minutes")
    ap.add_argument("--realtime-only", action="store_true", help="skip the lockstep runs")
    ap.add_argument("--smoke", action="store_true", help="a short run that only checks the code")
    ap.add_argument(
        "--reference",
        action="store_true",
        help="also run Sim 2 offline for as long (= lockstep, bit for bit): its EE errors",
    )
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        help="with --realtime-only: SCHED_FIFO priority of the plant and controller loops "
        "(0: the normal scheduler)",
    )
    ap.add_argument(
        "--pin-cpus",
        action="store_true",
        help="with --realtime-only: the plant's loop on CPU 0, the controller's on CPU 1",
    )
    args = ap.parse_args(argv)
    if not 0 <= args.rt_priority <= 99:
        print("bench_graph: --rt-priority must be in 0..99", file=sys.stderr)
        return 2
    if (args.rt_priority or args.pin_cpus) and not args.realtime_only:
        print(
            "bench_graph: --rt-priority and --pin-cpus apply to --realtime-only runs",
            file=sys.stderr,
        )
        return 2
    seconds = args.rss_minutes * 60.0 if args.rss_minutes else args.realtime_s
    kwargs: dict[str, Any] = {}
    if args.smoke:
        kwargs = dict(SMOKE)
        seconds = kwargs.pop("realtime_s")
    elif not seconds > 6.0:  # the RSS growth is measured after a 5 s warm-up
        print("bench_graph: the realtime run must be longer than 6 s", file=sys.stderr)
        return 2
    try:
        if args.realtime_only:
            kwargs.pop("lockstep_s", None)
            figures = realtime(
                _domain(), seconds, rt_priority=args.rt_priority, pin_cpus=args.pin_cpus, **kwargs
            )
        else:
            figures = run(seconds, **kwargs)
        if args.reference:
            figures.update(offline_reference(seconds, _env(_domain())))
    except RuntimeError as exc:
        print(f"bench_graph: {exc}", file=sys.stderr)
        return 1
    for key, value in figures.items():
        print(f"{key:28s} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
