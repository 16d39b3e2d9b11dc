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

Backends (``backend``): ``"foxglove"``, foxglove-sdk's compiled writer (~1 us per
message, :mod:`.foxglove_backend`), or ``"python"``, the ``mcap`` package (~40 us,
:mod:`.python_backend`), which alone stores a publish time other than the log time and
our own ``library`` in the header. ``"auto"`` (the default) takes foxglove when it is
installed. Both write the layout above; a file written by either reads the same.
"""

from __future__ import annotations

import os
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from jem_msgs_py.bag import foxglove_backend, schemas
from jem_msgs_py.bag import metadata as md
from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.bag.python_backend import PythonBackend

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
LIBRARY = "jem_msgs_py.bag 0.1.0 (rosbag2-compatible, mcap python)"  # python backend only
DEFAULT_CHUNK_SIZE = 1024 * 1024  # [bytes] uncompressed, as rosbag2's default
DEFAULT_FLUSH_PERIOD_S = 0.25  # [s] wall clock: at most this much is lost on SIGKILL
BACKENDS = ("auto", "foxglove", "python")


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
        backend: str = "auto",
    ) -> None:
        if not name or "/" in name or name in (".", ".."):
            raise BagError(f"bag name {name!r} is not a plain folder name")
        if compression not in ("zstd", "none"):
            raise BagError(f"compression {compression!r} is not 'zstd' or 'none'")
        if backend not in BACKENDS:
            raise BagError(f"backend {backend!r} is not one of {', '.join(BACKENDS)}")
        if backend == "auto":
            backend = "foxglove" if foxglove_backend.available() else "python"
        self.name = name
        self.bag_dir = resolve_bag_dir(Path(path), name)
        self.mcap_path = self.bag_dir / mcap_file_name(name)
        self.metadata_path = self.bag_dir / md.METADATA_FILE
        existing = [self.mcap_path, self.metadata_path]
        if not overwrite and any(p.exists() for p in existing):
            raise BagError(f"{self.bag_dir}: a bag exists already (choose another name)")
        self._file: Any = None
        try:
            self.bag_dir.mkdir(parents=True, exist_ok=True)
            if overwrite and self.metadata_path.exists():
                self.metadata_path.unlink()
            if backend == "foxglove":
                self._backend: Any = foxglove_backend.FoxgloveBackend(
                    self.mcap_path, profile=PROFILE, chunk_size=chunk_size, compression=compression
                )
            else:
                self._file = open(self.mcap_path, "wb")  # noqa: SIM115 (closed in close())
                self._backend = PythonBackend(
                    self._file,
                    profile=PROFILE,
                    library=LIBRARY,
                    chunk_size=chunk_size,
                    compression=compression,
                )
        except OSError as exc:
            raise BagError(f"{self.bag_dir}: cannot create the bag: {_reason(exc)}") from None
        except RuntimeError as exc:  # the SDK's own errors (foxglove.FoxgloveError)
            raise BagError(f"{self.bag_dir}: cannot create the bag: {exc}") from None
        self.backend: str = self._backend.name
        self._flush_period_s = float(flush_period_s)
        self._last_flush = time.monotonic()
        self._channels: dict[str, Any] = {}
        self._topics: dict[str, md.TopicInfo] = {}
        self._sequence: dict[str, int] = {}
        self._first_written: list[str] = []  # topics in the order of their first message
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
        offers = _offers(qos_profile)
        self._channels[topic] = self._backend.add_channel(
            topic,
            msg_type,
            definition.encode(),
            {"offered_qos_profiles": md.qos_list_to_yaml(offers), "topic_type_hash": type_hash},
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
        """Append one serialised message; ``publish_time_ns`` defaults to ``log_time_ns``.

        A publish time other than the log time needs ``backend="python"``.
        """
        if self._closed:
            raise BagError(f"{self.mcap_path}: write after close")
        channel = self._channels.get(topic)
        if channel is None:
            raise BagError(f"topic {topic} was not declared with add_topic()")
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise BagError(f"topic {topic}: negative log time {log_time_ns} ns")
        publish_ns = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        if publish_ns != log_time_ns and not self._backend.keeps_publish_time:
            raise BagError(
                f"topic {topic}: the {self.backend} backend writes publish time = log time; "
                "open the bag with backend='python'"
            )
        self._sequence[topic] += 1
        try:
            self._backend.write(
                channel,
                bytes(cdr_bytes),
                log_time_ns,
                publish_ns,
                self._sequence[topic] & 0xFFFFFFFF,
            )
        except OSError as exc:
            raise BagError(f"{self.mcap_path}: write failed: {_reason(exc)}") from None
        self._count(topic, 1)
        self._span(log_time_ns, log_time_ns)
        self._flush_if_due()

    def write_many(self, items: Iterable[tuple[str, bytes]], log_time_ns: int) -> None:
        """Append several serialised messages at one log time (a step's), in order.

        :meth:`write` with its checks done once per call: the offline runner's hot path
        (~1.5 us per message with the foxglove backend, against ~3 through :meth:`write`).
        """
        if self._closed:
            raise BagError(f"{self.mcap_path}: write after close")
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise BagError(f"negative log time {log_time_ns} ns")
        send, count = self._backend.write, self._count
        channels, sequence = self._channels, self._sequence
        wrote = False
        try:
            for topic, data in items:
                channel = channels.get(topic)
                if channel is None:
                    raise BagError(f"topic {topic} was not declared with add_topic()")
                seq = sequence[topic] = sequence[topic] + 1
                send(channel, data, log_time_ns, log_time_ns, seq & 0xFFFFFFFF)
                count(topic, 1)
                wrote = True
        except OSError as exc:
            raise BagError(f"{self.mcap_path}: write failed: {_reason(exc)}") from None
        finally:
            if wrote:
                self._span(log_time_ns, log_time_ns)
        self._flush_if_due()

    def write_batch(
        self, topics: Sequence[str], data: Sequence[bytes], log_times_ns: Sequence[int]
    ) -> None:
        """Append message i (``data[i]`` on ``topics[i]`` at ``log_times_ns[i]``), in order.

        What :meth:`write_many` per step gives, with the bookkeeping done once for the batch
        (the offline runner's chunks of closed-loop steps: ~1000 steps, ~10 messages each).
        """
        if self._closed:
            raise BagError(f"{self.mcap_path}: write after close")
        if not (len(topics) == len(data) == len(log_times_ns)):
            raise BagError("write_batch: topics, data and log times differ in length")
        if not topics:
            return
        undeclared = [t for t in dict.fromkeys(topics) if t not in self._channels]
        if undeclared:
            raise BagError(f"topic {undeclared[0]} was not declared with add_topic()")
        times = [int(t) for t in log_times_ns]
        if min(times) < 0:
            raise BagError(f"negative log time {min(times)} ns")
        channels = list(map(self._channels.__getitem__, topics))
        sequence = self._sequence
        direct = getattr(self._backend, "direct_log", False)  # it numbers the messages itself
        written = 0
        try:
            if direct:
                # written: the messages before the one being sent (all, after the loop)
                for written, (log, payload, log_ns) in enumerate(  # noqa: B007
                    zip(channels, data, times, strict=True)
                ):
                    log(payload, log_ns)
                written = len(topics)
            else:
                send = self._backend.write
                for topic, channel, payload, log_ns in zip(
                    topics, channels, data, times, strict=True
                ):
                    seq = sequence[topic] = sequence[topic] + 1
                    send(channel, payload, log_ns, log_ns, seq & 0xFFFFFFFF)
                    written += 1
        except OSError as exc:
            raise BagError(f"{self.mcap_path}: write failed: {_reason(exc)}") from None
        finally:
            if written:
                done = topics if written == len(topics) else topics[:written]
                for topic, n in Counter(done).items():  # in the order of first appearance
                    if direct:
                        sequence[topic] += n
                    self._count(topic, n)
                self._span(min(times[:written]), max(times[:written]))
        self._flush_if_due()

    # Bookkeeping shared by the three write paths.
    def _count(self, topic: str, n: int) -> None:
        """``n`` more messages written on ``topic`` (the first one fixes its channel order)."""
        info = self._topics[topic]
        if info.message_count == 0:
            self._first_written.append(topic)
        info.message_count += n

    def _span(self, lo_ns: int, hi_ns: int) -> None:
        """Widen the bag's start and end log times to [lo_ns, hi_ns]."""
        if self._start_ns is None or lo_ns < self._start_ns:
            self._start_ns = lo_ns
        if self._end_ns is None or hi_ns > self._end_ns:
            self._end_ns = hi_ns

    def _flush_if_due(self) -> None:
        if time.monotonic() - self._last_flush >= self._flush_period_s:
            self.flush()

    def write_message(self, topic: str, msg: Any, log_time_ns: int) -> None:
        """Serialise ``msg`` with ``rclpy.serialization`` and append it."""
        self.write(topic, _serializer()(msg), log_time_ns)

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS (survives a process kill)."""
        try:
            self._backend.flush()
        except (OSError, RuntimeError) as exc:
            raise BagError(f"{self.mcap_path}: flush failed: {_reason(exc)}") from None
        self._last_flush = time.monotonic()

    # -- summary ------------------------------------------------------------------------------

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self._topics.values())

    def topics(self) -> dict[str, md.TopicInfo]:
        """Topic -> info, in the order of the file's channel ids (what a reader lists)."""
        if not self._backend.channels_on_first_message:
            return dict(self._topics)
        order = self._first_written + [t for t in self._topics if not self._topics[t].message_count]
        return {t: self._topics[t] for t in order}

    def metadata(self) -> dict[str, Any]:
        """The bag metadata as it stands (the map under ``rosbag2_bagfile_information``)."""
        return md.bag_metadata(
            self.mcap_path.name,
            self.topics().values(),
            self._start_ns or 0,
            self._end_ns or 0,
        )

    def close(self) -> None:
        """Finish the file (metadata record, summary, footer), fsync it, write ``metadata.yaml``."""
        if self._closed:
            return
        self._closed = True
        info = self.metadata()
        empty = {name for name, topic in self._topics.items() if topic.message_count == 0}
        try:
            self._backend.finish(
                md.METADATA_RECORD,
                {"serialized_metadata": md.dump_serialized_metadata(info)},
                empty,
            )
            if self._file is not None:
                self._file.flush()
                os.fsync(self._file.fileno())
                self._file.close()
            else:
                _fsync_path(self.mcap_path)
            write_metadata_file(self.metadata_path, info)
        except (OSError, RuntimeError, ValueError) as exc:
            raise BagError(f"{self.mcap_path}: closing failed: {_reason(exc)}") from None

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _reason(exc: BaseException) -> str:
    return getattr(exc, "strerror", None) or str(exc) or type(exc).__name__


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_metadata_file(path: Path, info: dict[str, Any]) -> None:
    """Write ``metadata.yaml`` atomically (a crash never leaves half a file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(md.dump_metadata_yaml(info), encoding="utf-8")
    os.replace(tmp, path)
