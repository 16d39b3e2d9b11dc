"""Regenerate docs/results.md's numbers and figures: the paper's Sims 1-4 and sim4_auto.

    python docs/scripts/reproduce.py [--scenarios params/scenarios] [--label L] [--graph]
        [--bags bags] [--figures docs/figures] [--end-time S]
    python docs/scripts/reproduce.py --params params/models/identified_g003c06.json
        [--label identified] [--bags bags] [--figures docs/figures] [--end-time S]

Runs every scenario of a folder (default params/scenarios, the default model;
params/scenarios/estimate is the public estimate) with ``jem_sim run`` (offline by
default, bitwise equal to the ROS graph; ``--graph`` runs them as ROS processes), draws
the equivalents of the paper's Figs. 4 and 5 with ``jem_plot``, and prints the results
table in Markdown, with the times where det A changes sign (read from each bag's status).
With ``--label L`` the bags go to ``BAGS/L/SCENARIO`` and the figures are named
``fig4_L_sim1_vs_sim2.png`` and so on.

``--params FILE`` runs the five scenarios on the model of a parameter file instead (the
format ``jem_identify evaluate --params`` reads), with the laws in ``restricted_printed``:
the same runs as ``jem_identify evaluate`` (its code: :func:`jem_bringup.identify.
evaluate_many`, offline), each writing its bag to ``BAGS/LABEL/SCENARIO`` (LABEL default:
identified); the table is followed by the objective and which of the paper's five
statements hold.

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
# (figure name with {label}, the two runs, title)
FIGURES = (
    ("fig4{label}_sim1_vs_sim2.png", ("sim1", "sim2"), "Sim 1 (rmc) vs Sim 2 (vsc), 1 m"),
    ("fig5{label}_sim3_vs_sim4.png", ("sim3", "sim4"), "Sim 3 (vsc) vs Sim 4 (mcc 8-15 s), 3 m"),
    (
        "fig5{label}_sim3_vs_sim4_auto.png",
        ("sim3", "sim4_auto"),
        "Sim 3 (vsc) vs sim4_auto (mcc on det A), 3 m",
    ),
)
LABEL_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789_-")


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


def _scenario_runs(args: argparse.Namespace) -> list[Path] | None:
    """The five scenarios of ``--scenarios`` with ``jem_sim run``; their bag folders."""
    outs = []
    for name in SCENARIOS:
        out = args.bags / (args.label or "") / name
        cmd = [_bin("jem_sim"), "run", str(args.scenarios / f"{name}.yaml")]
        cmd += ["--out", str(out), "--quiet"] + ([] if args.graph else ["--offline"])
        if args.end_time is not None:
            cmd += ["--end-time", f"{args.end_time:g}"]
        rc = subprocess.run(cmd, check=False).returncode
        if rc not in (0, 3):  # 3: a detected divergence, an outcome like any other
            print(f"reproduce: {name}: jem_sim exited {rc}", file=sys.stderr)
            return None
        outs.append(out)
    return outs


def _model_runs(args: argparse.Namespace, x: np.ndarray) -> tuple[list[Path], dict] | None:
    """The five scenarios on the model ``x``, laws in restricted_printed, exactly as
    ``jem_identify evaluate`` runs them (one engine worker), bags in BAGS/LABEL/."""
    from jem_bringup import identify

    (rec,) = identify.evaluate_many(
        [(args.label, x)],
        scenario_dir=ROOT / identify.DEFAULT_SCENARIO_DIR,
        end_time=args.end_time,
        workers=1,
        bag_dir=args.bags,
    )
    for name in SCENARIOS:
        row = rec["rows"][name]
        if row.get("outcome") in ("error", "crashed"):
            print(f"reproduce: {name}: the run raised: {row.get('reason')}", file=sys.stderr)
            return None
    return [args.bags / args.label / name for name in SCENARIOS], rec


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graph", action="store_true", help="run through the ROS graph")
    parser.add_argument("--bags", type=Path, default=ROOT / "bags")
    parser.add_argument("--figures", type=Path, default=ROOT / "docs" / "figures")
    parser.add_argument(
        "--end-time", type=float, default=None, help="stop every run at S [s] (default: 40)"
    )
    parser.add_argument(
        "--params",
        default=None,
        help="JSON of model parameters (jem_identify's format): that model, restricted_printed",
    )
    parser.add_argument(
        "--scenarios",
        type=Path,
        default=ROOT / "params" / "scenarios",
        help="folder of sim1.yaml .. sim4_auto.yaml (default: params/scenarios)",
    )
    parser.add_argument(
        "--label",
        default=None,
        help="names the bag folder and the figures (default: none; identified with --params)",
    )
    args = parser.parse_args(argv)
    if args.end_time is not None and not args.end_time > 0.0:
        print("reproduce: --end-time must be > 0", file=sys.stderr)
        return 2
    if args.params is not None and args.label is None:
        args.label = "identified"
    if args.label is not None and (not args.label or not set(args.label) <= LABEL_CHARS):
        print(
            f"reproduce: --label {args.label!r}: use lower-case letters, digits, _ and -",
            file=sys.stderr,
        )
        return 2
    label = f"_{args.label}" if args.label else ""
    record = None
    if args.params is None:
        missing = [n for n in SCENARIOS if not (args.scenarios / f"{n}.yaml").is_file()]
        if missing:
            print(f"reproduce: --scenarios {args.scenarios}: no {missing[0]}.yaml", file=sys.stderr)
            return 2
        bags = _scenario_runs(args)
    else:
        from jem_bringup import identify
        from jem_msgs_py.cli_errors import UserError

        if args.graph:
            print("reproduce: --params runs offline only; drop --graph", file=sys.stderr)
            return 2
        try:
            x = identify.read_params(args.params)
        except UserError as exc:
            print(f"reproduce: {exc}", file=sys.stderr)
            return 2
        runs = _model_runs(args, x)
        bags, record = (None, None) if runs is None else runs
    if bags is None:
        return 1
    rows = [
        (name, json.loads((out / "summary.json").read_text()), det_a_sign_changes(out))
        for name, out in zip(SCENARIOS, bags, strict=True)
    ]
    by_name = dict(zip(SCENARIOS, bags, strict=True))
    args.figures.mkdir(parents=True, exist_ok=True)
    for fig, runs, title in FIGURES:
        if record is not None:
            title = f"{title}; {Path(args.params).stem}, restricted_printed"
        cmd = [_bin("jem_plot"), *(str(by_name[r]) for r in runs)]
        cmd += ["-o", str(args.figures / fig.format(label=label)), "--title", title]
        subprocess.run(cmd, check=True)
    print(
        "| scenario | law | outcome | max EE pos. error [m] | max ori. error [rad] |"
        " max deflection j2, j3 [deg] | mcc intervals [s] | det A sign changes [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, s, flips in rows:
        if s["completed"]:
            outcome = "completes"
        elif s["diverged_at"] is not None:
            outcome = f"diverges at {s['diverged_at']:.2f} s"
        else:  # stopped early without the controller's divergence (e.g. a refused effort)
            outcome = f"stops at {s['sim_time_s']:.2f} s"
        defl = ", ".join(f"{np.degrees(d):.2f}" for d in s["max_deflection_rad"][1:])
        mcc = ", ".join(f"{a:.2f}-{b:.2f}" for a, b in s["switch_intervals"]) or "-"
        print(
            f"| {name} | {s['law']} | {outcome} | {s['max_ee_pos_error_m']:.2e} |"
            f" {s['max_ee_ori_error_rad']:.2e} | {defl} | {mcc} |"
            f" {', '.join(f'{f:.2f}' for f in flips) or '-'} |"
        )
    if record is not None:
        from jem_bringup import identify

        held = identify.outcomes(record["terms"])
        print(
            f"\nmodel {args.params}, laws in {identify.NULL_SPACE}; objective f = {record['f']:.4f}"
        )
        for statement, ok in held.items():
            print(f"- {statement}: {'holds' if ok else 'does not hold'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
