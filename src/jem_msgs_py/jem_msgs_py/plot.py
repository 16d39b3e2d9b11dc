"""The paper's figure panels (Figs 4 and 5) from bags: data extraction and drawing.

Panels, one time axis [s] from the start of the bag (sim time in lockstep runs):

========================  ===========================================  =========
panel                     source                                       unit
========================  ===========================================  =========
``deflection_j2``         joint_states.position - motor_states.position  deg
``deflection_j3``         (same, joint 3): output minus motor side      deg
``det_a``                 controller/status[DET_A], det [J_m; H_Mm]     mixed
``measure``               controller/status[MEASURE], switching input   -
``ee_z``                  controller/ee_pose.pose.position.z           m
``pos_error``             controller/status[EE_POS_ERROR]               m
``ori_error``             controller/status[EE_ORI_ERROR]               rad
``momentum_z``            controller/momentum.vector.z                  kg m/s
========================  ===========================================  =========

Fig. 4 of the paper shows (a) deflection of joint 2, (b) of joint 3, (c) det A,
(d) end-effector z, (e)/(f) position and orientation errors; Fig. 5 has the
same (a)-(e) and (f) the coupling momentum along z. :func:`panel_data` returns
the arrays (so tests check numbers, not pictures); :func:`plot_runs` draws one
or two runs overlaid with matplotlib's Agg backend.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from jem_msgs_py import status
from jem_msgs_py import topics as wire
from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.bag.reader import BagReader


class Series(NamedTuple):
    t: np.ndarray  # [s] since the start of the bag
    y: np.ndarray


@dataclass(frozen=True)
class Panel:
    key: str
    title: str
    ylabel: str
    log: bool = False  # logarithmic y axis (a measure spanning decades)


PANELS: tuple[Panel, ...] = (
    Panel("deflection_j2", "deflection, joint 2", "[deg]"),
    Panel("deflection_j3", "deflection, joint 3", "[deg]"),
    Panel("det_a", "det A", "[mixed units]"),
    Panel("measure", "switching measure", "[-]", log=True),
    Panel("ee_z", "end-effector z", "[m]"),
    Panel("pos_error", "pos. error", "[m]"),
    Panel("ori_error", "ori. error", "[rad]"),
    Panel("momentum_z", "mom. z", "[kg m/s]"),
)


MODE_KEY = "mode"  # status[MODE] series, drawn as shading where mcc is active


def mcc_intervals(mode: Series) -> list[tuple[float, float]]:
    """Time intervals [s] in which the status reports mcc (Mode.MCC)."""
    active = mode.y == float(status.Mode.MCC)
    intervals: list[tuple[float, float]] = []
    start = None
    for t, on in zip(mode.t, active, strict=True):
        if on and start is None:
            start = t
        elif not on and start is not None:
            intervals.append((start, t))
            start = None
    if start is not None:
        intervals.append((start, float(mode.t[-1])))
    return intervals


def _topics(namespace: str) -> dict[str, str]:
    names = {
        "joint_states": wire.JOINT_STATES,
        "motor_states": wire.MOTOR_STATES,
        "status": wire.STATUS,
        "ee_pose": wire.EE_POSE,
        "momentum": wire.MOMENTUM,
    }
    return {key: wire.resolve(name, namespace) for key, name in names.items()}


def _series(t: list[float], y: list[float]) -> Series:
    return Series(np.asarray(t, dtype=float), np.asarray(y, dtype=float))


def panel_data(bag: str | Path, namespace: str = wire.DEFAULT_NAMESPACE) -> dict[str, Series]:
    """Every panel's (t, y) arrays from one bag; a missing topic gives empty arrays.

    Deflection pairs output and motor samples with the same log time (one
    lockstep step publishes both with stamp t_k), in degrees.
    """
    names = _topics(namespace)
    by_topic = {v: k for k, v in names.items()}
    out: dict[str, tuple[list[float], list[float]]] = {p.key: ([], []) for p in PANELS}
    out[MODE_KEY] = ([], [])
    motor: dict[int, Any] = {}
    output: dict[int, Any] = {}
    with BagReader(bag) as reader:
        t0 = reader.start_ns
        present = [n for n in names.values() if n in reader.topics()]
        for topic, msg, log_ns in reader.decoded(present):
            t = (log_ns - t0) / 1e9
            kind = by_topic[topic]
            if kind == "joint_states":
                output[log_ns] = msg
            elif kind == "motor_states":
                motor[log_ns] = msg
            elif kind == "status":
                data = list(msg.data)
                for key, index in (
                    (MODE_KEY, status.MODE),
                    ("det_a", status.DET_A),
                    ("measure", status.MEASURE),
                    ("pos_error", status.EE_POS_ERROR),
                    ("ori_error", status.EE_ORI_ERROR),
                ):
                    out[key][0].append(t)
                    out[key][1].append(data[index] if index < len(data) else math.nan)
            elif kind == "ee_pose":
                out["ee_z"][0].append(t)
                out["ee_z"][1].append(msg.pose.position.z)
            elif kind == "momentum":
                out["momentum_z"][0].append(t)
                out["momentum_z"][1].append(msg.vector.z)
    for log_ns in sorted(output.keys() & motor.keys()):
        q, qm = output[log_ns], motor[log_ns]
        t = (log_ns - t0) / 1e9
        for key, joint in (("deflection_j2", "j2"), ("deflection_j3", "j3")):
            try:
                i, j = list(q.name).index(joint), list(qm.name).index(joint)
                value = math.degrees(q.position[i] - qm.position[j])
            except (ValueError, IndexError):
                value = math.nan
            out[key][0].append(t)
            out[key][1].append(value)
    return {key: _series(*tv) for key, tv in out.items()}


def plot_runs(
    bags: Sequence[str | Path],
    out_path: str | Path,
    labels: Sequence[str] | None = None,
    title: str | None = None,
) -> dict[str, dict[str, Series]]:
    """Draw the panels of one or two runs overlaid; return the data drawn (label -> panels)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not 1 <= len(bags) <= 2:
        raise BagError("jem_plot takes one or two bags")
    labels = list(labels) if labels else [Path(b).name for b in bags]
    if len(labels) != len(bags):
        raise BagError(f"{len(labels)} labels for {len(bags)} bags")
    runs = {label: panel_data(bag) for label, bag in zip(labels, bags, strict=True)}
    fig, axes = plt.subplots(2, 4, figsize=(16, 7), sharex=True)
    styles = ("-", "--")
    shading = ("tab:orange", "tab:green")
    for ax, letter, panel in zip(axes.flat, "abcdefgh", PANELS, strict=True):
        drawn = False
        for (label, data), style, color in zip(runs.items(), styles, shading, strict=False):
            for i, (a, b) in enumerate(mcc_intervals(data[MODE_KEY])):
                ax.axvspan(a, b, color=color, alpha=0.12, label=f"{label}: mcc" if i == 0 else None)
            series = data[panel.key]
            if series.t.size:
                ax.plot(series.t, series.y, style, linewidth=1.0, label=label)
                drawn = True
        if panel.log and drawn:
            ax.set_yscale("log")
        if not drawn:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(f"({letter}) {panel.title}", fontsize=10)
        ax.set_ylabel(panel.ylabel)
        ax.grid(True, linewidth=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes.flat[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out_path = Path(out_path)
    try:
        fig.savefig(out_path, dpi=110)
    except OSError as exc:
        raise BagError(f"{out_path}: cannot write the figure: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return runs
