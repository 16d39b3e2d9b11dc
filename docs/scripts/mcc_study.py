#!/usr/bin/env python3
"""mcc examined: the frame of the held momentum, the neglected H_Mm^T qdd_M, the ringing.

Runs a scenario file (default: Sim 4, mcc from 8 to 15 s) as the offline runner steps it,
without ROS or bag (the braked arm, the configured backends), and samples every
``--sample-every`` steps:

- the mini-arm momentum p_m (eq. (19), inertial frame) and the same vector in the frame of
  joint 6 (z_b = z6, the mini-arm base frame the paper's notation suggests) and of joint 3
  (the macro arm's tip, which carries the mini arm): mcc holds the y, z rows of the inertial
  one (x is free); the report shows how far each component drifts from its value at t_in
  while mcc runs;
- the neglected term of the lower rows of (17): the controller assumes qdd_M ~ 0, the plant
  has H_Mm^T qdd_M. With qdd from central differences of the sampled velocities, the script
  reports |H_Mm^T qdd_M| / |H_m qdd_m| and the momentum-rate error it leaves,
  |d/dt p_m,yz - W_m^ref| against |W_m^ref| (eq. (20));
- the deflections of j2, j3 (motor side held at q0) in 5 s windows, to show where they grow;
- the power the mini arm feeds into the macro arm's vibration, qd_M' f with f = -(H_Mm qdd_m
  + dH_Mm qd_m) its push on the macro rows of (17): measured (qdd by central differences),
  and what the law commands (qdd_m^ref, recovered from the torque). The command holds the
  damping vsc asks for, -qd_M' G_M qd_M (22), and the reaction -qd_M' H_Mm J_m^+ dV_e^ref
  of the commanded end-effector acceleration, which the printed and restricted_printed forms
  leave. The plant adds two terms that qdd_m^ref does not contain: the control damping's
  reaction -qd_M' H_Mm H_m^-1 D_mc' qd_m (eq. (28)) and the neglected coupling, qd_M' H_Mm
  H_m^-1 H_Mm^T qdd_M; measured = commanded + these two. Negative damps the vibration.

Run::

    python docs/scripts/mcc_study.py                                  # Sim 4
    python docs/scripts/mcc_study.py --scenario params/scenarios/sim3.yaml  # the vsc baseline
    python docs/scripts/mcc_study.py --params params/models/identified_g038c11.json
    python docs/scripts/mcc_study.py --params params/models/identified_g038c11.json \\
        --tau-limit 1e6 --sample-every 1     # past the check, to the plant's effort bound
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from jem_bringup import identify
from jem_bringup.runner.plant_setup import plant_setup
from jem_bringup.runner.scenario import Scenario
from jem_bringup.sweep.sample import sample_scenario
from jem_controller.controller import Controller
from jem_controller.controller_params import build_config, resolve_values
from jem_controller.laws.base import ee_reference_acceleration, right_pinv
from jem_controller.quantities import QuantityEvaluator
from jem_description.model import Q0
from jem_dynamics_sim.brakes import BrakedArm
from jem_msgs_py import status as st
from jem_msgs_py.cli_errors import UserError
from jem_msgs_py.convert import ConversionError
from jem_msgs_py.params import ParamError
from jem_msgs_py.status import Mode

ROOT = Path(__file__).resolve().parents[2]
BASE_JOINT = 6  # j6: its z axis is z6, the mini-arm base frame's z_b
TIP_JOINT = 3  # j3: its frame carries the mini arm's root j4 (moves with the flexible joints only)


def run(scenario: Scenario, end_time: float, every: int) -> dict[str, Any]:
    """Closed loop of the scenario; samples at every ``every``-th step (and its neighbours).

    Returns the sample columns, the controller's ``events`` and ``end``: how the run
    stopped early (a divergence, an effort the plant refused), or None.
    """
    setup = plant_setup(scenario.plant)
    config = build_config(resolve_values(scenario.controller))
    plant = BrakedArm(setup.model, setup.config.plant, setup.config.q0)
    evaluator = QuantityEvaluator(setup.model)
    data = setup.model.createData()
    dt = setup.dt_ns * 1e-9
    n = min(setup.n_states, round(end_time / dt) + 1)
    ctrl = None
    end: str | None = None
    rows: list[list[float]] = []
    hold = np.full(3, np.nan)
    prev_v = None
    pending = None  # (t, q, v, mode, previous v, hold): waits for the next velocity
    for k in range(n):
        q, v = plant.q, plant.v
        t = k * dt
        if ctrl is None:
            ctrl = Controller(setup.model, config, q)
        out = ctrl.step(t, q, v)
        if out.switched and ctrl.mode == Mode.MCC:
            hold = np.array(ctrl.events[-1].momentum_hold)
        if pending is not None:
            pt, pq, pv, pmode, pprev, phold, pstatus, ptau = pending
            qdd = (v - pprev) / (2.0 * dt)  # central difference at the sampled step
            Q = evaluator.evaluate(pq, pv)
            pin.forwardKinematics(setup.model, data, pq)
            R_b = data.oMi[BASE_JOINT].rotation
            R_tip = data.oMi[TIP_JOINT].rotation
            neglected = Q.H_Mm.T @ qdd[:3]  # [N m]
            inertia = Q.H_m @ qdd[3:]
            p_rate = Q.H_bm @ qdd[3:] + Q.dH_bm_qd  # d/dt p_m [N]
            w_ref = config.gains.G_m * (phold[1:] - Q.p_m[1:])  # (20) [N]
            # What the restricted vsc inverts: sigma_min of H_Mm N_J (zero where det A = 0).
            j_pinv = right_pinv(Q.J_m)  # the laws' right inverse, used twice below
            n_j = np.eye(9) - j_pinv @ Q.J_m
            sigma_hn = np.linalg.svd(Q.H_Mm @ n_j, compute_uv=False)[-1]
            # Power into the macro vibration [W]: measured, commanded and split (docstring).
            qd_M, qd_m = pv[:3], pv[3:]
            gains = config.gains
            qdd_ref = np.linalg.solve(Q.H_m, ptau - (gains.D_m + gains.d_mc_signed) * qd_m - Q.c_m)
            ee_acc = ee_reference_acceleration(Q, ctrl.path(pt), gains)
            coupling = Q.H_Mm @ np.linalg.solve(Q.H_m, Q.H_Mm.T @ qdd[:3])
            control_damping = Q.H_Mm @ np.linalg.solve(Q.H_m, gains.d_mc_signed * qd_m)
            powers = [
                -float(qd_M @ (Q.H_Mm @ qdd[3:] + Q.dH_Mm_qd)),
                -float(qd_M @ (Q.H_Mm @ qdd_ref + Q.dH_Mm_qd)),
                -float(qd_M @ (gains.G_M * qd_M)),
                -float(qd_M @ (Q.H_Mm @ (j_pinv @ ee_acc))),
                -float(qd_M @ control_damping),
                float(qd_M @ coupling),
            ]
            rows.append(
                [
                    pt,
                    float(pmode),
                    *Q.p_m,
                    *(R_b.T @ Q.p_m),
                    *(R_tip.T @ Q.p_m),
                    *np.rad2deg(pq[:3] - Q0[:3]),
                    float(np.linalg.norm(neglected)),
                    float(np.linalg.norm(inertia)),
                    float(np.linalg.norm(p_rate[1:] - w_ref)),
                    float(np.linalg.norm(w_ref)),
                    float(pstatus[st.DET_A]),
                    float(pstatus[st.TAU_MAX_ABS]),
                    float(sigma_hn),
                    *powers,
                ]
            )
            pending = None
        if k % every == 0 and k > 0:
            tau = setup.applied_tau(out.tau)  # what the plant applies over the next step
            pending = (t, q, v, int(ctrl.mode), prev_v, hold.copy(), out.status.copy(), tau)
        prev_v = v
        if out.diverged is not None:
            end = f"diverged: {out.diverged}"
            break
        if k + 1 == n:
            break
        try:
            plant.step(setup.applied_tau(out.tau))
        except ConversionError as exc:  # beyond the plant's bound (with --tau-limit lifted)
            end = f"plant refuses the effort at {t:.3f} s: {exc}"
            break
    cols = ["t", "mode", "px", "py", "pz", "pbx", "pby", "pbz", "ptx", "pty", "ptz"]
    cols += ["d1", "d2", "d3"]
    cols += ["neg", "inert", "rate_err", "w_ref", "det_a", "tau_max", "sigma_hn"]
    cols += ["p_measured", "p_commanded", "p_vsc", "p_ee_reaction", "p_d_mc", "p_coupling"]
    arr = np.array(rows) if rows else np.zeros((0, len(cols)))
    return {c: arr[:, i] for i, c in enumerate(cols)} | {"events": ctrl.events, "end": end}


def report(s: dict[str, np.ndarray]) -> None:
    t, mcc = s["t"], s["mode"] == float(Mode.MCC)
    print("switches:", ", ".join(f"{e.t:.3f} s -> {Mode(e.to_mode).name}" for e in s["events"]))
    if mcc.any():
        first = int(np.argmax(mcc))
        print(f"momentum while mcc runs ({mcc.sum()} samples from {t[first]:.2f} s) [kg m/s]:")
        frames = (
            ("inertial", ("px", "py", "pz")),
            ("j6 frame", ("pby", "pbz")),
            ("j3 frame", ("pty", "ptz")),
        )
        for label, keys in frames:
            for key in keys:
                x = s[key][mcc]
                print(
                    f"  {label} {key[-1]}: at entry {x[0]:+.4f}, range {x.min():+.4f} .. "
                    f"{x.max():+.4f} (drift {np.abs(x - x[0]).max():.4f})"
                )
        ratio = s["neg"][mcc] / np.maximum(s["inert"][mcc], 1e-300)
        print(
            "|H_Mm^T qdd_M| / |H_m qdd_m| while mcc runs: median "
            f"{np.median(ratio):.3g}, max {ratio.max():.3g}"
        )
        print(
            f"|d/dt p_yz - W_ref| [N]: median {np.median(s['rate_err'][mcc]):.3g}, max "
            f"{s['rate_err'][mcc].max():.3g}; |W_ref| median {np.median(s['w_ref'][mcc]):.3g}"
        )
    ratio_all = s["neg"] / np.maximum(s["inert"], 1e-300)
    print(f"|H_Mm^T qdd_M| / |H_m qdd_m| over the run: median {np.median(ratio_all):.3g}")
    print(
        "per 5 s window: max |deflection| [deg] j2, j3; det A sign changes; min |det A|;"
        " min sigma(H_Mm N_J) [kg m^2]; max |tau| [N m]"
    )
    print("   window [s]           j2      j3  flips   min |det A|  min sigma    max |tau|")
    for lo in np.arange(0.0, t.max() if len(t) else 0.0, 5.0):
        w = (t >= lo) & (t < lo + 5.0)
        if w.any():
            sign = np.sign(s["det_a"][w])
            flips = int(np.count_nonzero(sign[1:] * sign[:-1] < 0))
            print(
                f"  {lo:4.0f} - {lo + 5:4.0f} s {np.abs(s['d2'][w]).max():10.3f} "
                f"{np.abs(s['d3'][w]).max():7.3f} {flips:6d} {np.abs(s['det_a'][w]).min():13.4g}"
                f" {s['sigma_hn'][w].min():10.4g} {s['tau_max'][w].max():12.4g}"
            )
    print(
        "power into the macro vibration per 5 s window, mean [W]: measured = commanded + D_mc"
        " + coupling; of the command: vsc's -qd_M' G_M qd_M (vsc samples), end-effector reaction"
    )
    print("   window [s]   measured  commanded       vsc  ee react.      D_mc  coupling")
    vsc = s["mode"] == float(Mode.VSC)
    for lo in np.arange(0.0, t.max() if len(t) else 0.0, 5.0):
        w = (t >= lo) & (t < lo + 5.0)
        if w.any():
            damp = f"{s['p_vsc'][w & vsc].mean():9.3g}" if (w & vsc).any() else f"{'-':>9}"
            cells = [s[k][w].mean() for k in ("p_measured", "p_commanded")]
            cells2 = [s[k][w].mean() for k in ("p_ee_reaction", "p_d_mc", "p_coupling")]
            print(
                f"  {lo:4.0f} - {lo + 5:4.0f} s"
                + "".join(f" {c:10.3g}" for c in cells)
                + f" {damp}"
                + "".join(f" {c:10.3g}" for c in cells2)
            )
    sign = np.sign(s["det_a"])
    flips = t[1:][sign[1:] * sign[:-1] < 0]
    print("det A sign changes (sampled) [s]: " + (", ".join(f"{f:.3f}" for f in flips) or "none"))
    if len(t):
        k = len(t) - 1
        print(
            f"last sample {t[k]:.2f} s: det A {s['det_a'][k]:.4g}, sigma(H_Mm N_J)"
            f" {s['sigma_hn'][k]:.4g}, |tau| {s['tau_max'][k]:.4g}"
        )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=ROOT / "params" / "scenarios" / "sim4.yaml")
    p.add_argument("--end-time", type=float, default=40.0, help="simulated time [s]")
    p.add_argument("--sample-every", type=int, default=10, help="steps between samples")
    p.add_argument(
        "--params",
        default=None,
        help="JSON of model parameters (jem_identify's format): that model, restricted_printed",
    )
    p.add_argument(
        "--tau-limit",
        type=float,
        default=None,
        help="the divergence check's torque limit [N m] (default: the scenario's); a large"
        " one lets the run go on to the plant's effort bound",
    )
    a = p.parse_args(argv)
    if a.sample_every < 1 or a.end_time <= 0.0:
        print("mcc_study: --sample-every must be >= 1 and --end-time > 0", file=sys.stderr)
        return 2
    if a.tau_limit is not None and not a.tau_limit > 0.0:
        print("mcc_study: --tau-limit must be > 0", file=sys.stderr)
        return 2
    base = {"scenario": str(a.scenario)}
    if a.tau_limit is not None:
        base["controller"] = {"divergence.tau_limit": a.tau_limit}
    try:
        if a.params is None:
            samples = run(sample_scenario(base), a.end_time, a.sample_every)
            model = "the scenario's model and null_space"
        else:
            x = identify.read_params(a.params)
            with identify.model_urdf(x) as urdf:
                sample = identify.with_model(base, urdf)
                samples = run(sample_scenario(sample), a.end_time, a.sample_every)
            model = f"{a.params}, null_space {identify.NULL_SPACE}"
    except (OSError, ParamError, ValueError, UserError) as exc:
        print(f"mcc_study: {exc}", file=sys.stderr)
        return 2
    print(f"scenario: {a.scenario.name}, {a.end_time:g} s, a sample every {a.sample_every} steps")
    print(f"model: {model}")
    if samples["end"] is not None:
        print(samples["end"])
    report(samples)
    return 0


if __name__ == "__main__":
    sys.exit(main())
