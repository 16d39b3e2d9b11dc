"""Regenerate docs/results.md's numbers and figures: the paper's Sims 1-4 and sim4_auto.

    python docs/scripts/reproduce.py [--graph] [--bags bags] [--figures docs/figures]
        [--end-time S]

Runs every scenario with ``jem_sim run`` (offline by default, bitwise equal to the
ROS graph; ``--graph`` runs them as ROS processes), draws the equivalents of the
paper's Figs. 4 and 5 with ``jem_plot``, and prints the results table in Markdown,
with the times where det A changes sign (read from each bag's status).
``--end-time`` cuts every run short (a smoke run: write the bags and figures elsewhere).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from jem_msgs_py import status, topics
from jem_msgs_py.bag import BagReader

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("sim1", "sim2", "sim3", "sim4", "sim4_auto")
FIGURES = (
    ("fig4_sim1_vs_sim2.png", ("sim1", "sim2"), "Sim 1 (rmc) vs Sim 2 (vsc), 1 m"),
    ("fig5_sim3_vs_sim4.png", ("sim3", "sim4"), "Sim 3 (vsc) vs Sim 4 (mcc 8-15 s), 3 m"),
    (
        "fig5_sim3_vs_sim4_auto.png",
        ("sim3", "sim4_auto"),
        "Sim 3 (vsc) vs sim4_auto (mcc on det A), 3 m",
    ),
)


def _bin(name: str) -> str:
    return str(Path(sys.executable).with_name(name))


def det_a_sign_changes(bag: Path) -> list[float]:
    """Times [s] where the status' raw det A changes sign."""
    t, det = [], []
    with BagReader(bag) as reader:
        for _, msg, log_ns in reader.decoded([topics.resolve(topics.STATUS)]):
            t.append(log_ns * 1e-9)
            det.append(msg.data[status.DET_A])
    t_arr, d_arr = np.asarray(t), np.asarray(det)
    flips = np.nonzero(np.sign(d_arr[1:]) * np.sign(d_arr[:-1]) < 0)[0]
    return [round(float(t_arr[i + 1] - t_arr[0]), 3) for i in flips]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graph", action="store_true", help="run through the ROS graph")
    parser.add_argument("--bags", type=Path, default=ROOT / "bags")
    parser.add_argument("--figures", type=Path, default=ROOT / "docs" / "figures")
    parser.add_argument(
        "--end-time", type=float, default=None, help="stop every run at S [s] (default: 40)"
    )
    args = parser.parse_args(argv)
    if args.end_time is not None and not args.end_time > 0.0:
        print("reproduce: --end-time must be > 0", file=sys.stderr)
        return 2
    rows = []
    for name in SCENARIOS:
        out = args.bags / name
        cmd = [_bin("jem_sim"), "run", str(ROOT / "params" / "scenarios" / f"{name}.yaml")]
        cmd += ["--out", str(out), "--quiet"] + ([] if args.graph else ["--offline"])
        if args.end_time is not None:
            cmd += ["--end-time", f"{args.end_time:g}"]
        rc = subprocess.run(cmd, check=False).returncode
        if rc not in (0, 3):  # 3: a detected divergence, an outcome like any other
            print(f"reproduce: {name}: jem_sim exited {rc}", file=sys.stderr)
            return 1
        s = json.loads((out / "summary.json").read_text())
        rows.append((name, s, det_a_sign_changes(out)))
    args.figures.mkdir(parents=True, exist_ok=True)
    for fig, runs, title in FIGURES:
        bags = [str(args.bags / r) for r in runs]
        cmd = [_bin("jem_plot"), *bags, "-o", str(args.figures / fig), "--title", title]
        subprocess.run(cmd, check=True)
    print(
        "| scenario | law | outcome | max EE pos. error [m] | max ori. error [rad] |"
        " max deflection j2, j3 [deg] | mcc intervals [s] | det A sign changes [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, s, flips in rows:
        outcome = "completes" if s["completed"] else f"diverges at {s['diverged_at']:.2f} s"
        defl = ", ".join(f"{np.degrees(d):.2f}" for d in s["max_deflection_rad"][1:])
        mcc = ", ".join(f"{a:.2f}-{b:.2f}" for a, b in s["switch_intervals"]) or "-"
        print(
            f"| {name} | {s['law']} | {outcome} | {s['max_ee_pos_error_m']:.2e} |"
            f" {s['max_ee_ori_error_rad']:.2e} | {defl} | {mcc} |"
            f" {', '.join(f'{f:.2f}' for f in flips) or '-'} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
