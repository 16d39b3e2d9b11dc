"""Recover a bag whose recorder died: rebuild the summary and ``metadata.yaml``.

A recorder killed with SIGKILL leaves an MCAP file without summary or footer;
its closed chunks are intact (the writer closes a chunk at least every
``flush_period_s``). :func:`reindex` reads the file front to back
(:func:`.reader.scan`), keeps every schema, channel and message up to the
last complete, CRC-valid chunk, writes them into a new, finished MCAP file
(summary, statistics, ``rosbag2`` metadata record), replaces the damaged file
with it (the damaged file is kept beside it as ``<file>.damaged`` unless told
otherwise) and writes ``metadata.yaml``. A bag that is already complete only
gets its ``metadata.yaml`` rebuilt, as ``ros2 bag reindex`` does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Message
from mcap.writer import CompressionType, Writer

from jem_msgs_py.bag import metadata as md
from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.bag.reader import ScanResult, locate, scan
from jem_msgs_py.bag.writer import LIBRARY, PROFILE, write_metadata_file


@dataclass(frozen=True)
class ReindexResult:
    mcap_path: Path
    metadata_path: Path
    rewritten: bool  # the MCAP file was rebuilt (it had no valid summary)
    backup_path: Path | None
    scan: ScanResult


def reindex(path: str | Path, keep_damaged: bool = True) -> ReindexResult:
    """Rebuild ``path`` (bag folder or ``.mcap``); see the module docstring."""
    bag_dir, mcap_path = locate(path)
    folder = bag_dir if bag_dir is not None else mcap_path.parent
    messages: list[Message] = []
    result = scan(mcap_path, on_message=messages.append)
    if not result.channels:
        raise BagError(f"{mcap_path}: nothing readable to recover ({result.error})")
    rewritten = False
    backup = None
    if not result.complete or result.error is not None:
        tmp = mcap_path.with_name(mcap_path.name + ".reindex.tmp")
        try:
            _rewrite(tmp, result, messages)
            if keep_damaged:
                backup = mcap_path.with_name(mcap_path.name + ".damaged")
                os.replace(mcap_path, backup)
            os.replace(tmp, mcap_path)
        except OSError as exc:
            raise BagError(f"{mcap_path}: cannot rewrite: {exc.strerror}") from None
        rewritten = True
    meta_path = folder / md.METADATA_FILE
    try:
        write_metadata_file(meta_path, result.metadata())
    except OSError as exc:
        raise BagError(f"{meta_path}: cannot write: {exc.strerror}") from None
    return ReindexResult(mcap_path, meta_path, rewritten, backup, result)


def _rewrite(target: Path, result: ScanResult, messages: list[Message]) -> None:
    with open(target, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile=result.header_profile or PROFILE, library=LIBRARY)
        schema_ids: dict[int, int] = {}
        for sid, schema in sorted(result.schemas.items()):
            schema_ids[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
        channel_ids: dict[int, int] = {}
        for cid, channel in sorted(result.channels.items()):
            channel_ids[cid] = writer.register_channel(
                topic=channel.topic,
                message_encoding=channel.message_encoding,
                schema_id=schema_ids.get(channel.schema_id, 0),
                metadata=dict(channel.metadata),
            )
        for m in messages:
            if m.channel_id not in channel_ids:
                continue  # a message of a channel whose record was lost: cannot be typed
            writer.add_message(
                channel_id=channel_ids[m.channel_id],
                log_time=m.log_time,
                data=m.data,
                publish_time=m.publish_time,
                sequence=m.sequence,
            )
        info = result.metadata()
        info["relative_file_paths"] = [result.path.name]
        for f in info["files"]:
            f["path"] = result.path.name
        writer.add_metadata(
            md.METADATA_RECORD, {"serialized_metadata": md.dump_serialized_metadata(info)}
        )
        writer.finish()
        stream.flush()
        os.fsync(stream.fileno())
