"""The arm drawn at a few instants of a run, from the bag's ``/tf`` and ``/tf_static``.

Each link frame's origin in ``jem_base`` is found by chaining the transforms of the
``/tf`` message nearest the instant (and the fixed ones of ``/tf_static``) from the
frame to the root; the arm is the polyline ``jem_base``, ``link1``, ..., ``tool``. Two
views: side (x-z) and top (x-y), with the end-effector path of the run
(``controller/ee_pose``) and the desired one (``ee_pose_desired``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jem_msgs_py import topics as wire
from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.bag.reader import BagReader

Frames = dict[str, tuple[str, np.ndarray, np.ndarray]]  # child -> (parent, t, R)


def _rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _frames(msg: object) -> Frames:
    out: Frames = {}
    for t in msg.transforms:  # type: ignore[attr-defined]
        p, r = t.transform.translation, t.transform.rotation
        out[t.child_frame_id] = (
            t.header.frame_id,
            np.array([p.x, p.y, p.z]),
            _rotation(r.x, r.y, r.z, r.w),
        )
    return out


def chain_points(frames: Frames, tip: str = wire.TOOL_FRAME) -> np.ndarray:
    """(n, 3) origins of the frames from the root to ``tip``, in the root frame."""
    path = [tip]
    while path[-1] in frames:
        path.append(frames[path[-1]][0])
        if len(path) > len(frames) + 1:
            raise BagError(f"the transforms to {tip} form a loop")
    path.reverse()  # root ... tip
    points, pos, rot = [np.zeros(3)], np.zeros(3), np.eye(3)
    for child in path[1:]:
        _, t, r = frames[child]
        pos, rot = pos + rot @ t, rot @ r
        points.append(pos)
    return np.array(points)


def arm_at(
    bag: str | Path, times_s: Sequence[float]
) -> tuple[list[tuple[float, np.ndarray]], dict]:
    """The arm's points at each of ``times_s`` [s from the start of the bag] (the nearest
    ``/tf``), and the paths ``{"ee": (n, 3), "desired": (n, 3)}``."""
    ns = wire.DEFAULT_NAMESPACE
    ee, desired = wire.resolve(wire.EE_POSE, ns), wire.resolve(wire.EE_POSE_DESIRED, ns)
    static: Frames = {}
    tf_times: list[int] = []
    tf_msgs: list[object] = []
    paths: dict[str, list[np.ndarray]] = {"ee": [], "desired": []}
    with BagReader(bag) as reader:
        present = set(reader.topics())
        if wire.TF not in present:
            raise BagError(f"{reader.mcap_path}: no {wire.TF} (a bag of an older version?)")
        start = reader.start_ns
        wanted = [t for t in (wire.TF, wire.TF_STATIC, ee, desired) if t in present]
        for topic, msg, log_ns in reader.decoded(wanted):
            if topic == wire.TF_STATIC:
                static.update(_frames(msg))
            elif topic == wire.TF:
                tf_times.append(log_ns)
                tf_msgs.append(msg)
            else:
                p = msg.pose.position
                paths["ee" if topic == ee else "desired"].append(np.array([p.x, p.y, p.z]))
    stamps = np.array(tf_times, dtype=np.int64)
    out = []
    for t_s in times_s:
        i = int(np.argmin(np.abs(stamps - (start + round(t_s * 1e9)))))
        frames = {**static, **_frames(tf_msgs[i])}
        out.append(((stamps[i] - start) * 1e-9, chain_points(frames)))
    return out, {k: np.array(v).reshape(-1, 3) for k, v in paths.items()}


def plot_arm(
    bag: str | Path, times_s: Sequence[float], output: str | Path, title: str | None = None
) -> int:
    """Draw the arm at ``times_s`` into ``output``; returns the number of instants drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    arms, paths = arm_at(bag, times_s)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2))
    colors = plt.cm.viridis(np.linspace(0.0, 0.85, len(arms)))
    for ax, (i, j, name) in zip(axes, ((0, 2, "side (x-z)"), (0, 1, "top (x-y)")), strict=True):
        for (t, pts), color in zip(arms, colors, strict=True):
            ax.plot(pts[:, i], pts[:, j], "-o", color=color, ms=3, lw=2, label=f"t = {t:.1f} s")
        if len(paths["desired"]):
            ax.plot(paths["desired"][:, i], paths["desired"][:, j], "k--", lw=1, label="path")
        if len(paths["ee"]):
            ax.plot(
                paths["ee"][:, i], paths["ee"][:, j], color="tab:red", lw=1, label="end effector"
            )
        ax.plot([0.0], [0.0], "ks", ms=6)
        ax.set_title(name)
        ax.set_xlabel(f"{'xyz'[i]} [m]")
        ax.set_ylabel(f"{'xyz'[j]} [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(title or f"{Path(bag).name}: the arm at {len(arms)} instants (from the bag's /tf)")
    fig.tight_layout()
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return len(arms)
