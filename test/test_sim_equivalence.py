"""Offline and lockstep ROS runs of a scenario give the same joint trajectory, bit for bit.

Both runs of the first seconds of Sim 2 are recorded; the positions and velocities
of every ``/jem/joint_states`` message (and the efforts that answered them) are
compared with ``np.array_equal``: float64 survives CDR exactly, and both paths
run the same plant and controller code in the same order. Every step of the ROS
run is in its bag (nothing lost at the start or at the end).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import PARAMS_DIR, assert_log_time_order, ros_env, run_cli

from jem_msgs_py import topics
from jem_msgs_py.bag import BagReader
from jem_msgs_py.convert import stamp_to_ns

END_TIME_S = 2.0
STEPS = 2001  # states k = 0 .. 2000

pytestmark = pytest.mark.ros


def _by_stamp(bag: Path, topic: str) -> dict[int, tuple[np.ndarray, ...]]:
    out = {}
    with BagReader(bag) as reader:
        for _, msg, _ in reader.decoded([topic]):
            out[stamp_to_ns(msg.header.stamp)] = (
                np.array(msg.position),
                np.array(msg.velocity),
                np.array(msg.effort),
            )
    return out


def test_offline_and_lockstep_runs_are_bitwise_equal(tmp_path: Path, ros_domain: int) -> None:
    scenario = str(PARAMS_DIR / "scenarios" / "sim2.yaml")
    runs = {}
    for mode, extra in (("offline", ["--offline"]), ("ros", [])):
        out = tmp_path / mode
        res = run_cli(
            "jem_sim",
            "run",
            scenario,
            "--out",
            str(out),
            "--end-time",
            str(END_TIME_S),
            "--quiet",
            *extra,
            env=ros_env(ros_domain),
            timeout=300,
        )
        assert res.returncode == 0, (mode, res.stderr)
        summary = json.loads((out / "summary.json").read_text())
        assert summary["completed"] and summary["steps"] == STEPS, summary
        assert (out / f"{mode}_0.mcap").exists() and (out / "metadata.yaml").exists()
        runs[mode] = out

    for topic in (topics.JOINT_STATES, topics.MOTOR_STATES, topics.EFFORT_COMMAND):
        name = topics.resolve(topic)
        offline, ros = _by_stamp(runs["offline"], name), _by_stamp(runs["ros"], name)
        assert sorted(offline) == sorted(ros) == [k * 1_000_000 for k in range(STEPS)], name
        for stamp, (pos, vel, eff) in offline.items():
            r_pos, r_vel, r_eff = ros[stamp]
            assert np.array_equal(pos, r_pos), (name, stamp)
            assert np.array_equal(vel, r_vel), (name, stamp)
            assert np.array_equal(eff, r_eff), (name, stamp)

    # Both bags hold the same topics with the same counts (the ROS one adds the nodes'
    # periodic /diagnostics), so every tool reads them alike.
    with BagReader(runs["offline"]) as a, BagReader(runs["ros"]) as b:
        counts_a = {t: i.message_count for t, i in a.topics().items()}
        counts_b = {t: i.message_count for t, i in b.topics().items()}
        types_a = {t: i.type for t, i in a.topics().items()}
        types_b = {t: i.type for t, i in b.topics().items()}
    assert types_a == types_b
    del counts_a[topics.DIAGNOSTICS], counts_b[topics.DIAGNOSTICS]
    assert counts_a == counts_b

    # The unstamped status is logged at the stamp of the state it answers in both (the
    # recorder pairs it with the effort, published with every answer like the status).
    status_topic = topics.resolve(topics.STATUS)
    log_times = {}
    for mode, bag in runs.items():
        with BagReader(bag) as reader:
            log_times[mode] = [log for _, _, log in reader.decoded([status_topic])]
    assert sorted(log_times["ros"]) == log_times["offline"] == [k * 1_000_000 for k in range(STEPS)]

    # Both files are in log-time order (the recorder's reorder buffer), and both hold the
    # same /tf: the recorder's from the joint states it received, the runner's from its own.
    tf_payloads = {}
    for mode, bag in runs.items():
        assert_log_time_order(next(bag.glob("*.mcap")))
        with BagReader(bag) as reader:
            tf_payloads[mode] = [
                (log, bytes(data)) for _, _, data, log in reader.messages([topics.TF])
            ]
    assert len(tf_payloads["offline"]) == int(END_TIME_S * 100) + 1
    assert tf_payloads["ros"] == tf_payloads["offline"]

    # /diagnostics of every node is stamped on the suite's clock: sim time within the run.
    with BagReader(runs["ros"]) as reader:
        diag_stamps = [
            stamp_to_ns(m.header.stamp) for _, m, _ in reader.decoded([topics.DIAGNOSTICS])
        ]
    assert diag_stamps and all(0 <= s <= END_TIME_S * 1e9 for s in diag_stamps), diag_stamps
