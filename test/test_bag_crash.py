"""Crash safety: a recorder killed with SIGKILL, truncated and corrupted files.

- SIGKILL mid-run leaves a bag that ``jem_bag info`` reports (exit 1, one line) and
  ``jem_bag reindex`` restores: summary, metadata.yaml, and the recovered messages
  are exactly the first ones published on each topic;
- truncated or corrupted files: one line on stderr, exit code 1, no traceback, from
  ``jem_bag info``, ``jem_bag reindex`` (nothing readable) and ``jem_replay``.
"""

from __future__ import annotations

import random
import signal
from pathlib import Path

import pytest
from bag_fixtures import PUBLISHED, publish_run, write_run_bag
from helpers import NodeProcess, RosPeer, ros_env, run_cli, script
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

from jem_msgs_py.bag import BagError, BagReader
from jem_msgs_py.bag.metadata import load_metadata_yaml

KILL_STEP = 1200


def one_line_error(done) -> str:
    err = done.stderr.strip()
    assert "Traceback" not in done.stderr, done.stderr
    assert len(err.splitlines()) == 1, done.stderr
    return err


@pytest.mark.ros
def test_sigkill_leaves_a_readable_bag_that_reindex_restores(tmp_path: Path) -> None:
    domain = random.SystemRandom().randrange(1, 200)
    bag = tmp_path / "killed"
    peer = RosPeer(domain, name="bag_kill_publisher")
    rec = NodeProcess(
        [script("jem_recorder"), "--ros-args", "-p", f"output:={bag}"],
        ros_env(domain),
        tmp_path / "logs",
    )

    def kill_mid_run(k: int) -> None:
        if k == KILL_STEP:  # 1.2 s into a 2 s run
            rec.proc.send_signal(signal.SIGKILL)

    try:
        assert rec.wait_for_output("recording to", timeout=15), rec.stderr()
        sent = publish_run(peer, 2000, at_step=kill_mid_run, wait_acked=False)
        assert rec.proc.wait(timeout=5) == -signal.SIGKILL
    finally:
        rec.kill()
        peer.close()
    mcap_file = bag / "killed_0.mcap"
    assert mcap_file.exists() and not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError, match="reindex"):
        BagReader(bag)

    info = run_cli("jem_bag", "info", str(bag))
    assert info.returncode == 1
    assert "damaged bag" in one_line_error(info)
    assert "Topic: /jem/joint_states" in info.stdout

    done = run_cli("jem_bag", "reindex", str(bag))
    assert done.returncode == 0, done.stderr
    assert (bag / "killed_0.mcap.damaged").exists()
    with BagReader(bag) as reader:
        topics = reader.topics()
        decoded = {t: [] for t in PUBLISHED}
        for topic, msg, _ in reader.decoded([t for t in PUBLISHED if t in topics]):
            decoded[topic].append(msg)
    meta = load_metadata_yaml((bag / "metadata.yaml").read_text())
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    assert counts == {name: t.message_count for name, t in topics.items()}
    # What was recovered is the start of what was published, message for message: all
    # but what the recorder held in its reorder buffer (reorder_window_s = 0.5 s of log
    # time) and its last, open chunk (<= flush_period_s = 0.25 s of writing) and what it
    # had not yet taken (its backlog on a loaded host).
    assert decoded["/jem/joint_states"], "nothing recovered"
    for topic, msgs in decoded.items():
        assert msgs == sent.by_topic[topic][: len(msgs)], topic
    recovered = len(decoded["/jem/joint_states"])
    assert KILL_STEP - 750 - KILL_STEP // 4 <= recovered <= KILL_STEP + 1, recovered
    # The recovered file is a finished MCAP with a summary and the rosbag2 record.
    with open(bag / "killed_0.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert any(m.name == "rosbag2" for m in summary.metadata_indexes)
    # Run again: the bag is complete now, reindex only rewrites metadata.yaml.
    again = run_cli("jem_bag", "reindex", str(bag))
    assert again.returncode == 0 and "complete" in again.stdout


@pytest.fixture
def finished_bag(tmp_path: Path) -> Path:
    return write_run_bag(tmp_path, "run", steps=300, chunk_size=16384)  # several chunks


def test_truncated_file_one_line_errors(finished_bag: Path, tmp_path: Path) -> None:
    mcap_file = finished_bag / "run_0.mcap"
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[: len(data) * 2 // 3])
    info = run_cli("jem_bag", "info", str(finished_bag))
    assert info.returncode == 1
    assert "damaged bag" in one_line_error(info)
    assert "Messages:" in info.stdout  # what is readable is still reported
    replay = run_cli("jem_replay", str(finished_bag), env=ros_env(random.randrange(1, 200)))
    assert replay.returncode == 1
    assert "truncated or corrupt" in one_line_error(replay)


def test_corrupted_chunk_one_line_errors(finished_bag: Path) -> None:
    mcap_file = finished_bag / "run_0.mcap"
    with open(mcap_file, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    data = bytearray(mcap_file.read_bytes())
    at = chunk.chunk_start_offset + chunk.chunk_length // 2  # inside the compressed records
    data[at : at + 16] = bytes(b ^ 0xFF for b in data[at : at + 16])
    mcap_file.write_bytes(bytes(data))
    info = run_cli("jem_bag", "info", str(finished_bag))
    assert info.returncode == 1
    one_line_error(info)
    replay = run_cli("jem_replay", str(finished_bag), env=ros_env(random.randrange(1, 200)))
    assert replay.returncode == 1
    assert "corrupt" in one_line_error(replay)


def test_garbage_and_missing_files(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all" * 10)
    for argv in (["info", str(junk)], ["reindex", str(junk)]):
        done = run_cli("jem_bag", *argv)
        assert done.returncode == 1, argv
        one_line_error(done)
    done = run_cli("jem_bag", "info", str(tmp_path / "none"))
    assert done.returncode == 2  # no bag at that path: the user's input
    assert "no such bag" in one_line_error(done)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    done = run_cli("jem_bag", "reindex", str(empty))
    assert done.returncode == 1
    one_line_error(done)
    replay = run_cli("jem_replay", str(junk), env=ros_env(random.randrange(1, 200)))
    assert replay.returncode == 1
    one_line_error(replay)


def test_replay_decodes_payload_unchanged_by_reindex(finished_bag: Path, tmp_path: Path) -> None:
    """Reindex of a cut file keeps every byte of every recovered payload."""
    with BagReader(finished_bag) as reader:
        before = list(reader.messages())
    mcap_file = finished_bag / "run_0.mcap"
    data = mcap_file.read_bytes()
    with open(mcap_file, "rb") as f:
        summary = make_reader(f).get_summary()
    cut = summary.chunk_indexes[-1].chunk_start_offset + 10  # inside the last chunk
    mcap_file.write_bytes(data[:cut])
    assert run_cli("jem_bag", "reindex", str(finished_bag)).returncode == 0
    with BagReader(finished_bag) as reader:
        after = list(reader.messages())
    assert 0 < len(after) < len(before)
    # The first chunks whole: the same messages, same bytes, same order and log times.
    assert after == before[: len(after)]
    first = next(m for m in after if m.topic == "/jem/controller/status")
    assert deserialize_message(first.data, Float64MultiArray).data[1] == 2.0  # measure, t = 0
