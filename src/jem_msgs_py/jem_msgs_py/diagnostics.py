"""``/diagnostics`` helpers: a status with counters, as diagnostic_msgs carries it.

Each node publishes one ``diagnostic_msgs/DiagnosticArray`` at a low rate
(about 1 Hz) holding one ``DiagnosticStatus`` named ``<node>: <what>``, with
the node's counters as key/value pairs (values are strings on the wire;
counters are decimal integers). Tools read them back with :func:`status_values`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

# Levels as ints (rclpy gives DiagnosticStatus.OK etc. as one-byte ``bytes``).
OK = 0
WARN = 1
ERROR = 2
STALE = 3

LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.9g}"
    return str(value)


def diagnostic_status(
    name: str,
    level: int,
    message: str,
    values: Mapping[str, Any],
    hardware_id: str = "",
) -> DiagnosticStatus:
    """One ``DiagnosticStatus``; ``values`` become ``KeyValue`` pairs in the given order."""
    if isinstance(level, (bytes, bytearray)):
        level = level[0]
    if level not in LEVEL_NAMES:
        raise ValueError(f"diagnostic level {level!r} is not OK, WARN, ERROR or STALE")
    status = DiagnosticStatus()
    status.level = bytes([level])
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=_text(v)) for k, v in values.items()]
    return status


def diagnostic_array(stamp: Any, statuses: Iterable[DiagnosticStatus]) -> DiagnosticArray:
    """``DiagnosticArray`` stamped ``stamp`` (``builtin_interfaces/Time``)."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg


def level_of(status: DiagnosticStatus) -> int:
    """The level as an int (the field is a one-byte ``bytes`` in rclpy)."""
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def status_values(msg: DiagnosticArray, name: str) -> dict[str, str] | None:
    """Key/value pairs of the status called ``name`` in ``msg`` (None if absent)."""
    for status in msg.status:
        if status.name == name:
            return {kv.key: kv.value for kv in status.values}
    return None


class Counters:
    """Named event counters of a node, in a fixed order for the diagnostics."""

    def __init__(self, names: Iterable[str]) -> None:
        self._counts: dict[str, int] = dict.fromkeys(names, 0)

    def add(self, name: str, n: int = 1) -> None:
        if name not in self._counts:
            raise KeyError(f"unknown counter {name!r}")
        self._counts[name] += n

    def __getitem__(self, name: str) -> int:
        return self._counts[name]

    def as_dict(self) -> dict[str, int]:
        return dict(self._counts)
