"""Writes rosbag2-layout MCAP bags (``<name>/<name>_0.mcap`` + ``metadata.yaml``).

What rosbag2 (Jazzy, storage ``mcap``) and Foxglove need, and this writer does:

- header profile ``ros2``;
- one schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg``,
  data = the complete definition with dependencies (:mod:`.schemas`);
- one channel per topic, message encoding ``cdr``, metadata
  ``offered_qos_profiles`` (version-9 YAML list) and ``topic_type_hash``;
- zstd-compressed chunks with message indexes, a summary with a statistics
  record and chunk indexes, and a metadata record ``rosbag2`` holding the bag
  metadata;
- ``metadata.yaml`` beside the file.

Crash safety: the open chunk is closed and the file flushed to the OS at
least every ``flush_period_s`` (wall clock) and whenever it reaches
``chunk_size``. A process killed at any moment leaves every closed chunk
readable; :mod:`.reindex` restores the summary and ``metadata.yaml``.

Payloads are written as given: CDR bytes received from rmw stay untouched.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from jem_msgs_py.bag import metadata as md
from jem_msgs_py.bag import schemas
from jem_msgs_py.bag.errors import BagError

_SERIALIZE: Any = None


def _serializer() -> Any:
    """``rclpy.serialization.serialize_message``, imported once on first use (the raw-bytes
    API of this module works without rclpy; a per-message import costs ~2 us)."""
    global _SERIALIZE
    if _SERIALIZE is None:
        from rclpy.serialization import serialize_message

        _SERIALIZE = serialize_message
    return _SERIALIZE


PROFILE = "ros2"
LIBRARY = "jem_msgs_py.bag 0.1.0 (rosbag2-compatible, mcap python)"
DEFAULT_CHUNK_SIZE = 1024 * 1024  # [bytes] uncompressed, as rosbag2's default
DEFAULT_FLUSH_PERIOD_S = 0.25  # [s] wall clock: at most this much is lost on SIGKILL


def mcap_file_name(name: str) -> str:
    """File name rosbag2 gives the first (only) storage file of bag ``name``."""
    return f"{name}_0.mcap"


def resolve_bag_dir(path: Path, name: str) -> Path:
    """Bag folder of ``name`` under ``path``; ``path`` itself when it already ends in ``name``."""
    path = Path(path)
    return path if path.name == name else path / name


def _offers(qos_profile: Any) -> list[dict[str, Any]]:
    """Normalise a QoSProfile, a list of them, or a list of version-9 maps."""
    if qos_profile is None:
        return []
    items = qos_profile if isinstance(qos_profile, Sequence) else [qos_profile]
    return [dict(q) if isinstance(q, dict) else md.qos_to_dict(q) for q in items]


class BagWriter:
    """Writes one bag; use as a context manager or call :meth:`close`.

    ``BagWriter(path, name)`` writes ``path/name/name_0.mcap`` and
    ``path/name/metadata.yaml`` (``path`` may also be the bag folder itself).
    The folder must not hold a bag yet unless ``overwrite`` is true.
    Log times are integer nanoseconds (sim time in lockstep runs).
    Not thread-safe: one thread writes (the recorder queues to a writer thread).
    """

    def __init__(
        self,
        path: Path,
        name: str,
        *,
        overwrite: bool = False,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_period_s: float = DEFAULT_FLUSH_PERIOD_S,
        compression: str = "zstd",
    ) -> None:
        if not name or "/" in name or name in (".", ".."):
            raise BagError(f"bag name {name!r} is not a plain folder name")
        if compression not in ("zstd", "none"):
            raise BagError(f"compression {compression!r} is not 'zstd' or 'none'")
        self.name = name
        self.bag_dir = resolve_bag_dir(Path(path), name)
        self.mcap_path = self.bag_dir / mcap_file_name(name)
        self.metadata_path = self.bag_dir / md.METADATA_FILE
        existing = [self.mcap_path, self.metadata_path]
        if not overwrite and any(p.exists() for p in existing):
            raise BagError(f"{self.bag_dir}: a bag exists already (choose another name)")
        try:
            self.bag_dir.mkdir(parents=True, exist_ok=True)
            if overwrite and self.metadata_path.exists():
                self.metadata_path.unlink()
            self._file = open(self.mcap_path, "wb")  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise BagError(f"{self.bag_dir}: cannot create the bag: {exc.strerror}") from None
        self._mcap = Writer(
            self._file,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE,
        )
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._flush_period_s = float(flush_period_s)
        self._last_flush = time.monotonic()
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, md.TopicInfo] = {}
        self._sequence: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._closed = False

    # -- topics -------------------------------------------------------------------------------

    def add_topic(
        self,
        topic: str,
        msg_type_str: str,
        qos_profile: Any = None,
        *,
        type_hash: str | None = None,
    ) -> None:
        """Declare ``topic`` of type ``msg_type_str`` (``pkg/msg/Type``).

        ``qos_profile``: the publishers' offered profile(s): an
        ``rclpy.qos.QoSProfile``, a list of them (one per publisher, as
        ``ros2 bag record`` stores), or version-9 maps. ``type_hash``: the
        ``RIHS01_...`` hash rmw reported; by default the installed type
        description's hash. Declaring the same topic again with the same type
        is a no-op.
        """
        msg_type = schemas.normalize_type(msg_type_str)
        if topic in self._topics:
            if self._topics[topic].type != msg_type:
                raise BagError(
                    f"topic {topic} declared as {self._topics[topic].type}, not {msg_type}"
                )
            return
        try:
            definition = schemas.full_definition(msg_type)
            type_hash = type_hash or schemas.type_hash(msg_type)
        except schemas.SchemaError as exc:
            raise BagError(f"topic {topic}: {exc}") from None
        if msg_type not in self._schema_ids:
            self._schema_ids[msg_type] = self._mcap.register_schema(
                name=msg_type, encoding=schemas.SCHEMA_ENCODING, data=definition.encode()
            )
        offers = _offers(qos_profile)
        self._channels[topic] = self._mcap.register_channel(
            topic=topic,
            message_encoding=md.SERIALIZATION_FORMAT,
            schema_id=self._schema_ids[msg_type],
            metadata={
                "offered_qos_profiles": md.qos_list_to_yaml(offers),
                "topic_type_hash": type_hash,
            },
        )
        self._topics[topic] = md.TopicInfo(
            name=topic, type=msg_type, offered_qos_profiles=offers, type_description_hash=type_hash
        )
        self._sequence[topic] = 0

    def has_topic(self, topic: str) -> bool:
        return topic in self._topics

    # -- messages -----------------------------------------------------------------------------

    def write(
        self,
        topic: str,
        cdr_bytes: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialised message; ``publish_time_ns`` defaults to ``log_time_ns``."""
        if self._closed:
            raise BagError(f"{self.mcap_path}: write after close")
        channel = self._channels.get(topic)
        if channel is None:
            raise BagError(f"topic {topic} was not declared with add_topic()")
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise BagError(f"topic {topic}: negative log time {log_time_ns} ns")
        self._sequence[topic] += 1
        try:
            self._mcap.add_message(
                channel_id=channel,
                log_time=log_time_ns,
                data=bytes(cdr_bytes),
                publish_time=log_time_ns if publish_time_ns is None else int(publish_time_ns),
                sequence=self._sequence[topic] & 0xFFFFFFFF,
            )
        except OSError as exc:
            raise BagError(f"{self.mcap_path}: write failed: {exc.strerror}") from None
        self._topics[topic].message_count += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if self._end_ns is None or log_time_ns > self._end_ns:
            self._end_ns = log_time_ns
        if time.monotonic() - self._last_flush >= self._flush_period_s:
            self.flush()

    def write_message(self, topic: str, msg: Any, log_time_ns: int) -> None:
        """Serialise ``msg`` with ``rclpy.serialization`` and append it."""
        self.write(topic, _serializer()(msg), log_time_ns)

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS (survives a process kill)."""
        try:
            self._mcap.flush()
        except OSError as exc:
            raise BagError(f"{self.mcap_path}: flush failed: {exc.strerror}") from None
        self._last_flush = time.monotonic()

    # -- summary ------------------------------------------------------------------------------

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self._topics.values())

    def topics(self) -> dict[str, md.TopicInfo]:
        return dict(self._topics)

    def metadata(self) -> dict[str, Any]:
        """The bag metadata as it stands (the map under ``rosbag2_bagfile_information``)."""
        return md.bag_metadata(
            self.mcap_path.name,
            self._topics.values(),
            self._start_ns or 0,
            self._end_ns or 0,
        )

    def close(self) -> None:
        """Finish the file (metadata record, summary, footer), fsync it, write ``metadata.yaml``."""
        if self._closed:
            return
        self._closed = True
        info = self.metadata()
        try:
            self._mcap.add_metadata(
                md.METADATA_RECORD, {"serialized_metadata": md.dump_serialized_metadata(info)}
            )
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            write_metadata_file(self.metadata_path, info)
        except OSError as exc:
            raise BagError(f"{self.mcap_path}: closing failed: {exc.strerror}") from None

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_metadata_file(path: Path, info: dict[str, Any]) -> None:
    """Write ``metadata.yaml`` atomically (a crash never leaves half a file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(md.dump_metadata_yaml(info), encoding="utf-8")
    os.replace(tmp, path)
