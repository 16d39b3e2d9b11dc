"""rosbag2 bag metadata: QoS profile serialisation and ``metadata.yaml`` (version 9).

rosbag2 Jazzy writes metadata version 9. In that version the offered QoS
profiles of a topic are a YAML *list* of profiles whose policies are spelled
as strings (``keep_last``, ``reliable``, ``transient_local``, ``automatic``),
and every duration is a ``{sec, nsec}`` map. The MCAP channel metadata key
``offered_qos_profiles`` holds the same list dumped to a YAML string, and
``topic_type_hash`` holds the REP-2011 type hash. The MCAP file also carries a
metadata record named ``rosbag2`` whose ``serialized_metadata`` is the bag
metadata (the map under ``rosbag2_bagfile_information``) as YAML.

Layout of a bag folder: ``<name>/<name>_0.mcap`` and ``<name>/metadata.yaml``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml

METADATA_VERSION = 9
STORAGE_IDENTIFIER = "mcap"
ROS_DISTRO = "jazzy"
SERIALIZATION_FORMAT = "cdr"
METADATA_FILE = "metadata.yaml"
METADATA_RECORD = "rosbag2"

# rmw's RMW_DURATION_INFINITE {9223372036, 854775807}: 2**63 - 1 ns, what rmw
# reports for a publisher whose deadline/lifespan/lease is unset.
INFINITE_NS = 2**63 - 1
_NS_PER_S = 1_000_000_000

_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {
    0: "system_default",
    1: "reliable",
    2: "best_effort",
    3: "unknown",
    4: "best_available",
}
_DURABILITY = {
    0: "system_default",
    1: "transient_local",
    2: "volatile",
    3: "unknown",
    4: "best_available",
}
_LIVELINESS = {
    0: "system_default",
    1: "automatic",
    3: "manual_by_topic",
    4: "unknown",
    5: "best_available",
}


def _duration(ns: int, unspecified_as_infinite: bool) -> dict[str, int]:
    if ns == 0 and unspecified_as_infinite:
        ns = INFINITE_NS
    return {"sec": ns // _NS_PER_S, "nsec": ns % _NS_PER_S}


def qos_to_dict(profile: Any, unspecified_as_infinite: bool = True) -> dict[str, Any]:
    """One ``rclpy.qos.QoSProfile`` as a version-9 rosbag2 QoS map.

    ``unspecified_as_infinite``: an unset (zero) duration is written as
    infinite, which is what rmw reports for a live publisher, so a bag written
    offline carries the same profile as one recorded from the graph.
    """
    return {
        "history": _HISTORY.get(int(profile.history), "unknown"),
        "depth": int(profile.depth),
        "reliability": _RELIABILITY.get(int(profile.reliability), "unknown"),
        "durability": _DURABILITY.get(int(profile.durability), "unknown"),
        "deadline": _duration(profile.deadline.nanoseconds, unspecified_as_infinite),
        "lifespan": _duration(profile.lifespan.nanoseconds, unspecified_as_infinite),
        "liveliness": _LIVELINESS.get(int(profile.liveliness), "unknown"),
        "liveliness_lease_duration": _duration(
            profile.liveliness_lease_duration.nanoseconds, unspecified_as_infinite
        ),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def qos_list_to_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The channel metadata string ``offered_qos_profiles`` (a YAML list)."""
    if not profiles:
        return ""
    return yaml.safe_dump([dict(p) for p in profiles], sort_keys=False, default_flow_style=False)


def qos_list_from_yaml(text: str) -> list[dict[str, Any]]:
    """Parse ``offered_qos_profiles`` (version 9 strings or older integer enums)."""
    if not text or not text.strip():
        return []
    data = yaml.safe_load(text)
    if not isinstance(data, list):
        raise ValueError("offered_qos_profiles is not a YAML list")
    out = []
    for p in data:
        if not isinstance(p, dict):
            raise ValueError("offered_qos_profiles entry is not a map")
        q = dict(p)
        for key, names in (
            ("history", _HISTORY),
            ("reliability", _RELIABILITY),
            ("durability", _DURABILITY),
            ("liveliness", _LIVELINESS),
        ):
            if isinstance(q.get(key), int):  # metadata version <= 8
                q[key] = names.get(q[key], "unknown")
        out.append(q)
    return out


def qos_from_dict(profile: Mapping[str, Any]) -> Any:
    """An ``rclpy.qos.QoSProfile`` to publish with, from a recorded offer.

    Like rosbag2's playback, the compatibility-relevant policies
    (reliability, durability) and the history depth are taken from the
    recording; deadline, lifespan and liveliness stay at their defaults, which
    every subscriber accepts.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    history = (
        HistoryPolicy.KEEP_ALL if profile.get("history") == "keep_all" else HistoryPolicy.KEEP_LAST
    )
    depth = max(1, int(profile.get("depth", 10) or 10))
    reliability = (
        ReliabilityPolicy.BEST_EFFORT
        if profile.get("reliability") == "best_effort"
        else ReliabilityPolicy.RELIABLE
    )
    durability = (
        DurabilityPolicy.TRANSIENT_LOCAL
        if profile.get("durability") == "transient_local"
        else DurabilityPolicy.VOLATILE
    )
    return QoSProfile(history=history, depth=depth, reliability=reliability, durability=durability)


@dataclass
class TopicInfo:
    """One topic of a bag: rosbag2's ``TopicMetadata`` plus its message count."""

    name: str
    type: str  # pkg/msg/Type
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    serialization_format: str = SERIALIZATION_FORMAT
    message_count: int = 0


def bag_metadata(
    relative_file: str,
    topics: Iterable[TopicInfo],
    start_ns: int,
    end_ns: int,
) -> dict[str, Any]:
    """The map under ``rosbag2_bagfile_information`` (rosbag2 ``BagMetadata``, version 9).

    ``start_ns``/``end_ns`` are the first and last log times [ns]; the
    duration is their difference, as rosbag2 computes it from the statistics.
    Compression is ``""`` at bag level: MCAP compresses chunks inside storage.
    """
    topic_list = list(topics)
    total = sum(t.message_count for t in topic_list)
    if total == 0:
        start_ns = end_ns = 0
    duration = {"nanoseconds": int(end_ns - start_ns)}
    starting = {"nanoseconds_since_epoch": int(start_ns)}
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": duration,
        "starting_time": starting,
        "message_count": int(total),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": [dict(p) for p in t.offered_qos_profiles],
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": int(t.message_count),
            }
            for t in topic_list
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [relative_file],
        "files": [
            {
                "path": relative_file,
                "starting_time": dict(starting),
                "duration": dict(duration),
                "message_count": int(total),
            }
        ],
        "custom_data": {},
        "ros_distro": ROS_DISTRO,
    }


def dump_serialized_metadata(info: Mapping[str, Any]) -> str:
    """``serialized_metadata`` of the ``rosbag2`` MCAP metadata record."""
    return yaml.safe_dump(dict(info), sort_keys=False, default_flow_style=False)


def dump_metadata_yaml(info: Mapping[str, Any]) -> str:
    """Text of ``metadata.yaml``."""
    return yaml.safe_dump(
        {"rosbag2_bagfile_information": dict(info)}, sort_keys=False, default_flow_style=False
    )


def load_metadata_yaml(text: str) -> dict[str, Any]:
    """The map under ``rosbag2_bagfile_information``; ``ValueError`` when malformed."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:  # a damaged file: the callers handle ValueError
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ValueError(f"not valid YAML{where}") from None
    if not isinstance(data, dict) or not isinstance(data.get("rosbag2_bagfile_information"), dict):
        raise ValueError("no rosbag2_bagfile_information map")
    return data["rosbag2_bagfile_information"]
