"""Reads rosbag2-layout MCAP bags, and scans damaged ones.

:class:`BagReader` reads a finished bag through its summary (chunk indexes,
statistics) and yields messages in log-time order. A file without a summary
(a recorder that was killed) is refused with a :class:`BagError` that points
to ``jem_bag reindex``; :func:`scan` reads such a file front to back and
reports everything up to the last complete, CRC-valid chunk.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk

from jem_msgs_py.bag import metadata as md
from jem_msgs_py.bag import schemas
from jem_msgs_py.bag.errors import BagError, BagPathError

# What a damaged or foreign file can raise inside the mcap library.
_READ_ERRORS = (McapError, OSError, EOFError, ValueError, KeyError, struct.error, zlib.error)
try:  # zstandard raises its own error on a corrupt frame
    import zstandard

    _READ_ERRORS = (*_READ_ERRORS, zstandard.ZstdError)
except ImportError:  # pragma: no cover - zstandard is a requirement
    pass


MAGIC = b"\x89MCAP0\r\n"


def magic_problem(mcap_path: Path) -> str | None:
    """Why ``mcap_path`` is not an MCAP file at all (None when it starts like one)."""
    try:
        with open(mcap_path, "rb") as f:
            head = f.read(len(MAGIC))
    except OSError as exc:
        return f"cannot open: {exc.strerror}"
    if not head:
        return "empty file (0 bytes): not an MCAP file, nothing to recover"
    if head != MAGIC[: len(head)] or len(head) < len(MAGIC):
        return "not an MCAP file (bad magic), nothing to recover"
    return None


def metadata_problem(bag_dir: Path | None) -> str | None:
    """Why the folder's ``metadata.yaml`` is unusable (None when fine or absent)."""
    if bag_dir is None:
        return None
    meta = bag_dir / md.METADATA_FILE
    if not meta.exists():
        return f"{meta}: missing"
    try:
        info = md.load_metadata_yaml(meta.read_text(encoding="utf-8"))
        rel = info["relative_file_paths"][0]
    except UnicodeDecodeError:
        return f"{meta}: not UTF-8 text"
    except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        return f"{meta}: unreadable ({_one_line(exc)})"
    if not isinstance(rel, str) or not (bag_dir / rel).is_file():
        return f"{meta}: names a file that is not there ({rel!r})"
    return None


def locate(path: str | Path) -> tuple[Path | None, Path]:
    """``(bag folder or None, .mcap file)`` for a bag folder or an ``.mcap`` path."""
    path = Path(path)
    if path.is_dir():
        meta = path / md.METADATA_FILE
        if meta.is_file():
            try:
                info = md.load_metadata_yaml(meta.read_text(encoding="utf-8"))
                rel = info["relative_file_paths"][0]
                if (path / rel).is_file():
                    return path, path / rel
            except (OSError, ValueError, KeyError, IndexError, TypeError):
                pass  # a stale or broken metadata.yaml: fall back to the file name
        preferred = path / f"{path.name}_0.mcap"
        if preferred.is_file():
            return path, preferred
        found = sorted(path.glob("*.mcap"))
        if len(found) == 1:
            return path, found[0]
        if not found:
            raise BagPathError(f"{path}: no .mcap file in this folder")
        raise BagPathError(f"{path}: several .mcap files; name the one to read")
    if path.is_file():
        return (path.parent if (path.parent / md.METADATA_FILE).exists() else None), path
    raise BagPathError(f"{path}: no such bag (folder or .mcap file)")


def _repair_advice(mcap_path: Path) -> str:
    """Name ``jem_bag reindex`` only when a scan finds something it could recover."""
    try:
        found = scan(mcap_path)
    except BagError:
        return "nothing recoverable"
    if not found.channels:
        return "nothing recoverable (no complete schema or channel record)"
    return f"'jem_bag reindex' recovers the readable part ({found.message_count} messages)"


class RawMessage(NamedTuple):
    topic: str
    msg_type: str  # pkg/msg/Type
    data: bytes  # CDR as stored
    log_time_ns: int


class DecodedMessage(NamedTuple):
    topic: str
    message: Any
    log_time_ns: int


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text[:200]


def _channel_topic_info(channel: Channel, schema: Schema | None, count: int) -> md.TopicInfo:
    qos_text = channel.metadata.get("offered_qos_profiles", "")
    try:
        offers = md.qos_list_from_yaml(qos_text)
    except Exception:  # foreign metadata must not stop a read
        offers = []
    return md.TopicInfo(
        name=channel.topic,
        type=schema.name if schema is not None else "",
        offered_qos_profiles=offers,
        type_description_hash=channel.metadata.get("topic_type_hash", ""),
        serialization_format=channel.message_encoding,
        message_count=count,
    )


class BagReader:
    """A finished bag: ``BagReader(path)`` with a bag folder or an ``.mcap`` file."""

    def __init__(self, path: str | Path) -> None:
        self.bag_dir, self.mcap_path = locate(path)
        problem = magic_problem(self.mcap_path)
        if problem is not None:  # reindex cannot help a file that is not MCAP
            raise BagError(f"{self.mcap_path}: {problem}")
        try:
            self._file = open(self.mcap_path, "rb")  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise BagError(f"{self.mcap_path}: cannot open: {exc.strerror}") from None
        try:
            # Chunk CRCs are checked as chunks are read: a flipped byte is an error, not data.
            self._reader = make_reader(self._file, validate_crcs=True)
            self.header = self._reader.get_header()
            summary = self._reader.get_summary()
        except _READ_ERRORS as exc:
            self._file.close()
            # The footer/summary is what a killed recorder never wrote; the
            # library's own message (a bogus record length) says little.
            del exc
            raise BagError(
                f"{self.mcap_path}: truncated or corrupt MCAP (no valid footer and summary); "
                + _repair_advice(self.mcap_path)
            ) from None
        if summary is None or summary.statistics is None:
            self._file.close()
            raise BagError(
                f"{self.mcap_path}: no summary (recording interrupted?); "
                + _repair_advice(self.mcap_path)
            )
        self._summary = summary
        self.statistics: Statistics = summary.statistics

    # -- what the bag holds -------------------------------------------------------------------

    def topics(self) -> dict[str, md.TopicInfo]:
        """Topic name -> :class:`TopicInfo` (type, count, offered QoS, type hash)."""
        out = {}
        counts = self.statistics.channel_message_counts
        for cid, channel in sorted(self._summary.channels.items()):
            schema = self._summary.schemas.get(channel.schema_id)
            out[channel.topic] = _channel_topic_info(channel, schema, counts.get(cid, 0))
        return out

    @property
    def message_count(self) -> int:
        return int(self.statistics.message_count)

    @property
    def start_ns(self) -> int:
        return int(self.statistics.message_start_time)

    @property
    def end_ns(self) -> int:
        return int(self.statistics.message_end_time)

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0

    def schema_text(self, msg_type: str) -> str:
        for schema in self._summary.schemas.values():
            if schema.name == msg_type:
                return schema.data.decode("utf-8", errors="replace")
        raise BagError(f"{self.mcap_path}: no schema {msg_type}")

    def metadata(self) -> dict[str, Any]:
        """Bag metadata rebuilt from the summary (what ``metadata.yaml`` should say)."""
        return md.bag_metadata(
            self.mcap_path.name, self.topics().values(), self.start_ns, self.end_ns
        )

    # -- messages -----------------------------------------------------------------------------

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[RawMessage]:
        """``RawMessage(topic, msg_type, data, log_time_ns)`` (a tuple), in log-time order.

        ``topics``: only these (all when None). ``start_ns``/``end_ns``: log-time
        window [ns], end exclusive. A corrupt chunk met on the way raises
        :class:`BagError`.
        """
        wanted = None if topics is None else list(topics)
        try:
            for schema, channel, message in self._reader.iter_messages(
                topics=wanted, start_time=start_ns, end_time=end_ns, log_time_order=True
            ):
                yield RawMessage(
                    channel.topic,
                    schema.name if schema is not None else "",
                    message.data,
                    message.log_time,
                )
        except _READ_ERRORS as exc:
            raise BagError(f"{self.mcap_path}: corrupt data ({_one_line(exc)})") from None

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[DecodedMessage]:
        """``DecodedMessage(topic, message, log_time_ns)`` (a tuple), in log-time order,
        deserialised with ``rclpy.serialization`` (``tf2_msgs/msg/TFMessage``, when no
        tf2_msgs package is installed, by :func:`jem_msgs_py.transforms.decode_tf_message`)."""
        from rclpy.serialization import deserialize_message

        from jem_msgs_py import transforms

        classes: dict[str, Any] = {}
        for topic, msg_type, data, log_time in self.messages(topics):
            cls = classes.get(msg_type)
            if cls is None:
                try:
                    cls = classes[msg_type] = schemas.message_class(msg_type)
                except schemas.SchemaError as exc:
                    if msg_type != transforms.TF_TYPE:
                        raise BagError(f"{self.mcap_path}: {exc}") from None
                    cls = classes[msg_type] = transforms.decode_tf_message  # no tf2_msgs here
            try:
                msg = (
                    cls(data)
                    if cls is transforms.decode_tf_message
                    else deserialize_message(data, cls)
                )
            except Exception as exc:
                raise BagError(
                    f"{self.mcap_path}: message on {topic} does not decode as {msg_type} "
                    f"({_one_line(exc)})"
                ) from None
            yield DecodedMessage(topic, msg, log_time)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class ScanResult:
    """What a front-to-back read of an MCAP file found."""

    path: Path
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    chunks: int = 0
    valid_bytes: int = 0  # [bytes] up to the end of the last record read whole
    file_bytes: int = 0
    complete: bool = False  # the footer was reached
    error: str | None = None  # why the read stopped early
    header_library: str = ""
    header_profile: str = ""

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def topics(self) -> dict[str, md.TopicInfo]:
        out = {}
        for cid, channel in sorted(self.channels.items()):
            schema = self.schemas.get(channel.schema_id)
            out[channel.topic] = _channel_topic_info(channel, schema, self.counts.get(cid, 0))
        return out

    def metadata(self) -> dict[str, Any]:
        return md.bag_metadata(self.path.name, self.topics().values(), self.start_ns, self.end_ns)


def scan(
    path: str | Path,
    on_message: Callable[[Message], None] | None = None,
) -> ScanResult:
    """Read ``path`` front to back, stopping at the first incomplete or corrupt record.

    Every chunk is checked against its CRC and decompressed; a chunk that fails
    ends the scan (nothing after it is trusted). ``on_message`` receives every
    message of the readable part in file order. Never raises for damaged
    content; ``BagError`` only when the file cannot be opened or is not MCAP.
    """
    _, mcap_path = locate(path)
    result = ScanResult(path=mcap_path)
    try:
        result.file_bytes = mcap_path.stat().st_size
        stream = open(mcap_path, "rb")  # noqa: SIM115
    except OSError as exc:
        raise BagError(f"{mcap_path}: cannot open: {exc.strerror}") from None
    with stream:
        if stream.read(8) != MAGIC:
            raise BagError(f"{mcap_path}: {magic_problem(mcap_path)}")
        stream.seek(0)
        reader = StreamReader(stream, emit_chunks=True, record_size_limit=1 << 31)
        pending_messages: list[Message] = []
        seen_any = False

        def take(record: Any, in_chunk: bool) -> None:
            nonlocal seen_any
            if isinstance(record, Schema):
                result.schemas[record.id] = record
            elif isinstance(record, Channel):
                result.channels[record.id] = record
            elif isinstance(record, Message):
                cid = record.channel_id
                result.counts[cid] = result.counts.get(cid, 0) + 1
                t = record.log_time
                if not seen_any or t < result.start_ns:
                    result.start_ns = t
                if not seen_any or t > result.end_ns:
                    result.end_ns = t
                seen_any = True
                if on_message is not None:
                    pending_messages.append(record)

        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    inner = breakup_chunk(record, validate_crc=True)
                    for item in inner:
                        take(item, True)
                    result.chunks += 1
                elif isinstance(record, Footer):
                    result.complete = True
                elif isinstance(record, DataEnd):
                    pass
                else:
                    if hasattr(record, "profile"):
                        result.header_profile = record.profile
                        result.header_library = record.library
                    take(record, False)
                result.valid_bytes = int(getattr(reader._stream, "count", 0))
                if on_message is not None and pending_messages:
                    for message in pending_messages:
                        on_message(message)
                    pending_messages.clear()
        except _READ_ERRORS as exc:
            pending_messages.clear()  # the failing record's messages are not trusted
            reason = _one_line(exc) if str(exc) else type(exc).__name__
            if isinstance(exc, (struct.error, EOFError)) or type(exc).__name__ == "EndOfFile":
                reason = "the file ends inside a record"
            result.error = f"{reason} (readable up to byte {result.valid_bytes})"
        except Exception as exc:
            pending_messages.clear()
            result.error = f"{type(exc).__name__}: {_one_line(exc)}"
    if not result.complete and result.error is None:
        result.error = "file ends before the footer"
    return result


def verify(path: str | Path) -> str | None:
    """Check a bag without parsing its messages: every record complete, every chunk's
    data decompressing to its stored CRC, the footer reached.

    Returns None when the file is sound, else a one-line reason. Cheaper than
    :func:`scan` (no message records are built); what ``jem_replay`` runs before
    publishing anything, so a damaged bag is refused rather than played half.
    """
    from mcap.stream_reader import get_chunk_data_stream

    _, mcap_path = locate(path)
    try:
        stream = open(mcap_path, "rb")  # noqa: SIM115
    except OSError as exc:
        raise BagError(f"{mcap_path}: cannot open: {exc.strerror}") from None
    with stream:
        if stream.read(8) != MAGIC:
            return magic_problem(mcap_path) or "not an MCAP file (bad magic)"
        stream.seek(0)
        reader = StreamReader(stream, emit_chunks=True, record_size_limit=1 << 31)
        chunks = 0
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    get_chunk_data_stream(record, validate_crc=True)
                    chunks += 1
                elif isinstance(record, Footer):
                    return None
        except _READ_ERRORS as exc:
            if isinstance(exc, (struct.error, EOFError)) or type(exc).__name__ == "EndOfFile":
                return f"the file ends inside a record after {chunks} complete chunks"
            return f"chunk {chunks + 1} is corrupt ({_one_line(exc)})"
        except Exception as exc:  # a damaged file must never crash a check
            return f"{type(exc).__name__}: {_one_line(exc)}"
    return "the file ends before the footer"
