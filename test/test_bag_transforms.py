"""Bags carry the arm: /tf, /tf_static and /robot_description, readable by every ROS tool.

A short offline run of Sim 4 (the bag the runner writes, as the recorder would) is read by
two independent readers, rosbags (Jazzy typestore) and mcap_ros2 (the schema stored in the
file); the TFMessage definition and hash in the file are the official ones. Chaining the
transforms from ``jem_base`` to ``tool`` gives the reported end-effector pose. The raw
records in file order have non-decreasing log times (``mcap doctor
--strict-message-order``), for the offline writer here and for the recorder's sink.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import PARAMS_DIR, assert_log_time_order, frame_position, run_cli
from mcap.records import Schema
from rosbags.typesys import Stores, get_typestore

from jem_msgs_py import topics
from jem_msgs_py.bag import BagReader, BagWriter
from jem_msgs_py.bag.sink import RecordingSink
from jem_msgs_py.transforms import TF_TYPE, ArmTransforms, decode_tf_message, default_urdf_text

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
END_TIME_S = 0.6
EE_POSE = topics.resolve(topics.EE_POSE)


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tf") / "sim4"
    res = run_cli(
        "jem_sim",
        "run",
        str(PARAMS_DIR / "scenarios" / "sim4_auto.yaml"),
        "--out",
        str(out),
        "--end-time",
        str(END_TIME_S),
        "--offline",
        "--quiet",
        timeout=180,
    )
    assert res.returncode == 0, res.stderr
    return out


def rosbags_decode(raw: bytes, msg_type: str) -> Any:
    """``raw`` decoded by rosbags' Jazzy typestore.

    Through ``deserialize_cdr``, except for the one case where its size check trips on
    valid data: a JointState with empty float64 sequences (``effort_command``), which
    Fast-CDR (rclpy, hence every publisher of the graph) pads to 8 even when empty and
    rosbags (0.11) does not count; the values decode right (checked here against rclpy).
    """
    try:
        return TYPESTORE.deserialize_cdr(raw, msg_type)
    except Exception:
        if msg_type != "sensor_msgs/msg/JointState":
            raise
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    msgdef = TYPESTORE.get_msgdef(msg_type)
    msg, pos = msgdef.deserialize_cdr_le(bytes(raw[4:]), 0, msgdef.cls, TYPESTORE)
    ref = deserialize_message(bytes(raw), JointState)
    empty = sum(not len(getattr(ref, f)) for f in ("position", "velocity", "effort"))
    assert 0 < len(raw) - 4 - pos <= 3 + 4 * empty, (len(raw), pos)
    for field in ("name", "position", "velocity", "effort"):
        assert list(getattr(msg, field)) == list(getattr(ref, field)), field
    return msg


def _rosbags_messages(bag: Path) -> dict[str, list[tuple[int, Any]]]:
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        for conn, timestamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((timestamp, rosbags_decode(raw, conn.msgtype)))
    return out


def test_rosbags_decodes_the_arm_and_transforms_equal_the_pose(bag: Path) -> None:
    got = _rosbags_messages(bag)
    for topic in (topics.TF, topics.TF_STATIC, topics.ROBOT_DESCRIPTION):
        assert got.get(topic), topic
    ((_, description),) = got[topics.ROBOT_DESCRIPTION]
    assert description.data == default_urdf_text()
    ((_, static),) = got[topics.TF_STATIC]
    assert [(t.header.frame_id, t.child_frame_id) for t in static.transforms] == [
        ("link12", topics.TOOL_FRAME)
    ]
    arm = ArmTransforms(description.data, topics.JOINT_NAMES)
    tf_by_stamp = {}
    for log_time, msg in got[topics.TF]:
        assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == arm.moving_frames
        stamps = {t.header.stamp.sec * 10**9 + t.header.stamp.nanosec for t in msg.transforms}
        assert stamps == {log_time}
        tf_by_stamp[log_time] = msg
    # /tf at 100 Hz of the 1 kHz states (the recorder's default tf_rate_hz), from t = 0
    assert sorted(tf_by_stamp) == [k * 10_000_000 for k in range(len(tf_by_stamp))]
    assert len(tf_by_stamp) == int(END_TIME_S * 100) + 1
    poses = {
        p.header.stamp.sec * 10**9 + p.header.stamp.nanosec: p.pose.position
        for _, p in got[EE_POSE]
    }
    compared = 0
    for stamp, msg in tf_by_stamp.items():
        if stamp in poses:
            p = poses[stamp]
            tool = frame_position(topics.TOOL_FRAME, msg, static)
            assert np.abs(tool - [p.x, p.y, p.z]).max() < 1e-9, stamp
            compared += 1
    assert compared >= len(tf_by_stamp) - 1
    assert topics.BASE_FRAME in description.data and 'link name="base_link"' not in description.data


def test_schema_is_the_official_one_and_mcap_ros2_decodes(bag: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mcap = next(bag.glob("*.mcap"))
    with open(mcap, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        tf_schema: Schema = schemas[TF_TYPE]
        assert tf_schema.encoding == "ros2msg"
        official = TYPESTORE.generate_msgdef(TF_TYPE, ros_version=2)[0]
        # the same dependency types (ours in rosbag2's order, with the installed comments)
        ours = {line for line in tf_schema.data.decode().splitlines() if line.startswith("MSG: ")}
        assert ours == {line for line in official.splitlines() if line.startswith("MSG: ")}
        assert tf_schema.data.decode().startswith("geometry_msgs/TransformStamped[] transforms\n")
        counts = {}
        for _, channel, message, decoded in reader.iter_decoded_messages(
            topics=[topics.TF, topics.TF_STATIC, topics.ROBOT_DESCRIPTION]
        ):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == topics.TF:
                ours = decode_tf_message(message.data)
                assert [t.child_frame_id for t in decoded.transforms] == [
                    t.child_frame_id for t in ours.transforms
                ]
                for a, b in zip(decoded.transforms, ours.transforms, strict=True):
                    assert a.transform.rotation.w == b.transform.rotation.w
                    assert a.transform.translation.z == b.transform.translation.z
    assert counts[topics.TF_STATIC] == counts[topics.ROBOT_DESCRIPTION] == 1
    assert counts[topics.TF] == int(END_TIME_S * 100) + 1
    metadata = (bag / "metadata.yaml").read_text()
    assert TYPESTORE.hash_rihs01(TF_TYPE) in metadata


def test_every_message_decodes_with_rosbags_and_converts_to_sqlite3(bag: Path, tmp_path) -> None:
    from rosbags.convert import convert
    from rosbags.highlevel import AnyReader

    with BagReader(bag) as ours:
        expected = {t: i.message_count for t, i in ours.topics().items() if i.message_count}
    got = _rosbags_messages(bag)  # deserialises every message
    assert {t: len(v) for t, v in got.items()} == expected
    dst = tmp_path / "sqlite"
    convert(
        srcs=[bag],
        dst=dst,
        dst_storage="sqlite3",
        dst_version=9,
        compress=None,
        compress_mode="file",
        default_typestore=TYPESTORE,
        typestore=None,
        exclude_topics=(),
        include_topics=(),
        exclude_msgtypes=(),
        include_msgtypes=(),
    )
    assert list(dst.glob("*.db3"))
    with AnyReader([dst], default_typestore=TYPESTORE) as reader:
        counts: dict[str, int] = {}
        for conn, _, raw in reader.messages():
            rosbags_decode(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    assert counts == expected


def test_offline_bag_is_in_log_time_order(bag: Path) -> None:
    records = assert_log_time_order(next(bag.glob("*.mcap")))
    # the arm comes first, at the first stamp
    assert {records[0][0], records[1][0]} == {topics.ROBOT_DESCRIPTION, topics.TF_STATIC}
    assert json.loads((bag / "summary.json").read_text())["completed"]


def _stamped(sec: int, nanosec: int = 0) -> bytes:
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = sec, nanosec
    return serialize_message(msg)


@pytest.mark.parametrize("backend", ["python", "auto"])
def test_recorder_sink_writes_out_of_order_stamps_in_order(tmp_path: Path, backend: str) -> None:
    """Stamps taken out of order (one topic's batch before another's) are written sorted;
    one older than the reorder window is logged at the last written time and counted."""
    writer = BagWriter(tmp_path, "rec", backend=backend)
    sink = RecordingSink(writer, "header", reorder_window_ns=2_000_000_000)
    for name in ("/a", "/b"):
        sink.declare(name, "rosgraph_msgs/msg/Clock", [], "")
    arrivals = [("/a", 1), ("/a", 2), ("/a", 3), ("/b", 1), ("/b", 2), ("/a", 6), ("/b", 3)]
    arrivals += [("/a", 9), ("/b", 1)]  # /b at 1 s: 8 s late, past the 2 s window
    for name, sec in arrivals:
        sink.put(name, _stamped(sec), 0)
    sink.close()
    assert sink.error is None and sink.late == 1
    records = assert_log_time_order(writer.mcap_path)
    assert [t // 10**9 for _, t in records] == [1, 1, 2, 2, 3, 3, 6, 6, 9]
    assert records[-2][0] == "/b"  # the late one, logged at the last written time (6 s)


def test_rate_schedule_many_is_one_by_one() -> None:
    """The chunk path's vectorised schedule picks the stamps the per-step one picks."""
    from jem_msgs_py.transforms import RateSchedule

    rng = np.random.default_rng(7)
    for rate in (100.0, 30.0, 1000.0, 0.0):
        stamps = np.cumsum(rng.integers(1, 4_000_000, size=3000)).astype(np.int64)
        one, many = RateSchedule(rate), RateSchedule(rate)
        expected = np.array([one.due(int(s)) for s in stamps])
        cuts = np.sort(rng.choice(np.arange(1, stamps.size), size=12, replace=False))
        got = np.concatenate([many.due_many(part) for part in np.split(stamps, cuts)])
        assert np.array_equal(got, expected), rate
        assert expected.sum() > 1


def test_rate_schedule_would_be_due_is_due_without_advancing() -> None:
    """The recorder's look at a stamp before parsing: the answer due() gives, no side effect."""
    from jem_msgs_py.transforms import RateSchedule

    rng = np.random.default_rng(8)
    for rate in (100.0, 30.0, 0.0):
        stamps = np.cumsum(rng.integers(1, 4_000_000, size=2000)).astype(np.int64)
        peeked, plain = RateSchedule(rate), RateSchedule(rate)
        for s in stamps:
            look = peeked.would_be_due(int(s))
            assert look == peeked.would_be_due(int(s))  # looking twice changes nothing
            assert peeked.due(int(s)) == look == plain.due(int(s))


def test_joint_state_stamp_is_the_read_stamp() -> None:
    from rclpy.serialization import serialize_message

    from jem_msgs_py.convert import make_joint_state
    from jem_msgs_py.state_cdr import JointStateBytes

    names = [f"j{i}" for i in range(1, 13)]
    reader = JointStateBytes(names)
    values = np.linspace(-1.0, 1.0, 12)
    data = serialize_message(make_joint_state(1_234_567_891_011, names, values, values, values))
    assert reader.stamp(data) == reader.read(data)[0] == 1_234_567_891_011
    assert reader.stamp(data[:-8]) is None


def test_jem_plot_draws_the_arm_from_the_bag(bag: Path, tmp_path: Path) -> None:
    """``jem_plot --arm``: the arm's tool point at an instant is the reported pose there."""
    from jem_msgs_py.arm_plot import arm_at

    out = tmp_path / "arm.png"
    res = run_cli("jem_plot", str(bag), "--arm", "0", "0.3", "0.6", "-o", str(out))
    assert res.returncode == 0, res.stderr
    assert out.stat().st_size > 10_000 and "3 instants" in res.stdout
    arms, paths = arm_at(bag, [0.3])
    ((t, points),) = arms
    assert t == pytest.approx(0.3) and points.shape == (14, 3)  # jem_base, link1..12, tool
    with BagReader(bag) as reader:
        pose = next(
            m.pose.position for _, m, log in reader.decoded([EE_POSE]) if log == 300_000_000
        )
    assert np.abs(points[-1] - [pose.x, pose.y, pose.z]).max() < 1e-9
    assert paths["ee"].shape == (int(END_TIME_S * 100) + 1, 3)
    # one line and exit 2 for two bags; exit 1 for a bag without /tf
    two = run_cli("jem_plot", str(bag), str(bag), "--arm", "0", "-o", str(out))
    assert two.returncode == 2 and "--arm draws one bag" in two.stderr
    from bag_fixtures import write_run_bag

    old = write_run_bag(tmp_path, "old", steps=20)
    res = run_cli("jem_plot", str(old), "--arm", "0", "-o", str(out))
    assert res.returncode == 1 and "no /tf" in res.stderr and len(res.stderr.splitlines()) == 1
