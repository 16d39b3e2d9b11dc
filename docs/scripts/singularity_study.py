#!/usr/bin/env python3
"""Singularity study: the paper's Sims 1-4 with the plant and controller on the public-estimate
model (docs/model.md; ``--urdf`` for another, e.g. the default identified one), and the
candidate singularity measures along each run (see docs/singularity-study.md).

For each simulation the script runs ``FlexibleJointPlant`` + ``Controller`` in one process
(no ROS, the offline runner's loop without the bag), samples every candidate measure of
``jem_controller.measures`` plus two diagnostics computed here, and prints:

- the outcome: completed or diverged (time, reason), J_m conditioning at the end or failure,
  max deflection of j1..j3, max end-effector position / orientation error;
- the measures at t = 0, 5, 8, 10, 12, 15 s and at the failure (or the end).

The two extra diagnostics:

- ``hmm_sigma_ratio``: sigma_min / sigma_max of H_Mm (3x9). The printed vsc (27) inverts
  only J_m and H_Mm, so only J_m (kinematic) or H_Mm can make it blow up.
- ``vib_growth``: the largest real part [1/s] of the eigenvalues of the macro vibration loop
  that vsc closes, linearised at the sampled state with the mini-arm accelerations imposed:
  H_M dd(q_M) + (D_M + H_Mm N_J H_Mm^+ G_M) d(q_M) + K_M (q_M - q_M0) = 0, N_J = U - J_m^+ J_m
  (eqs. (17), (22), (27)). Positive means vsc itself feeds the vibration at that state.

Optional model variants (written to a temporary URDF, the packaged file is not touched):
``--sfa-mount-deg PHI`` turns the SFA about the wrist-roll axis (origin rpy of j7), which
is the same as starting j7 at PHI instead of the paper's 0 deg; ``--j7-xyz X Y Z`` moves z7
relative to z6 (e.g. ``0.75 0.1 0``: the 0.1 m displacement out of the arm's plane instead of
in it); ``--urdf`` takes any file.
``--vsc FORM`` sets the controller's null-space form (``ControllerConfig.null_space``) for
every simulation: ``restricted_printed`` replaces H_Mm^+ in (27) by N_J (H_Mm N_J)^+ (and
J_m^+ in (24) by (J_m N_H)^+), ``restricted`` also takes the task-priority right-hand side,
with which both constraints hold exactly (docs/controller.md, "The null-space forms").

Run (about 10-20 s of CPU per simulated 40 s)::

    python docs/scripts/singularity_study.py --figure docs/figures/singularity_study.png
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jem_controller.config import NULL_SPACES, ControllerConfig, Gains, PathSpec, SwitchingSpec
from jem_controller.controller import Controller
from jem_controller.quantities import Quantities
from jem_description.model import Q0, ModelError, estimate_urdf_path, load_model
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams

SAMPLE_TIMES = (0.0, 5.0, 8.0, 10.0, 12.0, 15.0)  # [s], the table's columns
MEASURE_NAMES = (
    "det_a",
    "det_a_rownorm",
    "det_a_relative",
    "a_sigma_ratio",
    "vs_sigma_ratio",
    "ax_sigma_ratio",
    "jm_sigma_ratio",
    "hmm_sigma_ratio",
    "vib_growth",
)

# The paper's four simulations (section 5.1): law, path length [m], manual switching.
SIMS = {
    1: ("rmc", 1.0, None),
    2: ("vsc", 1.0, None),
    3: ("vsc", 3.0, None),
    4: ("mcc", 3.0, (8.0, 15.0)),
}


@dataclass
class Run:
    """One simulation's samples and outcome."""

    sim: int
    law: str
    length_m: float
    t: list[float] = field(default_factory=list)
    measures: dict[str, list[float]] = field(default_factory=dict)
    deflection_deg: list[np.ndarray] = field(default_factory=list)
    ee_pos_error_m: list[float] = field(default_factory=list)
    mode: list[int] = field(default_factory=list)
    diverged_at: float | None = None
    reason: str | None = None
    max_deflection_deg: np.ndarray = field(default_factory=lambda: np.zeros(3))
    max_pos_error_m: float = 0.0
    max_ori_error_rad: float = 0.0


def vibration_growth(Q: Quantities, gains: Gains, params: PlantParams) -> float:
    """Largest real part [1/s] of the linearised macro loop closed by vsc (see module doc)."""
    J, H = Q.J_m, Q.H_Mm
    N_J = np.eye(9) - np.linalg.pinv(J) @ J
    C = np.diag(params.damping_macro) + H @ N_J @ np.linalg.pinv(H) @ np.diag(gains.G_M)
    Minv = np.linalg.inv(Q.H_M)  # [1/(kg m^2)]
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ np.diag(params.stiffness), -Minv @ C]])
    return float(np.max(np.linalg.eigvals(A).real))


def sigma_ratio(A: np.ndarray) -> float:
    s = np.linalg.svd(A, compute_uv=False)
    return float(s[-1] / s[0])


def run_sim(
    model, sim: int, end_time: float, sample_every: int, null_space: str, progress: bool
) -> Run:
    law, length, switch = SIMS[sim]
    switching = (
        SwitchingSpec(mode="manual", t_in=switch[0], t_out=switch[1]) if switch else SwitchingSpec()
    )
    config = ControllerConfig(
        law=law,
        path=PathSpec(length_m=length),
        switching=switching,
        null_space=null_space,
    )
    params = PlantParams.from_model(model)
    plant = FlexibleJointPlant(model, params, Q0)
    ctrl = Controller(model, config, Q0)
    run = Run(sim=sim, law=law, length_m=length)
    run.measures = {name: [] for name in MEASURE_NAMES}
    dt_ns = round(params.dt * 1e9)
    n_steps = round(end_time / params.dt)
    for k in range(n_steps + 1):
        t = k * dt_ns * 1e-9  # [s], integer-nanosecond clock as the runner uses
        q, v = plant.q, plant.v
        out = ctrl.step(t, q, v)
        defl = np.rad2deg(q[:3] - Q0[:3])  # motor side held at q0 [deg]
        run.max_deflection_deg = np.maximum(run.max_deflection_deg, np.abs(defl))
        st = out.status
        run.max_pos_error_m = max(run.max_pos_error_m, float(st[4]))
        run.max_ori_error_rad = max(run.max_ori_error_rad, float(st[5]))
        if k % sample_every == 0 or out.diverged:
            Q, m = ctrl.last_quantities, ctrl.last_measures
            values = m.as_dict()
            values["hmm_sigma_ratio"] = sigma_ratio(Q.H_Mm)
            values["vib_growth"] = vibration_growth(Q, config.gains, params)
            for name in MEASURE_NAMES:
                run.measures[name].append(float(values[name]))
            run.t.append(t)
            run.deflection_deg.append(defl)
            run.ee_pos_error_m.append(float(st[4]))
            run.mode.append(int(out.mode))
        if progress and k % 5000 == 0:
            print(f"  sim {sim}: t = {t:5.1f} s", file=sys.stderr, flush=True)
        if out.diverged:
            run.diverged_at, run.reason = t, out.diverged
            break
        plant.step(out.tau)
    return run


def sample_index(run: Run, t: float) -> int:
    return int(np.argmin(np.abs(np.asarray(run.t) - t)))


def crossings(run: Run) -> str:
    """Sample times [s] at which raw det A has changed sign since the previous sample."""
    d = np.sign(np.asarray(run.measures["det_a"]))
    t = np.asarray(run.t)[1:][d[1:] != d[:-1]]
    return ", ".join(f"{x:.1f}" for x in t) if t.size else "none"


def print_report(runs: list[Run]) -> None:
    print(
        "sim law  path  outcome                         J_m ratio  max defl j1,j2,j3 [deg]"
        "   max pos err [m]  max ori err [rad]"
    )
    for r in runs:
        outcome = (
            "completed"
            if r.diverged_at is None
            else f"diverged {r.diverged_at:6.3f} s ({r.reason})"
        )
        jm = r.measures["jm_sigma_ratio"][-1]
        d = ", ".join(f"{x:.3f}" for x in r.max_deflection_deg)
        print(
            f"{r.sim:>3} {r.law:4} {r.length_m:3.1f} m  {outcome[:31]:31} {jm:9.4f}  {d:25}"
            f"  {r.max_pos_error_m:15.2e}  {r.max_ori_error_rad:17.2e}"
        )
    for r in runs:
        last = "fail" if r.diverged_at is not None else "end"
        cols = [f"t={t:g}" for t in SAMPLE_TIMES] + [f"{last} {r.t[-1]:.2f}"]
        print(f"\nSim {r.sim} ({r.law}, {r.length_m:g} m): measures")
        print(f"{'measure':17}" + "".join(f"{c:>12}" for c in cols))
        idx = [sample_index(r, t) for t in SAMPLE_TIMES] + [len(r.t) - 1]
        for name in MEASURE_NAMES:
            vals = r.measures[name]
            print(f"{name:17}" + "".join(f"{vals[i]:12.3e}" for i in idx))
        mins = {n: min(r.measures[n]) for n in ("vs_sigma_ratio", "a_sigma_ratio", "det_a_rownorm")}
        print("minimum over the run: " + ", ".join(f"{k} {v:.3e}" for k, v in mins.items()))
        print(f"maximum vib_growth over the run: {max(r.measures['vib_growth']):+.3e} 1/s")
        print("det A changes sign (between samples) at t = " + crossings(r) + " s")


def plot(runs: list[Run], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 3, figsize=(15, 8), constrained_layout=True)
    for r in runs:
        t = np.asarray(r.t)
        lab = f"Sim {r.sim} ({r.law}, {r.length_m:g} m)"
        d = np.asarray(r.deflection_deg)
        ax[0, 0].plot(t, d[:, 1], label=lab)
        ax[0, 1].plot(t, d[:, 2], label=lab)
        ax[0, 2].semilogy(t, np.maximum(r.ee_pos_error_m, 1e-12), label=lab)
        ax[1, 0].semilogy(t, r.measures["vs_sigma_ratio"], label=lab)
        ax[1, 1].semilogy(t, r.measures["jm_sigma_ratio"], label=lab)
        ax[1, 2].plot(t, r.measures["vib_growth"], label=lab)
    names = [
        ("deflection j2 [deg]", ax[0, 0]),
        ("deflection j3 [deg]", ax[0, 1]),
        ("EE position error [m]", ax[0, 2]),
        ("sigma_min/sigma_max of H_Mm N_J (row-normalised)", ax[1, 0]),
        ("sigma_min/sigma_max of J_m", ax[1, 1]),
        ("vsc vibration-loop growth rate [1/s]", ax[1, 2]),
    ]
    for text, a in names:
        a.set_title(text)
        a.set_xlabel("t [s]")
        a.grid(True, alpha=0.3)
    for a in ax.flat:
        a.axvspan(8.0, 15.0, color="0.9", zorder=0)
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def variant_urdf(
    base: Path, mount_deg: float | None, j7_xyz: list[float] | None, out_dir: Path
) -> Path:
    """Copy of ``base`` with the j7 origin changed: rpy (mount_deg about the wrist-roll axis,
    i.e. the SFA turned about z6) and/or xyz (where z7 sits relative to z6) [m]."""
    tree = ET.parse(base)
    for joint in tree.getroot().findall("joint"):
        if joint.get("name") == "j7":
            origin = joint.find("origin")
            if mount_deg is not None:
                origin.set("rpy", f"{math.radians(mount_deg):.9f} 0 0")
            if j7_xyz is not None:
                origin.set("xyz", " ".join(f"{x:g}" for x in j7_xyz))
    path = out_dir / "jem_rms_sfa_variant.urdf"
    tree.write(path)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--urdf", type=Path, default=None, help="model file (default: the public estimate)"
    )
    p.add_argument(
        "--sfa-mount-deg",
        type=float,
        default=None,
        help="turn the SFA about the wrist-roll axis by this angle [deg]",
    )
    p.add_argument(
        "--j7-xyz",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="origin of j7 in the wrist-roll link [m] (public estimate: 0.75 0 0.1)",
    )
    p.add_argument("--sims", default="1,2,3,4", help="comma-separated subset of 1,2,3,4")
    p.add_argument("--end-time", type=float, default=40.0, help="simulated time [s]")
    p.add_argument("--sample-every", type=int, default=100, help="steps between samples")
    p.add_argument(
        "--vsc",
        choices=NULL_SPACES,
        default="printed",
        help="null-space form of vsc (27) and rmc (24), ControllerConfig.null_space: printed, "
        "restricted (task priority) or restricted_printed (N_J (H_Mm N_J)^+ with the "
        "printed right-hand side)",
    )
    p.add_argument("--figure", type=Path, default=None, help="write the figure (PNG) here")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    a = p.parse_args(argv)
    try:
        sims = [int(s) for s in a.sims.split(",")]
        if any(s not in SIMS for s in sims):
            raise ValueError
    except ValueError:
        print(
            f"singularity_study: --sims must list numbers from 1..4, got {a.sims!r}",
            file=sys.stderr,
        )
        return 2
    if not (math.isfinite(a.end_time) and a.end_time > 0.0):
        print(f"singularity_study: --end-time must be > 0, got {a.end_time}", file=sys.stderr)
        return 2
    urdf = a.urdf or estimate_urdf_path()
    with tempfile.TemporaryDirectory() as tmp:
        try:
            if a.sfa_mount_deg is not None or a.j7_xyz is not None:
                urdf = variant_urdf(urdf, a.sfa_mount_deg, a.j7_xyz, Path(tmp))
            model = load_model(urdf)
        except (ModelError, OSError, ET.ParseError) as exc:
            print(f"singularity_study: {exc}", file=sys.stderr)
            return 2
        runs = [run_sim(model, s, a.end_time, a.sample_every, a.vsc, not a.quiet) for s in sims]
    variant = "public estimate" if a.urdf is None else a.urdf.name
    if a.sfa_mount_deg is not None:
        variant += f", SFA mount {a.sfa_mount_deg:g} deg"
    if a.j7_xyz is not None:
        variant += ", j7 at (" + ", ".join(f"{x:g}" for x in a.j7_xyz) + ") m"
    print(f"model: {variant}; vsc null-space inverse: {a.vsc}")
    print_report(runs)
    if a.figure is not None:
        plot(runs, a.figure, f"Sims {a.sims}: {variant}, vsc {a.vsc} (grey: 8-15 s)")
        print(f"figure: {a.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
