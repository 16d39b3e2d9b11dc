"""The paper's qualitative results (section 5.2), full 40 s runs of every scenario.

Each scenario runs offline through ``jem_sim run`` (the same plant and controller
code as the ROS graph, bitwise: test_sim_equivalence.py); its outcome is read
from ``summary.json`` and the bag. The main job, sim4_auto, also runs through the
ROS graph end to end. The paper's outcomes and this model's (docs/results.md):

- Sim 1 (rmc, 1 m) destabilises (paper ~10 s; here ~2.5 s, where the printed rmc's
  end-effector gain J_m N_H J_m^+ has lost rank);
- Sim 2 (vsc, 1 m) passes with small deflections and errors (as in the paper);
- Sim 3 (vsc, 3 m): the paper's vsc fails near 15 s. Here det A crosses zero near
  10.5 s and 15 s, and the printed vsc (27), which inverts no matrix that loses
  rank there, passes through: the run completes. This is the model's answer, not
  the paper's; docs/singularity-study.md says why;
- Sim 4 (mcc between 8 s and 15 s, 3 m) completes the path holding the momentum;
- sim4_auto enters mcc automatically at the zeros of the normalised det A
  (near 10.5 s and 15 s) and completes.

Marked ``slow``: a minute or more per scenario (``-m "not slow"`` skips them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from helpers import PARAMS_DIR, ros_env, run_cli

from jem_msgs_py import topics
from jem_msgs_py.bag import BagReader

pytestmark = pytest.mark.slow

END_STEPS = 40_001  # states k = 0 .. 40000 (40 s at 1 ms)
SMALL_DEFLECTION_RAD = 0.01  # "not so significant" (paper Fig. 4 a-b: a few 1e-3 rad)
SMALL_EE_ERROR_M = 1e-3  # "quite small" (paper Fig. 4 e)

# scenario -> (completes, window of the divergence time [s] when it does not)
EXPECTED: dict[str, tuple[bool, tuple[float, float] | None]] = {
    "sim1": (False, (1.0, 12.0)),
    "sim2": (True, None),
    "sim3": (True, None),  # the paper's Sim 3 fails; this model's passes (see above)
    "sim4": (True, None),
    "sim4_auto": (True, None),
}


def _run(name: str, out: Path, *extra: str, env: dict[str, str] | None = None) -> dict[str, Any]:
    res = run_cli(
        "jem_sim",
        "run",
        str(PARAMS_DIR / "scenarios" / f"{name}.yaml"),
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


def _counts(bag: Path) -> dict[str, int]:
    with BagReader(bag) as reader:
        return {t: i.message_count for t, i in reader.topics().items()}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_paper_outcome_offline(name: str, tmp_path: Path) -> None:
    out = tmp_path / name
    s = _run(name, out, "--offline")
    completes, window = EXPECTED[name]
    assert s["scenario"] == name
    assert s["completed"] is completes, s
    counts = _counts(out)
    assert counts[topics.resolve(topics.JOINT_STATES)] == s["steps"]
    assert counts[topics.resolve(topics.STATUS)] == s["steps"]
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
    if name == "sim2":  # "almost reactionless": the flexible joints deflect only a little
        assert max(s["max_deflection_rad"]) < SMALL_DEFLECTION_RAD, s
    if name == "sim4":
        # mcc for t_in <= t <= t_out: the interval ends at the first step back in vsc.
        step = pytest.approx
        assert s["switch_intervals"] == [[step(8.0, abs=1.5e-3), step(15.0, abs=1.5e-3)]], s
    elif name == "sim4_auto":
        _assert_auto_switching(s)
    else:
        assert s["switch_intervals"] == []


def _assert_auto_switching(s: dict[str, Any]) -> None:
    """mcc is entered at the zeros of det A near 10.5 s and 15 s, and left again."""
    intervals = s["switch_intervals"]
    assert intervals, s
    assert all(b is not None and b > a for a, b in intervals), s  # back in vsc at the end
    starts = [a for a, _ in intervals]
    assert any(9.5 <= a <= 11.5 for a in starts), s
    assert any(14.0 <= a <= 16.0 for a in starts), s


@pytest.mark.ros
def test_sim4_auto_through_the_ros_graph(tmp_path: Path, ros_domain: int) -> None:
    """The main job (make run): sim4_auto as plant, controller and recorder processes."""
    out = tmp_path / "sim4_auto"
    s = _run("sim4_auto", out, env=ros_env(ros_domain))
    assert s["completed"] and s["steps"] == END_STEPS, s
    assert s["path_progress"] == pytest.approx(1.0)
    assert s["max_ee_pos_error_m"] < SMALL_EE_ERROR_M
    assert s["realtime_factor"] > 0.0
    _assert_auto_switching(s)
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
