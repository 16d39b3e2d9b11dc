"""The bag format without a ROS graph: schemas, type hashes, metadata, writer/reader, sink."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import yaml
from bag_fixtures import messages_at, write_run_bag
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from jem_msgs_py import qos
from jem_msgs_py.bag import BagError, BagReader, BagWriter, schemas
from jem_msgs_py.bag import metadata as md
from jem_msgs_py.bag.reindex import reindex
from jem_msgs_py.bag.select import TopicSelector
from jem_msgs_py.bag.sink import RecordingSink, cdr_stamp_ns, is_stamped_type

CONTRACT_TYPES = (
    "sensor_msgs/msg/JointState",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/Vector3Stamped",
    "std_msgs/msg/Float64MultiArray",
    "std_msgs/msg/String",
    "rosgraph_msgs/msg/Clock",
    "diagnostic_msgs/msg/DiagnosticArray",
)


def test_full_definition_is_rosbag2_layout() -> None:
    text = schemas.full_definition("sensor_msgs/msg/JointState")
    # The top-level .msg first, as installed (comments kept), then depth first.
    assert text.startswith(schemas.msg_text("sensor_msgs/msg/JointState"))
    parts = text.split("\n" + "=" * 80 + "\n")
    assert [p.splitlines()[0] for p in parts[1:]] == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
    ]
    assert parts[2].endswith(schemas.msg_text("builtin_interfaces/msg/Time"))


def test_each_dependency_once() -> None:
    text = schemas.full_definition("diagnostic_msgs/msg/DiagnosticArray")
    for dep in ("std_msgs/Header", "builtin_interfaces/Time", "diagnostic_msgs/DiagnosticStatus"):
        assert text.count(f"MSG: {dep}\n") == 1, dep
    # DiagnosticStatus names KeyValue without a package: resolved in its own package.
    assert text.count("MSG: diagnostic_msgs/KeyValue\n") == 1
    mf = schemas.full_definition("std_msgs/msg/Float64MultiArray")
    assert "MSG: std_msgs/MultiArrayLayout" in mf and "MSG: std_msgs/MultiArrayDimension" in mf


def test_type_hash_and_names() -> None:
    h = schemas.type_hash("sensor_msgs/msg/JointState")
    assert h.startswith("RIHS01_") and len(h) == 7 + 64
    assert schemas.type_hash("sensor_msgs/JointState") == h
    assert schemas.normalize_type("std_msgs/String") == "std_msgs/msg/String"
    assert schemas.type_name_of(PoseStamped()) == "geometry_msgs/msg/PoseStamped"
    assert schemas.format_type_hash(1, bytes(range(32))).startswith("RIHS01_000102")
    with pytest.raises(schemas.SchemaError, match="not of the form"):
        schemas.split_type("JointState")
    with pytest.raises(schemas.SchemaError):
        schemas.full_definition("sensor_msgs/msg/NoSuchType")


def test_qos_yaml_version_9() -> None:
    text = md.qos_list_to_yaml([md.qos_to_dict(qos.MODE_QOS)])
    profile = yaml.safe_load(text)[0]
    assert profile["history"] == "keep_last" and profile["depth"] == 1
    assert profile["reliability"] == "reliable" and profile["durability"] == "transient_local"
    assert profile["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert list(profile) == [
        "history",
        "depth",
        "reliability",
        "durability",
        "deadline",
        "lifespan",
        "liveliness",
        "liveliness_lease_duration",
        "avoid_ros_namespace_conventions",
    ]
    back = md.qos_from_dict(md.qos_list_from_yaml(text)[0])
    assert back.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert back.reliability == ReliabilityPolicy.RELIABLE
    # Version <= 8 bags store integers; they read as the same names.
    old = md.qos_list_from_yaml("- history: 1\n  depth: 5\n  reliability: 2\n  durability: 2\n")
    assert old[0]["reliability"] == "best_effort" and old[0]["durability"] == "volatile"


def test_every_contract_type_decodes_with_mcap_ros2(tmp_path: Path) -> None:
    """The schema texts are complete: an independent decoder builds every type from them."""
    with BagWriter(tmp_path, "types") as w:
        for k, (topic, msg) in enumerate(messages_at(0).items()):
            w.add_topic(topic, schemas.type_name_of(msg), qos.STATE_QOS)
            w.write_message(topic, msg, k)
    with open(w.mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = {c.topic: d for _, c, _, d in reader.iter_decoded_messages()}
    sent = messages_at(0)
    assert set(decoded) == set(sent)
    assert list(decoded["/jem/joint_states"].position) == list(sent["/jem/joint_states"].position)
    assert decoded["/jem/controller/mode"].data == "rmc"
    assert decoded["/diagnostics"].status[0].message == "step 0"
    for msg_type in CONTRACT_TYPES:
        assert schemas.full_definition(msg_type)


def test_writer_reader_round_trip_and_metadata(tmp_path: Path) -> None:
    bag = write_run_bag(tmp_path, "run", steps=50)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run_0.mcap"]
    info = md.load_metadata_yaml((bag / "metadata.yaml").read_text())
    with BagReader(bag) as reader:
        topics = reader.topics()
        assert reader.message_count == info["message_count"] == 50 * 6 + 1
        assert reader.duration_ns == info["duration"]["nanoseconds"] == 49_000_000
        assert reader.metadata() == info
        assert topics["/jem/joint_states"].type == "sensor_msgs/msg/JointState"
        assert topics["/jem/joint_states"].message_count == 50
        msgs = list(reader.decoded(["/jem/joint_states"]))
        assert [m.log_time_ns for m in msgs] == [k * 1_000_000 for k in range(50)]
        assert isinstance(msgs[0].message, JointState)
        raw = list(reader.messages(["/jem/controller/mode"]))
        assert raw[0].data == serialize_message(String(data="vsc"))  # offline: exact bytes
    assert info["files"][0]["path"] == "run_0.mcap"
    assert info["compression_format"] == "" and info["ros_distro"] == "jazzy"
    with open(bag / "run_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    assert all(c.compression == "zstd" for c in summary.chunk_indexes)
    assert summary.statistics.message_count == info["message_count"]


def test_writer_refuses_bad_use(tmp_path: Path) -> None:
    write_run_bag(tmp_path, "run", steps=2)
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path, "run")
    with pytest.raises(BagError, match="plain folder name"):
        BagWriter(tmp_path, "a/b")
    w = BagWriter(tmp_path / "run2", "run2")  # the bag folder itself is accepted
    assert w.bag_dir == tmp_path / "run2"
    with pytest.raises(BagError, match="add_topic"):
        w.write("/nope", b"\x00\x01\x00\x00", 0)
    with pytest.raises(BagError, match=r"not installed|no installed"):
        w.add_topic("/x", "no_such_pkg/msg/Thing", qos.STATE_QOS)
    w.add_topic("/x", "std_msgs/msg/String", qos.STATE_QOS)
    with pytest.raises(BagError, match="declared as"):
        w.add_topic("/x", "std_msgs/msg/Header", qos.STATE_QOS)
    with pytest.raises(BagError, match="negative"):
        w.write_message("/x", String(data="a"), -1)
    w.close()
    BagWriter(tmp_path, "run", overwrite=True).close()


def test_stamps_from_cdr() -> None:
    js = JointState()
    js.header.stamp.sec, js.header.stamp.nanosec = 12, 345
    assert cdr_stamp_ns(serialize_message(js)) == 12_000_000_345
    assert cdr_stamp_ns(b"\x00\x01") is None
    stamped = {t: is_stamped_type(t) for t in CONTRACT_TYPES}
    assert stamped == {
        "sensor_msgs/msg/JointState": True,
        "geometry_msgs/msg/PoseStamped": True,
        "geometry_msgs/msg/Vector3Stamped": True,
        "std_msgs/msg/Float64MultiArray": False,
        "std_msgs/msg/String": False,
        "rosgraph_msgs/msg/Clock": True,
        "diagnostic_msgs/msg/DiagnosticArray": True,
    }


def test_sink_log_time_rule(tmp_path: Path) -> None:
    """Unstamped messages take the newest stamp; before any stamp, the first one."""
    writer = BagWriter(tmp_path, "sink")
    sink = RecordingSink(writer, "header")
    sink.declare("/mode", "std_msgs/msg/String", [], "")
    sink.declare("/js", "sensor_msgs/msg/JointState", [], "")
    wall = time.time_ns()
    sink.put("/mode", serialize_message(String(data="rmc")), wall)
    for k in (5, 6):
        js = JointState()
        js.header.stamp.nanosec = k * 1_000_000
        sink.put("/js", serialize_message(js), wall)
        sink.put("/mode", serialize_message(String(data=str(k))), wall)
    sink.close()
    assert sink.error is None and sink.written == 5
    with BagReader(writer.bag_dir) as reader:
        got = [(m.topic, m.log_time_ns) for m in reader.messages()]
    assert sorted(got) == sorted(
        [
            ("/mode", 5_000_000),  # came before any stamp: takes the first stamp
            ("/js", 5_000_000),
            ("/mode", 5_000_000),
            ("/js", 6_000_000),
            ("/mode", 6_000_000),
        ]
    )


def test_topic_patterns() -> None:
    sel = TopicSelector(["/jem/**", "/clock", "/a/*/c"], exclude_regex="^/jem/private")
    assert sel.wants("/jem/joint_states") and sel.wants("/jem/controller/mode")
    assert sel.wants("/clock") and sel.wants("/a/b/c")
    assert not sel.wants("/a/b/d/c") and not sel.wants("/rosout") and not sel.wants("/jemx")
    assert not sel.wants("/jem/private/x")
    with pytest.raises(ValueError, match="fully qualified"):
        TopicSelector(["jem/x"])


def test_reindex_of_a_complete_bag_rewrites_only_metadata(tmp_path: Path) -> None:
    bag = write_run_bag(tmp_path, "run", steps=20)
    before = (bag / "run_0.mcap").read_bytes()
    (bag / "metadata.yaml").unlink()
    out = reindex(bag)
    assert not out.rewritten and out.backup_path is None
    assert (bag / "run_0.mcap").read_bytes() == before
    with BagReader(bag) as reader:
        assert md.load_metadata_yaml((bag / "metadata.yaml").read_text()) == reader.metadata()


def test_sink_ignores_stamps_of_topics_on_another_clock(tmp_path: Path) -> None:
    """A diagnostic stamped with wall time does not stretch a sim-time bag."""
    from diagnostic_msgs.msg import DiagnosticArray

    writer = BagWriter(tmp_path, "clocks")
    sink = RecordingSink(writer, "header", use_stamp=lambda topic: topic != "/diagnostics")
    sink.declare("/js", "sensor_msgs/msg/JointState", [], "")
    sink.declare("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", [], "")
    js = JointState()
    js.header.stamp.nanosec = 7_000_000
    diag = DiagnosticArray()
    diag.header.stamp.sec = 1_797_000_000  # a node's wall clock
    sink.put("/js", serialize_message(js), 0)
    sink.put("/diagnostics", serialize_message(diag), 0)
    sink.close()
    with BagReader(writer.bag_dir) as reader:
        assert [m.log_time_ns for m in reader.messages()] == [7_000_000, 7_000_000]
        assert reader.duration_ns == 0


def test_sink_pairs_status_with_its_pose(tmp_path: Path) -> None:
    """The n-th unstamped status takes the n-th pose stamp, in whichever order they come."""
    from std_msgs.msg import Float64MultiArray

    writer = BagWriter(tmp_path, "pairs")
    sink = RecordingSink(writer, "header", stamp_pairs={"/status": "/pose"})
    sink.declare("/status", "std_msgs/msg/Float64MultiArray", [], "")
    sink.declare("/pose", "geometry_msgs/msg/PoseStamped", [], "")
    sink.declare("/js", "sensor_msgs/msg/JointState", [], "")

    def pose(k: int) -> bytes:
        p = PoseStamped()
        p.header.stamp.nanosec = k * 1_000_000
        return serialize_message(p)

    def js(k: int) -> bytes:
        m = JointState()
        m.header.stamp.nanosec = k * 1_000_000
        return serialize_message(m)

    def status(k: int) -> bytes:
        return serialize_message(Float64MultiArray(data=[float(k)]))

    # Step 0: pose first. Step 1: status first, and the next state (step 2) overtakes it.
    for topic, data in (
        ("/js", js(0)),
        ("/pose", pose(0)),
        ("/status", status(0)),
        ("/js", js(1)),
        ("/status", status(1)),
        ("/js", js(2)),
        ("/pose", pose(1)),
    ):
        sink.put(topic, data, 0)
    sink.close()
    with BagReader(writer.bag_dir) as reader:
        got = {int(m.message.data[0]): m.log_time_ns for m in reader.decoded(["/status"])}
    assert got == {0: 0, 1: 1_000_000}
