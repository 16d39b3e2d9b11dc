"""jem_recorder against a real publisher at 1 kHz, and jem_replay of what it recorded.

One recording (module fixture, ~1.5 s of publishing) feeds every test here:
- it decodes whole with an independent reader (mcap_ros2) into the published messages,
  and its the stored CDR decodes with rclpy into the published messages;
- metadata.yaml (and the rosbag2 metadata record) count what was published;
- every channel carries offered_qos_profiles and topic_type_hash; schemas carry their
  dependencies;
- jem_replay reproduces the stream (counts, per-topic order, timing).
"""

from __future__ import annotations

import random
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_fixtures import PUBLISHED, publish_run
from helpers import NodeProcess, RosPeer, ros_env, script
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message

from jem_msgs_py.bag import BagReader
from jem_msgs_py.bag.metadata import load_metadata_yaml, qos_list_from_yaml
from jem_msgs_py.bag.schemas import DELIMITER, type_hash

pytestmark = pytest.mark.ros

STEPS = 1500  # [1 ms steps] 1.5 s at 1 kHz
# Written by the recorder itself from the joint states: /tf at 100 Hz of their stamps.
DERIVED = {"/tf": STEPS // 10, "/tf_static": 1, "/robot_description": 1}
RATE = 0.5  # replay speed factor of the replay test


@pytest.fixture(scope="module")
def domain() -> int:
    return random.SystemRandom().randrange(1, 200)


@pytest.fixture(scope="module")
def recorded(domain: int, tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("rec")
    bag = tmp / "run1"
    peer = RosPeer(domain, name="bag_test_publisher")
    rec = NodeProcess(
        [script("jem_recorder"), "--ros-args", "-p", f"output:={bag}"],
        ros_env(domain),
        tmp / "logs",
    )
    try:
        assert rec.wait_for_output("recording to", timeout=15), rec.stderr()
        sent = publish_run(peer, STEPS)
        rc, _ = rec.stop(signal.SIGINT, timeout=20)
    finally:
        rec.kill()
        peer.close()
    assert rc == 0, rec.stderr()
    return bag, sent, rec.stderr()


def test_layout_and_independent_decode(recorded) -> None:
    bag, sent, log = recorded
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run1_0.mcap"], log
    with open(bag / "run1_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        got: dict[str, list] = {t: [] for t in [*PUBLISHED, *DERIVED]}
        raw: dict[str, list[bytes]] = {t: [] for t in [*PUBLISHED, *DERIVED]}
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            got[channel.topic].append(decoded)
            raw[channel.topic].append(message.data)
        summary = reader.get_summary()
    for topic, msgs in sent.by_topic.items():
        assert len(got[topic]) == len(msgs), (topic, len(got[topic]), len(msgs), log)
        # The stored CDR (as rmw delivered it; its alignment padding is unspecified, so
        # bytes are not compared) decodes with rclpy into exactly the published messages.
        cls = PUBLISHED[topic][0]
        assert [deserialize_message(d, cls) for d in raw[topic]] == msgs, topic
    js = got["/jem/joint_states"]
    for dec, pub in zip(js, sent.by_topic["/jem/joint_states"], strict=True):
        assert list(dec.name) == list(pub.name)
        assert list(dec.position) == list(pub.position)
        assert dec.header.stamp.nanosec == pub.header.stamp.nanosec
    modes = [m.data for m in got["/jem/controller/mode"]]
    assert modes == ["rmc", "vsc", "mcc"]  # the first one only via transient local
    diag = got["/diagnostics"][-1]
    assert (
        diag.status[0].values[0].value
        == sent.by_topic["/diagnostics"][-1].status[0].values[0].value
    )
    assert {t: len(got[t]) for t in DERIVED} == DERIVED
    assert summary.statistics.message_count == sum(len(v) for v in sent.by_topic.values()) + sum(
        DERIVED.values()
    )


def test_metadata_counts_and_qos(recorded) -> None:
    bag, sent, _ = recorded
    info = load_metadata_yaml((bag / "metadata.yaml").read_text())
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["ros_distro"] == "jazzy"
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts == {**{t: sent.count(t) for t in PUBLISHED}, **DERIVED}
    assert info["message_count"] == sum(counts.values())
    # Sim time: log times are the stamps, 1 ms apart, starting at 0.
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0
    assert info["duration"]["nanoseconds"] == (STEPS - 1) * 1_000_000
    by_name = {
        t["topic_metadata"]["name"]: t["topic_metadata"] for t in info["topics_with_message_count"]
    }
    mode = by_name["/jem/controller/mode"]["offered_qos_profiles"][0]
    assert mode["durability"] == "transient_local" and mode["reliability"] == "reliable"
    state = by_name["/jem/joint_states"]["offered_qos_profiles"][0]
    # What rmw reports of a live publisher (and ros2 bag record stores): no history/depth.
    assert state["history"] == "unknown" and state["depth"] == 0
    assert state["liveliness"] == "automatic" and state["reliability"] == "reliable"
    assert state["deadline"] == {"sec": 9223372036, "nsec": 854775807}  # infinite


def test_channels_carry_qos_and_type_hash(recorded) -> None:
    bag, _, _ = recorded
    with open(bag / "run1_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert len(summary.channels) == len(PUBLISHED) + len(DERIVED)
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        offers = qos_list_from_yaml(channel.metadata["offered_qos_profiles"])
        assert len(offers) == 1 and offers[0]["reliability"] == "reliable", channel.topic
        # The hash rmw announced equals the one in the installed type description.
        assert channel.metadata["topic_type_hash"] == type_hash(schema.name), channel.topic
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    names = {s.name: s.data.decode() for s in summary.schemas.values()}
    js = names["sensor_msgs/msg/JointState"]
    assert f"{DELIMITER}\nMSG: std_msgs/Header\n" in js
    assert f"{DELIMITER}\nMSG: builtin_interfaces/Time\n" in js
    diag = names["diagnostic_msgs/msg/DiagnosticArray"]
    assert (
        "MSG: diagnostic_msgs/DiagnosticStatus" in diag and "MSG: diagnostic_msgs/KeyValue" in diag
    )
    meta = [m for m in summary.metadata_indexes if m.name == "rosbag2"]
    assert len(meta) == 1


def test_rosbag2_metadata_record_matches_file(recorded) -> None:
    bag, _, _ = recorded
    with open(bag / "run1_0.mcap", "rb") as f:
        records = list(make_reader(f).iter_metadata())
    serialized = yaml.safe_load(records[0].metadata["serialized_metadata"])
    on_disk = load_metadata_yaml((bag / "metadata.yaml").read_text())
    assert serialized == on_disk


def test_replay_reproduces_the_stream(recorded, domain: int, tmp_path: Path) -> None:
    """jem_replay at rate 0.5, recorded again by a second jem_recorder stamping receive time.

    Same counts, same per-topic order and payloads, and arrival times that follow the
    recorded log times.
    """
    bag, _, _ = recorded
    again = tmp_path / "again"
    rec = NodeProcess(
        [
            script("jem_recorder"),
            "--ros-args",
            "-p",
            f"output:={again}",
            "-p",
            "time_source:=receive",
        ],
        ros_env(domain),
        tmp_path / "logs",
    )
    replay = None
    try:
        assert rec.wait_for_output("recording to", timeout=15), rec.stderr()
        replay = NodeProcess(
            [
                script("jem_replay"),
                str(bag),
                "--ros-args",
                "-p",
                "wait_for_subscribers_s:=10.0",
                "-p",
                f"rate:={RATE}",
            ],
            ros_env(domain),
            tmp_path / "logs",
        )
        assert replay.wait(timeout=30) == 0, replay.stderr()
        time.sleep(1.0)  # the recorder takes what DDS delivered before it is stopped
        rc, _ = rec.stop(signal.SIGINT, timeout=20)
        assert rc == 0, rec.stderr()
    finally:
        rec.kill()
        if replay is not None:
            replay.kill()
    expected: dict[str, list] = {t: [] for t in PUBLISHED}
    got: dict[str, list] = {t: [] for t in PUBLISHED}
    with BagReader(bag) as reader:
        for topic, _, data, log_ns in reader.messages(list(PUBLISHED)):
            expected[topic].append((log_ns, data))
    # Publish times of the second recording: the replay's own source timestamps, so the
    # timing check sees when the replay published, not when the loaded recorder got to it.
    with open(again / "again_0.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(
            topics=list(PUBLISHED), log_time_order=False
        ):
            got[channel.topic].append((message.publish_time, message.data))
    for topic in PUBLISHED:
        assert [d for _, d in got[topic]] == [d for _, d in expected[topic]], (
            topic,
            len(got[topic]),
            len(expected[topic]),
        )
    # Timing: publish times follow the log times scaled by 1/rate. Tolerance: 95 % of the
    # messages within 50 ms of their due time, all within 0.5 s. The replay sleeps to each
    # message's due time; on a shared, loaded 2-core host the scheduler delays a few of
    # them by a few hundred ms (0.22 s seen), while a wrong rate or offset shifts them all.
    js_got, js_exp = got["/jem/joint_states"], expected["/jem/joint_states"]
    lags = np.abs(
        [
            (t - js_got[0][0]) / 1e9 - (log_ns - js_exp[0][0]) / 1e9 / RATE
            for (t, _), (log_ns, _) in zip(js_got, js_exp, strict=True)
        ]
    )
    assert np.percentile(lags, 95) < 0.05 and lags.max() < 0.5, (
        np.percentile(lags, 95),
        lags.max(),
    )
    span = (js_got[-1][0] - js_got[0][0]) / 1e9
    assert span == pytest.approx((STEPS - 1) * 1e-3 / RATE, abs=0.1)


def test_replay_plant_stream_only_with_offset_and_clock(domain: int, tmp_path: Path) -> None:
    """The open-loop case: only the plant's states, from an offset, with a /clock made
    from the bag's time (the bag's own /clock is filtered out here)."""
    from bag_fixtures import write_run_bag
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    source = write_run_bag(tmp_path, "plant", steps=400)
    again = tmp_path / "open_loop"
    rec = NodeProcess(
        [script("jem_recorder"), "--ros-args", "-p", f"output:={again}"],
        ros_env(domain),
        tmp_path / "logs",
    )
    try:
        assert rec.wait_for_output("recording to", timeout=15), rec.stderr()
        replay = NodeProcess(
            [
                script("jem_replay"),
                str(source),
                "--ros-args",
                "-p",
                "topics:=[/jem/joint_states, /jem/motor_states]",
                "-p",
                "start_offset_s:=0.1",
                "-p",
                "rate:=2.0",
                "-p",
                "wait_for_subscribers_s:=10.0",
            ],
            ros_env(domain),
            tmp_path / "logs",
        )
        assert replay.wait(timeout=30) == 0, replay.stderr()
        time.sleep(1.0)
        assert rec.stop(signal.SIGINT, timeout=20)[0] == 0, rec.stderr()
    finally:
        rec.kill()
    with BagReader(again) as reader:
        topics = reader.topics()
        states = [m for m in reader.decoded(["/jem/joint_states"])]
        clocks = [deserialize_message(m.data, Clock) for m in reader.messages(["/clock"])]
    assert set(topics) == {"/jem/joint_states", "/jem/motor_states", "/clock", *DERIVED}
    # From the offset on: steps 100..399, each once, in order (header time source).
    assert [m.log_time_ns for m in states] == [k * 1_000_000 for k in range(100, 400)]
    assert topics["/jem/motor_states"].message_count == 300
    # The synthesised clock: the bag's time at 100 Hz from the offset, increasing.
    ticks = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clocks]
    assert ticks[0] == 100_000_000 and ticks == sorted(ticks)
    assert 25 <= len(ticks) <= 31  # 0.3 s of bag time at 100 Hz
