"""Add channels to a finished MCAP file: append their records and rewrite the summary.

Why: the compiled writer (:mod:`.foxglove_backend`) writes a channel's record with its
first message, so a declared topic that never got a message (an offline run's
``/diagnostics`` when nothing diverged) would be missing from the file, while rosbag2
keeps every recorded topic, message or not. This appends the missing Schema and Channel
records at the end of the data section and writes a new summary (schemas, channels,
statistics, the chunk, attachment and metadata indexes as they were, summary offsets,
footer, with the data-section and summary CRCs). Chunks are not touched: the cost is a
CRC pass over the file and a few kilobytes written.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, DataEnd, Footer, McapRecord, Schema, SummaryOffset

MAGIC = b"\x89MCAP0\r\n"
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc
_DATA_END_SIZE = 1 + 8 + 4


@dataclass(frozen=True)
class NewChannel:
    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    metadata: dict[str, str]


def add_channels(path: Path, channels: Sequence[NewChannel]) -> None:
    """Append ``channels`` (and their schemas unless present by name) to the MCAP at ``path``.

    Raises:
        ValueError: ``path`` is not a finished MCAP file with a summary.
    """
    if not channels:
        return
    with open(path, "r+b") as f:
        summary = make_reader(f).get_summary()
        f.seek(-(_FOOTER.size + len(MAGIC)), 2)
        opcode, _, summary_start, _, _ = _FOOTER.unpack(f.read(_FOOTER.size))
        data_end = summary_start - _DATA_END_SIZE
        f.seek(data_end)
        if summary is None or opcode != Opcode.FOOTER or f.read(1) != bytes([Opcode.DATA_END]):
            raise ValueError(f"{path}: not a finished MCAP file with a summary")
        schemas = dict(summary.schemas)
        by_name = {s.name: s.id for s in schemas.values()}
        chans = dict(summary.channels)
        added = RecordBuilder()
        for ch in channels:
            if ch.schema_name not in by_name:
                sid = max(schemas, default=0) + 1
                schemas[sid] = Schema(
                    id=sid, name=ch.schema_name, encoding=ch.schema_encoding, data=ch.schema_data
                )
                by_name[ch.schema_name] = sid
                schemas[sid].write(added)
            cid = max(chans, default=-1) + 1
            chans[cid] = Channel(
                id=cid,
                schema_id=by_name[ch.schema_name],
                topic=ch.topic,
                message_encoding=ch.message_encoding,
                metadata=dict(ch.metadata),
            )
            chans[cid].write(added)
        tail = added.end()
        f.seek(0)
        data_crc = _crc_of(f, data_end)
        data_crc = zlib.crc32(tail, data_crc)
        f.seek(data_end)
        f.truncate()
        f.write(tail)
        end = RecordBuilder()
        DataEnd(data_section_crc=data_crc).write(end)
        f.write(end.end())
        start = f.tell()
        stats = replace(summary.statistics, schema_count=len(schemas), channel_count=len(chans))
        groups: list[tuple[Opcode, list[McapRecord]]] = [
            (Opcode.SCHEMA, list(schemas.values())),
            (Opcode.CHANNEL, list(chans.values())),
            (Opcode.STATISTICS, [stats]),
            (Opcode.CHUNK_INDEX, list(summary.chunk_indexes)),
            (Opcode.ATTACHMENT_INDEX, list(summary.attachment_indexes)),
            (Opcode.METADATA_INDEX, list(summary.metadata_indexes)),
        ]
        body = RecordBuilder()
        offsets = []
        for group_opcode, records in groups:
            if not records:
                continue
            group_start = body.count
            for record in records:
                record.write(body)
            offsets.append(
                SummaryOffset(
                    group_opcode=group_opcode,
                    group_start=start + group_start,
                    group_length=body.count - group_start,
                )
            )
        offset_start = start + body.count
        for offset in offsets:
            offset.write(body)
        data = body.end()
        crc = zlib.crc32(data)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, start, offset_start), crc)
        footer = RecordBuilder()
        Footer(summary_start=start, summary_offset_start=offset_start, summary_crc=crc).write(
            footer
        )
        f.write(data + footer.end() + MAGIC)


def _crc_of(f: IO[bytes], length: int, block: int = 1 << 20) -> int:
    crc = 0
    while length > 0:
        chunk = f.read(min(block, length))
        if not chunk:
            raise ValueError("file shorter than its data section")
        crc = zlib.crc32(chunk, crc)
        length -= len(chunk)
    return crc
