"""The compiled MCAP backend of :class:`.writer.BagWriter`: foxglove-sdk's Rust writer.

Why: the pure-Python writer costs ~40 us per message, the offline runner writes ~10 per
1 ms step; this one ~1 us (the payload is handed to Rust, which builds, compresses and
indexes the chunks). It writes the same layout: header profile ``ros2``, ``ros2msg``
schemas, ``cdr`` channels with their metadata, zstd chunks with message indexes, a
summary with statistics and chunk indexes, the ``rosbag2`` metadata record.

What it cannot do, and what is done about it:

- a channel's record is written with its first message: channels that never got one
  are appended when the bag is closed (:mod:`.summary_patch`);
- the publish time is always the log time (the SDK takes one time), so a writer asked
  for another publish time uses :mod:`.python_backend` instead (see ``BagWriter``);
- the header's ``library`` names the SDK (``foxglove-sdk-python/<v> mcap-rust/<v>``);
- the sequence number is the SDK's per-channel count from 1, as ours.

Each backend has its own ``foxglove.Context``: channels of two bags never mix.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from jem_msgs_py.bag.summary_patch import NewChannel, add_channels


def available() -> bool:
    """Whether foxglove-sdk is installed (it is a requirement; a bare ROS install may lack it)."""
    try:
        import foxglove.mcap  # noqa: F401
    except ImportError:
        return False
    return True


class FoxgloveBackend:
    """MCAP through ``foxglove.open_mcap`` at ``path`` (overwritten)."""

    name = "foxglove"
    channels_on_first_message = True  # channel ids in first-message order
    keeps_publish_time = False
    # A channel handle is a callable (data, log_time) and the SDK numbers the messages of a
    # channel itself (from 1, as ours): BagWriter.write_batch calls the handles directly.
    direct_log = True

    def __init__(self, path: Path, *, profile: str, chunk_size: int, compression: str) -> None:
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self._foxglove = foxglove
        self._path = Path(path)
        self._context = foxglove.Context()
        options = MCAPWriteOptions(
            compression=MCAPCompression.Zstd if compression == "zstd" else None,
            profile=profile,
            chunk_size=chunk_size,
            # One thread: the caller's. The machine's other cores are the plant's and the
            # controller's in a ROS run; zstd of a 1 MiB chunk takes ~2 ms on one core.
            compression_threads=0,
        )
        self._writer = foxglove.open_mcap(
            self._path, allow_overwrite=True, context=self._context, writer_options=options
        )
        self._channels: list[tuple[Any, NewChannel]] = []

    def add_channel(
        self, topic: str, schema_name: str, schema_data: bytes, metadata: dict[str, str]
    ) -> Any:
        """A channel; the handle is its ``log`` (bytes, log_time) bound method."""
        fg = self._foxglove
        channel = fg.Channel(
            topic,
            schema=fg.Schema(name=schema_name, encoding="ros2msg", data=schema_data),
            message_encoding="cdr",
            context=self._context,
            metadata=dict(metadata),
        )
        self._channels.append(
            (channel, NewChannel(topic, schema_name, "ros2msg", schema_data, "cdr", metadata))
        )
        return channel.base.log  # the SDK's own Channel.log only adds type checks

    def write(
        self, channel: Any, data: bytes, log_time: int, publish_time: int, sequence: int
    ) -> None:
        channel(data, log_time)

    def flush(self) -> None:
        """Close the open chunk and hand the file to the OS."""
        self._writer.flush()

    def finish(self, metadata_name: str, metadata: dict[str, str], empty: set[str]) -> None:
        """Metadata record, summary and footer, then the channels of ``empty`` topics."""
        self._writer.write_metadata(metadata_name, metadata)
        self._writer.close()
        for channel, _ in self._channels:
            channel.close()
        add_channels(self._path, [new for _, new in self._channels if new.topic in empty])
