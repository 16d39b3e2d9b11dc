"""``jem_bag``: inspect and repair bags (``info``, ``reindex``), like ``ros2 bag``.

    jem_bag info BAG       topics, types, counts, rates, duration, start/end; every
                           chunk is read and CRC-checked (--no-check: summary only)
    jem_bag reindex BAG    rebuild summary and metadata.yaml of a damaged bag

BAG is a bag folder (``<name>/`` with ``<name>_0.mcap``) or an ``.mcap`` file.
Exit codes: 0 fine, 1 the bag is damaged or unreadable (one line on stderr;
``info`` still prints what is readable; a missing or unreadable ``metadata.yaml``
is damage too), 2 bad command line or a path that names no bag.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from datetime import datetime, timezone

from jem_msgs_py.bag import metadata as md
from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.bag.reader import BagReader, ScanResult, locate, metadata_problem, scan, verify
from jem_msgs_py.bag.reindex import reindex
from jem_msgs_py.cli_errors import ArgumentParser, cli_main, one_line, out

PROG = "jem_bag"


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"  # pragma: no cover


def _stamp(ns: int) -> str:
    """Wall-clock date for real stamps; plain seconds for sim time (a bag starting near 0)."""
    seconds = f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"
    if ns < 10 * 365 * 86400 * 1_000_000_000:  # before 1980: sim time, not a date
        return f"{seconds} s (sim time)"
    date = datetime.fromtimestamp(ns / 1e9, tz=timezone.utc)
    return f"{date:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} UTC ({seconds})"


def format_info(
    files: str,
    size: int,
    start_ns: int,
    end_ns: int,
    topics: dict[str, md.TopicInfo],
    library: str = "",
) -> str:
    """The ``info`` text (``ros2 bag info`` layout, plus rates and QoS summary)."""
    count = sum(t.message_count for t in topics.values())
    duration_ns = end_ns - start_ns if count else 0
    duration_s = duration_ns / 1e9
    lines = [
        f"Files:             {files}",
        f"Bag size:          {_size(size)}",
        f"Storage id:        {md.STORAGE_IDENTIFIER}",
        f"ROS Distro:        {md.ROS_DISTRO}",
        f"Duration:          {duration_ns // 1_000_000_000}.{duration_ns % 1_000_000_000:09d}s",
        f"Start:             {_stamp(start_ns)}",
        f"End:               {_stamp(end_ns)}",
        f"Messages:          {count}",
    ]
    if library:
        lines.append(f"Writer:            {library}")
    width = max((len(t) for t in topics), default=0)
    type_width = max((len(t.type) for t in topics.values()), default=0)
    for i, (name, t) in enumerate(sorted(topics.items())):
        # Mean rate over the bag: (n - 1) intervals across the bag's duration.
        rate = (t.message_count - 1) / duration_s if duration_s > 0 and t.message_count > 1 else 0.0
        qos = t.offered_qos_profiles[0] if t.offered_qos_profiles else {}
        qos_text = f"{qos.get('reliability', '?')}/{qos.get('durability', '?')}" if qos else "none"
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(
            f"{head}Topic: {name:<{width}} | Type: {t.type:<{type_width}} | "
            f"Count: {t.message_count:>7} | Rate: {rate:8.1f} Hz | "
            f"Serialization Format: {t.serialization_format} | QoS: {qos_text}"
        )
    if not topics:
        lines.append("Topic information:")
    return "\n".join(lines)


def _info_from_scan(result: ScanResult) -> str:
    return format_info(
        result.path.name,
        result.file_bytes,
        result.start_ns,
        result.end_ns,
        result.topics(),
        result.header_library,
    )


def _metadata_note(bag: str) -> str | None:
    """One line when the folder's ``metadata.yaml`` is missing or unreadable."""
    try:
        bag_dir, _ = locate(bag)
    except BagError:
        return None
    problem = metadata_problem(bag_dir)
    if problem is None:
        return None
    return f"{PROG}: {problem}; 'jem_bag reindex' rebuilds it from the MCAP"


def cmd_info(bag: str, check: bool = True) -> int:
    """Print the bag's summary; with ``check``, also read every chunk (CRC, decompression).

    Output goes through :func:`out`, so ``| head`` closing the pipe still ends
    with the bag's real exit code (1 for a damaged bag), never a false 0.
    """
    locate(bag)  # a path that names no bag: BagPathError, exit 2
    summary_text = None
    try:
        with BagReader(bag) as reader:
            size = reader.mcap_path.stat().st_size
            summary_text = format_info(
                reader.mcap_path.name,
                size,
                reader.start_ns,
                reader.end_ns,
                reader.topics(),
                reader.header.library,
            )
    except BagError:
        pass  # no usable summary: the scan below reports what is readable
    note = _metadata_note(bag)
    if summary_text is not None and (not check or verify(bag) is None):
        out(summary_text)
        if note is not None:
            print(note, file=sys.stderr)
            return 1
        return 0
    result = scan(bag)  # BagError: not an MCAP file at all
    out(_info_from_scan(result))
    out(f"Status:            DAMAGED, {result.chunks} complete chunks readable")
    advice = (
        "'jem_bag reindex' rebuilds summary and metadata.yaml"
        if result.channels
        else "nothing recoverable (no complete schema or channel record)"
    )
    print(
        f"{PROG}: {result.path}: damaged bag ({result.error}); {result.message_count} messages "
        f"readable, {advice}",
        file=sys.stderr,
    )
    return 1


def cmd_reindex(bag: str, keep_damaged: bool) -> int:
    out_ = reindex(bag, keep_damaged=keep_damaged)
    s = out_.scan
    if out_.rewritten:
        kept = f"; damaged file kept as {out_.backup_path.name}" if out_.backup_path else ""
        out(
            f"recovered {s.message_count} messages on {len(s.channels)} topics from "
            f"{s.chunks} complete chunks ({s.error}){kept}"
        )
    else:
        out(f"bag is complete ({s.message_count} messages); metadata.yaml rebuilt")
    out(
        f"wrote {out_.mcap_path if out_.rewritten else ''}{' and ' if out_.rewritten else ''}"
        f"{out_.metadata_path}"
    )
    return 0


def _run(args: argparse.Namespace) -> int:
    try:
        if args.command == "info":
            return cmd_info(args.bag, check=not args.no_check)
        return cmd_reindex(args.bag, keep_damaged=not args.no_backup)
    except BagError as exc:  # 2: no bag at that path; 1: a damaged or unreadable bag
        print(f"{PROG}: {one_line(exc)}", file=sys.stderr)
        return exc.exit_code


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog=PROG,
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="exit codes: 0 fine, 1 damaged or unreadable bag, "
        "2 bad command line or no bag there",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p_info = sub.add_parser("info", help="topics, types, counts, rates, duration")
    p_info.add_argument("bag", metavar="BAG", help="bag folder or .mcap file")
    p_info.add_argument(
        "--no-check",
        action="store_true",
        help="print the summary only; do not read every chunk to verify it",
    )
    p_re = sub.add_parser("reindex", help="rebuild summary and metadata.yaml from what is readable")
    p_re.add_argument("bag", metavar="BAG", help="bag folder or .mcap file")
    p_re.add_argument(
        "--no-backup", action="store_true", help="do not keep the damaged file as *.damaged"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    return cli_main(PROG, lambda: _run(args))


if __name__ == "__main__":
    sys.exit(main())
