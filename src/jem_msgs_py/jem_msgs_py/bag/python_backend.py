"""The pure-Python MCAP backend of :class:`.writer.BagWriter` (the ``mcap`` package).

Why keep it: it writes what the compiled backend cannot (a publish time other than the
log time, which a recorder with ``time_source: receive`` stores; our own ``library``
string in the header) and needs no compiled wheel. It costs ~40 us per message.
"""

from __future__ import annotations

from typing import IO, Any

from mcap.writer import CompressionType, Writer


class PythonBackend:
    """MCAP through ``mcap.writer.Writer`` on an open binary file."""

    name = "python"
    channels_on_first_message = False  # channel ids in first-message order
    keeps_publish_time = True

    def __init__(
        self, file: IO[bytes], *, profile: str, library: str, chunk_size: int, compression: str
    ) -> None:
        self._file = file
        self._mcap = Writer(
            file,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE,
        )
        self._mcap.start(profile=profile, library=library)
        self._schema_ids: dict[str, int] = {}

    def add_channel(
        self, topic: str, schema_name: str, schema_data: bytes, metadata: dict[str, str]
    ) -> Any:
        """Register a channel (and its schema once); returns the handle :meth:`write` takes."""
        if schema_name not in self._schema_ids:
            self._schema_ids[schema_name] = self._mcap.register_schema(
                name=schema_name, encoding="ros2msg", data=schema_data
            )
        return self._mcap.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=self._schema_ids[schema_name],
            metadata=metadata,
        )

    def write(
        self, channel: Any, data: bytes, log_time: int, publish_time: int, sequence: int
    ) -> None:
        self._mcap.add_message(
            channel_id=channel,
            log_time=log_time,
            data=data,
            publish_time=publish_time,
            sequence=sequence,
        )

    def flush(self) -> None:
        """Close the open chunk and hand the file to the OS."""
        self._mcap.flush()

    def finish(self, metadata_name: str, metadata: dict[str, str], empty: set[str]) -> None:
        """Metadata record, summary and footer (``empty`` topics have their channels already);
        the file stays open (the caller fsyncs it)."""
        self._mcap.add_metadata(metadata_name, metadata)
        self._mcap.finish()
