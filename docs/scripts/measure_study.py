"""Which singularity measure predicts the failure of vsc? Offline runs with the library.

Runs the paper's scenarios (Sim 1: rmc 1 m, Sim 2: vsc 1 m, Sim 3: vsc 3 m, Sim 4: mcc 3 m
with the manual window 8-15 s) on the plant model in lockstep at 1 ms, logs every candidate
measure of :mod:`jem_controller.measures` every 10 ms, and prints a summary: how each run
ended, and each measure's minimum (with its time) and value at the end. With ``--csv DIR``
each run's log is written as ``DIR/<sim>.csv``; with ``--plot FILE`` a figure of the measures.

    python docs/scripts/measure_study.py [--sims sim2 sim3] [--csv out/] [--plot fig.png]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
from pathlib import Path

import numpy as np

from jem_controller.config import ControllerConfig, PathSpec, SwitchingSpec
from jem_controller.controller import Controller
from jem_controller.measures import Measures
from jem_description.model import Q0, load_model
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams
from jem_msgs_py import status

DT = 1e-3  # [s]
LOG_EVERY = 10  # steps
T_END = 40.0  # [s]

SIMS: dict[str, ControllerConfig] = {
    "sim1": ControllerConfig(law="rmc", path=PathSpec(length_m=1.0)),
    "sim2": ControllerConfig(law="vsc", path=PathSpec(length_m=1.0)),
    "sim3": ControllerConfig(law="vsc", path=PathSpec(length_m=3.0)),
    "sim4": ControllerConfig(
        law="mcc",
        path=PathSpec(length_m=3.0),
        switching=SwitchingSpec(mode="manual", t_in=8.0, t_out=15.0),
    ),
}
MEASURE_NAMES = tuple(Measures.__dataclass_fields__)
COLUMNS = (
    "t",
    "mode",
    *MEASURE_NAMES,
    "ee_pos_error_m",
    "ee_ori_error_rad",
    "tau_max_abs_nm",
    "deflection2_deg",
    "deflection3_deg",
    "qd_m_max",
    "p_z",
)


def run(
    model, config: ControllerConfig, t_end: float = T_END, q0: np.ndarray = Q0
) -> tuple[np.ndarray, str | None]:
    """One closed-loop run; returns the log (rows of COLUMNS) and the divergence, if any."""
    plant = FlexibleJointPlant(model, PlantParams.from_model(model), q0)
    ctrl = Controller(model, config, plant.q)
    n_events = 0
    rows = []
    diverged = None
    for k in range(round(t_end / DT) + 1):
        out = ctrl.step(k * DT, plant.q, plant.v)
        if k % LOG_EVERY == 0 or out.diverged:
            m = ctrl.last_measures
            st = out.status
            defl = np.rad2deg(plant.deflection)
            rows.append(
                (
                    k * DT,
                    st[status.MODE],
                    *(getattr(m, n) for n in MEASURE_NAMES),
                    st[status.EE_POS_ERROR],
                    st[status.EE_ORI_ERROR],
                    st[status.TAU_MAX_ABS],
                    defl[1],
                    defl[2],
                    float(np.abs(plant.v[3:]).max()),
                    out.momentum[2],
                )
            )
        for event in ctrl.events[n_events:]:
            print(f"   switch {event}")
        n_events = len(ctrl.events)
        if out.diverged:
            diverged = out.diverged
            break
        plant.step(out.tau)
    return np.array(rows), diverged


def summarise(name: str, log: np.ndarray, diverged: str | None) -> None:
    col = {c: i for i, c in enumerate(COLUMNS)}
    t = log[:, 0]
    defl = np.abs(log[:, [col["deflection2_deg"], col["deflection3_deg"]]]).max()
    print(f"== {name}: {'DIVERGED ' + diverged if diverged else f'completed {t[-1]:.1f} s'}")
    print(
        f"   max pos err {log[:, col['ee_pos_error_m']].max():.3g} m, "
        f"max ori err {log[:, col['ee_ori_error_rad']].max():.3g} rad, "
        f"max |tau| {np.nanmax(log[:, col['tau_max_abs_nm']]):.3g} N m, "
        f"max |defl2,3| {defl:.3g} deg,"
        f" max |qd_m| {log[:, col['qd_m_max']].max():.3g} rad/s"
    )
    for n in MEASURE_NAMES:
        x = log[:, col[n]]
        i = int(np.nanargmin(np.abs(x)))
        print(
            f"   {n:16s} start {x[0]: .3e}  min|.| {abs(x[i]):.3e} at {t[i]:6.2f} s"
            f"  end {x[-1]: .3e}"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sims", nargs="+", default=["sim2", "sim3"], choices=sorted(SIMS))
    ap.add_argument("--t-end", type=float, default=T_END, help="run length [s]")
    ap.add_argument(
        "--q0-deg", type=float, nargs=12, help="initial configuration j1..j12 [deg] (default Q0)"
    )
    ap.add_argument("--direction", type=float, nargs=3, help="path direction (default +z)")
    ap.add_argument("--length", type=float, help="path length [m] (default: the sim's)")
    ap.add_argument(
        "--auto",
        nargs=3,
        metavar=("MEASURE", "ENTER_BELOW", "EXIT_ABOVE"),
        help="run the sims as law mcc with automatic switching on this measure",
    )
    ap.add_argument("--dwell", type=float, default=0.5, help="min dwell with --auto [s]")
    ap.add_argument("--csv", type=Path, help="directory for one CSV log per run")
    ap.add_argument("--plot", type=Path, help="write a figure of the measures to this file")
    args = ap.parse_args(argv)
    model = load_model()
    q0 = Q0 if args.q0_deg is None else np.deg2rad(args.q0_deg)
    logs = {}
    for name in args.sims:
        cfg = SIMS[name]
        path = cfg.path
        if args.direction is not None or args.length is not None:
            path = PathSpec(
                direction=path.direction if args.direction is None else np.array(args.direction),
                length_m=path.length_m if args.length is None else args.length,
                duration_s=path.duration_s,
            )
            cfg = dataclasses.replace(cfg, path=path)
        if args.auto is not None:
            sw = SwitchingSpec(
                mode="auto",
                measure=args.auto[0],
                enter_below=float(args.auto[1]),
                exit_above=float(args.auto[2]),
                min_dwell_s=args.dwell,
            )
            cfg = dataclasses.replace(cfg, law="mcc", switching=sw)
        log, diverged = run(model, cfg, args.t_end, q0)
        logs[name] = log
        summarise(name, log, diverged)
        if args.csv:
            args.csv.mkdir(parents=True, exist_ok=True)
            with open(args.csv / f"{name}.csv", "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(COLUMNS)
                w.writerows(log.tolist())
    if args.plot:
        plot(logs, args.plot)
    return 0


def plot(logs: dict[str, np.ndarray], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in MEASURE_NAMES if n not in ("det_a",)] + ["det_a", "ee_pos_error_m"]
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.0 * len(names)), sharex=True)
    for name, log in logs.items():
        for ax, n in zip(axes, names, strict=True):
            y = np.abs(log[:, COLUMNS.index(n)])
            ax.semilogy(log[:, 0], np.maximum(y, 1e-30), label=name)
            ax.set_ylabel(n, fontsize=8)
    axes[0].legend()
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)


if __name__ == "__main__":
    sys.exit(main())
