"""The paper's qualitative results (section 5.2), full 40 s runs of every scenario.

Each scenario runs offline through ``jem_sim run`` (the same plant and controller
code as the ROS graph, bitwise: test_sim_equivalence.py); its outcome is read
from ``summary.json`` and the bag. The main job, sim4_auto, also runs through the
ROS graph end to end. Two scenario folders (docs/results.md):

``params/scenarios``, the default model (the identified geometry, laws in
restricted_printed): the paper's outcomes.

- Sim 1 (rmc, 1 m) fails near 10 s, at a det A sign change (here 9.2 s);
- Sim 2 (vsc, 1 m) passes with small deflections and errors;
- Sim 3 (vsc, 3 m) fails near 15 s, at its algorithmic singularity (here 16.0 s,
  where the normalised det A is at its lowest);
- Sim 4 (mcc between 8 s and 15 s, 3 m) passes det A = 0 inside the mcc window and
  completes;
- sim4_auto enters mcc automatically around the zero of the normalised det A and
  completes.

``params/scenarios/estimate``, the public estimate with the printed laws: Sim 1 fails
early (~2.5 s, where the printed rmc's end-effector gain J_m N_H J_m^+ has lost rank),
Sim 3 completes (the printed vsc inverts no matrix that loses rank at det A = 0;
docs/singularity-study.md), Sims 2, 4 and sim4_auto complete.

Marked ``slow``: up to a minute per scenario (``-m "not slow"`` skips them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import PARAMS_DIR, ros_env, run_cli

from jem_bringup.identify import CROSS_TOL, MEASURE_SINGULAR
from jem_msgs_py import status, topics
from jem_msgs_py.bag import BagReader

pytestmark = pytest.mark.slow

END_STEPS = 40_001  # states k = 0 .. 40000 (40 s at 1 ms)
SMALL_DEFLECTION_RAD = 0.01  # "not so significant" (paper Fig. 4 a-b: a few 1e-3 rad)
SMALL_EE_ERROR_M = 1e-3  # "quite small" (paper Fig. 4 e)
FOLDERS = {"default": PARAMS_DIR / "scenarios", "estimate": PARAMS_DIR / "scenarios" / "estimate"}
STEP_S = 1e-3

# (folder, scenario) -> (completes, window of the divergence time [s] when it does not)
EXPECTED: dict[tuple[str, str], tuple[bool, tuple[float, float] | None]] = {
    ("default", "sim1"): (False, (9.0, 11.0)),  # the paper: "around 10 s"
    ("default", "sim2"): (True, None),
    ("default", "sim3"): (False, (14.0, 16.0)),  # the paper: "around 15 s"
    ("default", "sim4"): (True, None),
    ("default", "sim4_auto"): (True, None),
    ("estimate", "sim1"): (False, (1.0, 12.0)),
    ("estimate", "sim2"): (True, None),
    ("estimate", "sim3"): (True, None),  # the paper's Sim 3 fails; the estimate's passes
    ("estimate", "sim4"): (True, None),
    ("estimate", "sim4_auto"): (True, None),
}


def _run(
    name: str, out: Path, *extra: str, folder: str = "default", env: dict[str, str] | None = None
) -> dict[str, Any]:
    res = run_cli(
        "jem_sim",
        "run",
        str(FOLDERS[folder] / f"{name}.yaml"),
        "--out",
        str(out),
        "--quiet",
        *extra,
        env=env,
        timeout=1800,
    )
    summary = json.loads((out / "summary.json").read_text())
    expected_rc = 0 if summary["completed"] else 3
    assert res.returncode == expected_rc, (res.returncode, res.stderr, summary)
    return summary


def _status(bag: Path) -> np.ndarray:
    """The status rows of a bag, in time order."""
    with BagReader(bag) as reader:
        rows = [m.data for _, m, _ in reader.decoded([topics.resolve(topics.STATUS)])]
    out = np.asarray(rows, dtype=float).reshape(-1, status.SIZE)
    return out[np.argsort(out[:, status.SIM_TIME], kind="stable")]


def _det_a_sign_changes(rows: np.ndarray) -> np.ndarray:
    sign = np.sign(rows[:, status.DET_A])
    change = np.flatnonzero((sign[1:] * sign[:-1]) < 0) + 1
    return rows[change, status.SIM_TIME]


def _counts(bag: Path) -> dict[str, int]:
    with BagReader(bag) as reader:
        return {t: i.message_count for t, i in reader.topics().items()}


@pytest.mark.parametrize(("folder", "name"), sorted(EXPECTED))
def test_paper_outcome_offline(folder: str, name: str, tmp_path: Path) -> None:
    out = tmp_path / name
    s = _run(name, out, "--offline", folder=folder)
    completes, window = EXPECTED[folder, name]
    assert s["scenario"] == name
    assert s["completed"] is completes, s
    counts = _counts(out)
    assert counts[topics.resolve(topics.JOINT_STATES)] == s["steps"]
    assert counts[topics.resolve(topics.STATUS)] == s["steps"]
    rows = _status(out)
    if completes:
        assert s["diverged_at"] is None and s["steps"] == END_STEPS
        assert s["path_progress"] == pytest.approx(1.0)
        assert s["max_ee_pos_error_m"] < SMALL_EE_ERROR_M, s
        assert counts[topics.resolve(topics.EFFORT_COMMAND)] == END_STEPS
    else:
        low, high = window  # type: ignore[misc]
        assert s["diverged_at"] is not None and low <= s["diverged_at"] <= high, s
        assert s["reason"], s
        assert s["path_progress"] < 1.0
        # The divergent torque was never commanded.
        assert counts[topics.resolve(topics.EFFORT_COMMAND)] == s["steps"] - 1
        if folder == "default":
            _assert_fails_at_the_algorithmic_singularity(rows, s["diverged_at"])
    if name == "sim2":  # "almost reactionless": the flexible joints deflect only a little
        assert max(s["max_deflection_rad"]) < SMALL_DEFLECTION_RAD, s
    if name == "sim4":
        # mcc for t_in <= t <= t_out: the interval ends at the first step back in vsc.
        step = pytest.approx
        assert s["switch_intervals"] == [[step(8.0, abs=1.5e-3), step(15.0, abs=1.5e-3)]], s
        if folder == "default":  # mcc passes the path's det A = 0 (the estimate's lie after)
            _assert_det_a_changes_sign_only_in_mcc(s, rows)
    elif name == "sim4_auto":
        _assert_auto_switching(s, rows)
    else:
        assert s["switch_intervals"] == []


def _assert_fails_at_the_algorithmic_singularity(rows: np.ndarray, t_fail: float) -> None:
    """As the identification's objective reads "fails at a det A crossing": det A changes
    sign within CROSS_TOL before the failure, or the normalised det A is singular there."""
    t = rows[:, status.SIM_TIME]
    flips = _det_a_sign_changes(rows)
    near = (t >= t_fail - CROSS_TOL) & (t <= t_fail)
    lowest = float(np.nanmin(rows[near, status.MEASURE]))
    crossed = bool(np.any((flips >= t_fail - CROSS_TOL) & (flips <= t_fail)))
    assert crossed or lowest < MEASURE_SINGULAR, (t_fail, flips, lowest)


def _assert_det_a_changes_sign_only_in_mcc(s: dict[str, Any], rows: np.ndarray) -> None:
    flips = _det_a_sign_changes(rows)
    assert len(flips), "det A never changes sign: the run shows nothing about mcc"
    for f in flips:
        ends = [(a, np.inf if b is None else b) for a, b in s["switch_intervals"]]
        assert any(a - STEP_S <= f <= b + STEP_S for a, b in ends), (f, ends)


def _assert_auto_switching(s: dict[str, Any], rows: np.ndarray) -> None:
    """mcc is entered around every zero of det A, and left again."""
    intervals = s["switch_intervals"]
    assert intervals, s
    assert all(b is not None and b > a for a, b in intervals), s  # back in vsc at the end
    _assert_det_a_changes_sign_only_in_mcc(s, rows)


@pytest.mark.ros
def test_sim4_auto_through_the_ros_graph(tmp_path: Path, ros_domain: int) -> None:
    """The main job (make run): sim4_auto as plant, controller and recorder processes."""
    out = tmp_path / "sim4_auto"
    s = _run("sim4_auto", out, env=ros_env(ros_domain))
    assert s["completed"] and s["steps"] == END_STEPS, s
    assert s["path_progress"] == pytest.approx(1.0)
    assert s["max_ee_pos_error_m"] < SMALL_EE_ERROR_M
    assert s["realtime_factor"] > 0.0
    _assert_auto_switching(s, _status(out))
    assert sorted(p.name for p in out.iterdir()) == [
        "logs",
        "metadata.yaml",
        "sim4_auto_0.mcap",
        "summary.json",
    ]
    counts = _counts(out)
    for topic in (topics.JOINT_STATES, topics.MOTOR_STATES, topics.EFFORT_COMMAND, topics.STATUS):
        assert counts[topics.resolve(topic)] == END_STEPS, (topic, counts)
    for topic in (topics.EE_POSE, topics.EE_POSE_DESIRED, topics.MOMENTUM):  # at 100 Hz
        assert counts[topics.resolve(topic)] == (END_STEPS - 1) // 10 + 1, (topic, counts)
    assert counts[topics.CLOCK] == END_STEPS
    with BagReader(out) as reader:
        modes = [m.data for _, m, _ in reader.decoded([topics.resolve(topics.MODE)])]
    # One latched message per switch: vsc first, then mcc and back for each interval.
    assert modes == ["vsc"] + ["mcc", "vsc"] * len(s["switch_intervals"]), modes
