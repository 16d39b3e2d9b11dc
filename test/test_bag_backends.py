"""BagWriter's two MCAP backends (foxglove-sdk's compiled writer, the ``mcap`` package)
write bags that read alike, keep declared topics without messages, and valid CRCs."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest
from bag_fixtures import messages_at
from mcap.reader import make_reader
from rclpy.serialization import serialize_message

from jem_msgs_py import qos
from jem_msgs_py.bag import BagError, BagReader, BagWriter, scan, schemas
from jem_msgs_py.bag import metadata as md

EMPTY_TOPIC = "/jem/never_published"


STEPS = 300
# Serialised once: rclpy's padding bytes differ from call to call.
PAYLOADS = [
    [
        (topic, schemas.type_name_of(msg), serialize_message(msg))
        for topic, msg in messages_at(k).items()
    ]
    for k in range(STEPS)
]


def _write(parent: Path, backend: str) -> BagWriter:
    with BagWriter(parent, backend, backend=backend, chunk_size=8192) as writer:  # many chunks
        assert writer.backend == backend
        writer.add_topic(EMPTY_TOPIC, "std_msgs/msg/String", qos.MODE_QOS)
        for k, step in enumerate(PAYLOADS):
            for topic, msg_type, data in step:
                if not writer.has_topic(topic):
                    writer.add_topic(topic, msg_type, qos.STATE_QOS)
                writer.write(topic, data, k * 1_000_000)
    return writer


def _crcs_hold(path: Path, backend: str = "foxglove") -> None:
    """The DataEnd CRC covers the data section, the Footer CRC the summary section
    (the ``mcap`` package writes 0, "not computed", for the data section)."""
    data = path.read_bytes()
    footer = data[-8 - 29 : -8]
    opcode, _, summary_start, summary_offset_start, summary_crc = struct.unpack("<BQQQI", footer)
    assert opcode == 0x02 and 0 < summary_start <= summary_offset_start
    data_end = summary_start - 13
    assert data[data_end] == 0x0F
    (data_crc,) = struct.unpack_from("<I", data, data_end + 9)
    if not (backend == "python" and data_crc == 0):
        assert data_crc == zlib.crc32(data[:data_end])
    assert summary_crc == zlib.crc32(data[summary_start : len(data) - 8 - 4])


def test_backends_write_bags_that_read_alike(tmp_path: Path) -> None:
    bags = {b: _write(tmp_path, b) for b in ("python", "foxglove")}
    seen = {}
    for backend, writer in bags.items():
        info = md.load_metadata_yaml(writer.metadata_path.read_text())
        with BagReader(writer.bag_dir) as reader:
            assert reader.metadata() == info  # metadata.yaml says what the file holds
            topics = reader.topics()
            assert topics[EMPTY_TOPIC].message_count == 0
            assert topics[EMPTY_TOPIC].offered_qos_profiles == [md.qos_to_dict(qos.MODE_QOS)]
            messages = list(reader.messages())
            assert reader.message_count == len(messages) == info["message_count"]
        with open(writer.mcap_path, "rb") as f:
            mcap = make_reader(f, validate_crcs=True)
            summary = mcap.get_summary()
            assert mcap.get_header().profile == "ros2"
            records = {m.name: m.metadata for m in mcap.iter_metadata()}
            sequences: dict[int, list[int]] = {}
            for _, channel, message in mcap.iter_messages(log_time_order=False):
                sequences.setdefault(channel.id, []).append(message.sequence)
                assert message.publish_time == message.log_time
        assert len(summary.chunk_indexes) > 3
        assert all(c.compression == "zstd" for c in summary.chunk_indexes)
        assert summary.statistics.channel_count == len(topics)
        assert all(s == list(range(1, len(s) + 1)) for s in sequences.values())
        assert md.METADATA_RECORD in records
        assert records[md.METADATA_RECORD]["serialized_metadata"] == md.dump_serialized_metadata(
            info
        )
        _crcs_hold(writer.mcap_path, backend)
        # Topics by name (channel ids follow the first message with foxglove).
        seen[backend] = (
            {
                t: (i.type, i.message_count, i.offered_qos_profiles, i.type_description_hash)
                for t, i in topics.items()
            },
            messages,
            info["duration"],
            info["starting_time"],
        )
    assert seen["python"] == seen["foxglove"]


def test_a_bag_without_messages_keeps_its_topics(tmp_path: Path) -> None:
    with BagWriter(tmp_path, "empty", backend="foxglove") as writer:
        writer.add_topic("/a", "std_msgs/msg/String", qos.MODE_QOS)
        writer.add_topic("/b", "sensor_msgs/msg/JointState", qos.STATE_QOS)
    with BagReader(writer.bag_dir) as reader:
        assert {t: i.type for t, i in reader.topics().items()} == {
            "/a": "std_msgs/msg/String",
            "/b": "sensor_msgs/msg/JointState",
        }
        assert reader.message_count == 0
    _crcs_hold(writer.mcap_path)
    assert scan(writer.bag_dir).complete


def test_publish_time_needs_the_python_backend(tmp_path: Path) -> None:
    payload = serialize_message(messages_at(0)["/clock"])
    with BagWriter(tmp_path, "fox", backend="foxglove") as fox:
        fox.add_topic("/clock", "rosgraph_msgs/msg/Clock", qos.CLOCK_QOS)
        fox.write("/clock", payload, 5, publish_time_ns=5)  # equal: fine
        with pytest.raises(BagError, match="backend='python'"):
            fox.write("/clock", payload, 5, publish_time_ns=4)
    with BagWriter(tmp_path, "py", backend="python") as py:
        py.add_topic("/clock", "rosgraph_msgs/msg/Clock", qos.CLOCK_QOS)
        py.write("/clock", payload, 5, publish_time_ns=4)
    with open(py.mcap_path, "rb") as f:
        (_, _, message), *_ = make_reader(f).iter_messages()
    assert (message.log_time, message.publish_time) == (5, 4)
    with pytest.raises(BagError, match="backend"):
        BagWriter(tmp_path, "x", backend="rust")


@pytest.mark.parametrize("backend", ["python", "foxglove"])
def test_write_many_is_write_at_one_log_time(tmp_path: Path, backend: str) -> None:
    step = [(topic, data) for topic, _, data in PAYLOADS[3]]
    bags = []
    for name in ("many", "one"):
        with BagWriter(tmp_path, name, backend=backend) as writer:
            for topic, msg_type, _ in PAYLOADS[3]:
                writer.add_topic(topic, msg_type, qos.STATE_QOS)
            if name == "many":
                writer.write_many(step, 3_000_000)
                writer.write_many(step, 4_000_000)
                with pytest.raises(BagError, match="add_topic"):
                    writer.write_many([("/nope", b"")], 5_000_000)
                with pytest.raises(BagError, match="negative"):
                    writer.write_many(step, -1)
            else:
                for ns in (3_000_000, 4_000_000):
                    for topic, data in step:
                        writer.write(topic, data, ns)
        with BagReader(writer.bag_dir) as reader:
            bags.append((reader.topics(), reader.duration_ns, sorted(reader.messages())))
    assert bags[0] == bags[1]
    assert len(bags[0][2]) == 2 * len(step) and bags[0][1] == 1_000_000


@pytest.mark.parametrize("backend", ["python", "foxglove"])
def test_write_batch_is_write_in_order(tmp_path: Path, backend: str) -> None:
    """Records in file order (topic, log time, sequence, payload), the topics' order and
    counts: a batch over several log times gives what one write per message gives."""
    steps = range(5, 40)
    bags = []
    for name in ("batch", "one"):
        with BagWriter(tmp_path, name, backend=backend, chunk_size=4096) as writer:
            for topic, msg_type, _ in reversed(PAYLOADS[0]):  # declared in another order
                writer.add_topic(topic, msg_type, qos.STATE_QOS)
            items = [(t, d, k * 1_000_000) for k in steps for t, _, d in PAYLOADS[k]]
            if name == "batch":
                with pytest.raises(BagError, match="add_topic"):
                    writer.write_batch(["/nope"], [b""], [0])
                with pytest.raises(BagError, match="negative"):
                    writer.write_batch([items[0][0]], [items[0][1]], [-1])
                half = len(items) // 2
                for part in (items[:half], items[half:]):
                    writer.write_batch(*(list(x) for x in zip(*part, strict=True)))
            else:
                for topic, data, ns in items:
                    writer.write(topic, data, ns)
        found: list = []
        result = scan(writer.bag_dir, on_message=found.append)
        names = {cid: ch.topic for cid, ch in result.channels.items()}
        records = [(names[m.channel_id], m.log_time, m.sequence, bytes(m.data)) for m in found]
        info = writer.metadata()
        del info["relative_file_paths"], info["files"]  # they name the bag
        bags.append((info, records))
    assert bags[0] == bags[1]
    assert len(bags[0][1]) == sum(len(PAYLOADS[k]) for k in steps)
