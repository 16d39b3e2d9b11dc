"""``summary.json`` of a run, computed from its bag (shared by the ROS and offline runs).

Everything but the wall time comes from the recorded messages, by header stamp
(sim time), never by log time: a ROS run logs at receive time, an offline run at
sim time, and both must give the same summary.

Fields (units in the names or below):

- ``scenario``, ``law``: scenario name and the controller's law (rmc, vsc, mcc);
- ``completed``: the run reached ``end_time_s`` with no divergence and no failed node;
- ``diverged_at`` [s] or null, ``reason``: sim time and reason of a detected
  divergence (reason from the controller's ERROR on ``/diagnostics``), or why
  the run did not complete; ``""`` when it completed;
- ``path_length_m``, ``path_progress``: commanded path length and the fraction
  s(t) in [0, 1] of the time scaling reached at the last step the controller
  answered without divergence;
- ``max_ee_pos_error_m``, ``max_ee_ori_error_rad``: |p_d - p| and |log(R_d R^T)| as
  the controller published them in ``status``, over the steps before a divergence;
- ``max_deflection_rad``: per joint 1-3, max |output - motor| position, from
  ``joint_states`` and ``motor_states`` of the same stamp;
- ``switch_intervals``: ``[[t_in, t_out], ...]`` [s] spent in mcc (``t_out``
  null if the run ended in mcc), from ``status``;
- ``steps``: states the controller answered (``status`` messages recorded);
- ``sim_time_s``, ``end_time_s``: last recorded state and the planned end;
- ``wall_s``, ``realtime_factor``: wall time of the run and ``sim_time_s / wall_s``;
- ``shutdown``: one line per node that failed when it was stopped after the run
  ended (its exit code, the signal that stopped it, its last log line); empty
  when every node stopped cleanly. It does not change ``completed``.
"""

from __future__ import annotations

import json
import math
import os
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from jem_msgs_py import status as st
from jem_msgs_py import topics
from jem_msgs_py.convert import stamp_to_ns

SUMMARY_FILE = "summary.json"
CONTROLLER_DIAG_NAME = topics.CONTROLLER_NODE  # DiagnosticStatus.name of the controller

T_JOINT_STATES = topics.resolve(topics.JOINT_STATES)
T_MOTOR_STATES = topics.resolve(topics.MOTOR_STATES)
T_STATUS = topics.resolve(topics.STATUS)
T_DIAGNOSTICS = topics.DIAGNOSTICS
# Decoding dominates the cost of a summary: only what it needs (status has the errors).
SUMMARY_TOPICS = (T_JOINT_STATES, T_MOTOR_STATES, T_STATUS, T_DIAGNOSTICS)


def switch_intervals(times_s: np.ndarray, modes: np.ndarray) -> list[list[float | None]]:
    """Intervals [t_in, t_out] during which ``modes`` is mcc (t_out None if still in mcc)."""
    out: list[list[float | None]] = []
    in_mcc = False
    for t, m in zip(times_s, modes, strict=True):
        now = int(m) == int(st.Mode.MCC)
        if now and not in_mcc:
            out.append([float(t), None])
        elif in_mcc and not now:
            out[-1][1] = float(t)
        in_mcc = now
    return out


@dataclass
class Samples:
    """What a summary needs from a bag, keyed by header stamp [ns]."""

    out_pos: dict[int, np.ndarray] = field(default_factory=dict)  # j1-j3 output side [rad]
    motor_pos: dict[int, np.ndarray] = field(default_factory=dict)  # j1-j3 motor side [rad]
    status_rows: list[np.ndarray] = field(default_factory=list)  # (st.SIZE,) each
    reasons: list[str] = field(default_factory=list)  # the controller's ERROR messages

    def add_message(self, topic: str, data: bytes) -> None:
        """One CDR message of a :data:`SUMMARY_TOPICS` topic (from a bag or a live sink)."""
        if topic == T_JOINT_STATES:
            stamp, pos = joint_state_head(data)
            self.out_pos[stamp] = pos
        elif topic == T_MOTOR_STATES:
            stamp, pos = joint_state_head(data)
            self.motor_pos[stamp] = pos
        elif topic == T_STATUS:
            self.add_status(float64_array_data(data))
        elif topic == T_DIAGNOSTICS:
            from diagnostic_msgs.msg import DiagnosticArray
            from rclpy.serialization import deserialize_message

            self.add_diagnostics(deserialize_message(data, DiagnosticArray))

    def add_status(self, row: np.ndarray) -> None:
        if row.size >= st.SIZE:
            self.status_rows.append(np.array(row[: st.SIZE], dtype=float))

    def add_diagnostics(self, msg: Any) -> None:
        for s in msg.status:
            level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
            if s.name == CONTROLLER_DIAG_NAME and level >= 2:  # ERROR
                self.reasons.append(s.message)


def collect_messages(records: Iterable[tuple[str, Any]]) -> Samples:
    """:class:`Samples` from decoded ``(topic, message)`` records in any order."""
    out = Samples()
    for topic, msg in records:
        if topic == T_JOINT_STATES:
            out.out_pos[stamp_to_ns(msg.header.stamp)] = np.asarray(msg.position[:3], dtype=float)
        elif topic == T_MOTOR_STATES:
            out.motor_pos[stamp_to_ns(msg.header.stamp)] = np.asarray(msg.position[:3], dtype=float)
        elif topic == T_STATUS:
            out.add_status(np.asarray(msg.data, dtype=float))
        elif topic == T_DIAGNOSTICS:
            out.add_diagnostics(msg)
    return out


def summarize_messages(records: Iterable[tuple[str, Any]], **kwargs: Any) -> dict[str, Any]:
    """Summary from decoded ``(topic, message)`` records (see :func:`summarize`)."""
    return summarize(collect_messages(records), **kwargs)


def summarize(
    samples: Samples,
    *,
    scenario: str,
    law: str,
    path_length_m: float,
    end_time_s: float,
    dt_s: float,
    wall_s: float,
    outcome: str = "completed",
    failure: str = "",
    shutdown: Sequence[str] = (),
) -> dict[str, Any]:
    """The summary of a run from its :class:`Samples`.

    ``outcome`` and ``failure`` come from the runner (a failed node, Ctrl-C);
    the bag alone decides completion otherwise. ``shutdown``: one line per node
    that failed when stopped after the run ended (kept as ``shutdown``).
    """
    out_pos, motor_pos = samples.out_pos, samples.motor_pos
    status_rows, reasons = samples.status_rows, samples.reasons
    status = np.array(status_rows).reshape(-1, st.SIZE)
    status = status[np.argsort(status[:, st.SIM_TIME], kind="stable")]
    div_rows = np.flatnonzero(status[:, st.DIVERGED] > 0.5)
    diverged_at = float(status[div_rows[0], st.SIM_TIME]) if div_rows.size else None
    good = status[: div_rows[0]] if div_rows.size else status
    if len(good):
        max_pos = float(np.max(good[:, st.EE_POS_ERROR]))
        max_ori = float(np.max(good[:, st.EE_ORI_ERROR]))
    else:
        max_pos = max_ori = math.nan
    common = [k for k in out_pos if k in motor_pos]
    if common:
        defl = np.array([out_pos[k] - motor_pos[k] for k in common])
        max_defl = [float(x) for x in np.max(np.abs(defl), axis=0)]
    else:
        max_defl = [math.nan] * 3
    sim_time = max(out_pos) * 1e-9 if out_pos else 0.0
    answered_to = float(status[-1, st.SIM_TIME]) if len(status) else -math.inf
    reached_end = answered_to >= end_time_s - 1.5 * dt_s

    if diverged_at is not None:
        reason = reasons[0] if reasons else "divergence detected (reason not recorded)"
    elif outcome != "completed":
        reason = failure or outcome
    elif not reached_end:
        reason = f"bag ends at {answered_to:.3f} s, before the end time {end_time_s:.3f} s"
    else:
        reason = ""
    completed = diverged_at is None and outcome == "completed" and reached_end
    return {
        "scenario": scenario,
        "law": law,
        "completed": bool(completed),
        "diverged_at": diverged_at,
        "reason": reason,
        "path_length_m": float(path_length_m),
        "path_progress": float(good[-1, st.PATH_PROGRESS]) if len(good) else 0.0,
        "max_ee_pos_error_m": max_pos,
        "max_ee_ori_error_rad": max_ori,
        "max_deflection_rad": max_defl,
        "switch_intervals": switch_intervals(status[:, st.SIM_TIME], status[:, st.MODE]),
        "steps": len(status),
        "sim_time_s": sim_time,
        "end_time_s": float(end_time_s),
        "wall_s": float(wall_s),
        "realtime_factor": sim_time / wall_s if wall_s > 0 else math.nan,
        "shutdown": list(shutdown),
    }


def read_bag_records(bag_dir: str | os.PathLike[str]) -> Iterable[tuple[str, Any]]:
    """Decoded ``(topic, message)`` of the summary topics of a bag folder (rclpy)."""
    from jem_msgs_py.bag import BagReader

    with BagReader(bag_dir) as reader:
        present = [t for t in SUMMARY_TOPICS if t in reader.topics()]
        for topic, msg, _log_time in reader.decoded(topics=present):
            yield topic, msg


# -- fast path: the few fields a summary needs, read straight from the CDR bytes ---------------
#
# rclpy deserialisation of 120 000 messages (a 40 s run) takes a minute on a busy
# machine; these readers take the stamp and three doubles of a JointState and the data
# of a Float64MultiArray from little-endian CDR (XCDR1, as rmw_fastrtps writes it) and
# fall back to rclpy for anything else. test_sim_runner checks them against rclpy.

_CDR_LE = b"\x00\x01"  # encapsulation: CDR, little endian


def _align(off: int, n: int) -> int:
    return (off + n - 1) & ~(n - 1)


def _skip_string(buf: memoryview, off: int) -> int:
    off = _align(off, 4)
    (length,) = struct.unpack_from("<I", buf, off)
    return off + 4 + length


def _doubles(buf: memoryview, off: int, limit: int | None = None) -> tuple[np.ndarray, int]:
    off = _align(off, 4)
    (count,) = struct.unpack_from("<I", buf, off)
    off = _align(off + 4, 8) if count else off + 4
    n = count if limit is None else min(count, limit)
    return np.frombuffer(buf, dtype="<f8", count=n, offset=off).astype(float), off + 8 * count


def joint_state_head(cdr: bytes) -> tuple[int, np.ndarray]:
    """(stamp [ns], position[:3]) of a serialised sensor_msgs/JointState."""
    if cdr[:2] != _CDR_LE:
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState

        msg = deserialize_message(cdr, JointState)
        return stamp_to_ns(msg.header.stamp), np.asarray(msg.position[:3], dtype=float)
    buf = memoryview(cdr)[4:]  # offsets align relative to the end of the encapsulation
    sec, nanosec = struct.unpack_from("<iI", buf, 0)
    off = _skip_string(buf, 8)  # header.frame_id
    off = _align(off, 4)
    (names,) = struct.unpack_from("<I", buf, off)
    off += 4
    for _ in range(names):
        off = _skip_string(buf, off)
    position, _ = _doubles(buf, off, limit=3)
    return sec * 1_000_000_000 + nanosec, position


def float64_array_data(cdr: bytes) -> np.ndarray:
    """``data`` of a serialised std_msgs/Float64MultiArray."""
    if cdr[:2] != _CDR_LE:
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Float64MultiArray

        return np.asarray(deserialize_message(cdr, Float64MultiArray).data, dtype=float)
    buf = memoryview(cdr)[4:]
    (dims,) = struct.unpack_from("<I", buf, 0)
    off = 4
    for _ in range(dims):  # MultiArrayDimension: label, size, stride
        off = _align(_skip_string(buf, off), 4) + 8
    off = _align(off, 4) + 4  # data_offset
    data, _ = _doubles(buf, off)
    return data


def collect_bag(bag_dir: str | os.PathLike[str]) -> Samples:
    """:class:`Samples` of a bag folder, by the fast CDR readers."""
    from jem_msgs_py.bag import BagReader

    out = Samples()
    with BagReader(bag_dir) as reader:
        present = [t for t in SUMMARY_TOPICS if t in reader.topics()]
        for topic, _type, data, _log_time in reader.messages(topics=present):
            out.add_message(topic, data)
    return out


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN; null reads as "not available"
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    return value


def write_summary(path: str | os.PathLike[str], summary: dict[str, Any]) -> Path:
    p = Path(path)
    p.write_text(json.dumps(_json_safe(summary), indent=2) + "\n")
    return p


def format_summary(s: dict[str, Any]) -> str:
    """A short human summary (a few lines)."""
    if s["completed"]:
        head = f"{s['scenario']} ({s['law']}): completed"
    elif s["diverged_at"] is not None:
        head = f"{s['scenario']} ({s['law']}): DIVERGED at {s['diverged_at']:.3f} s: {s['reason']}"
    else:
        head = f"{s['scenario']} ({s['law']}): NOT completed: {s['reason']}"

    def num(x: float | None, fmt: str) -> str:
        return "n/a" if x is None or not math.isfinite(x) else format(x, fmt)

    defl = ", ".join(num(d, ".3e") for d in s["max_deflection_rad"])
    intervals = ", ".join(
        f"[{a:.3f}, {'end' if b is None else format(b, '.3f')}]" for a, b in s["switch_intervals"]
    )
    lines = [
        head,
        f"  path {s['path_length_m']:.2f} m, progress {s['path_progress']:.3f}",
        f"  max EE error {num(s['max_ee_pos_error_m'], '.3e')} m, "
        f"{num(s['max_ee_ori_error_rad'], '.3e')} rad",
        f"  max deflection j1-j3 [rad]: {defl}",
        f"  mcc intervals [s]: {intervals or 'none'}",
        f"  {s['steps']} steps, {s['sim_time_s']:.3f} s sim in {s['wall_s']:.2f} s wall "
        f"(x{num(s['realtime_factor'], '.2f')} real time)",
    ]
    lines += [f"  at shutdown: {note}" for note in s.get("shutdown", [])]
    return "\n".join(lines)


# -- a summary without a bag ------------------------------------------------------------------


def _fixed_layout_rows(payloads: list[bytes], head: int, tail_start: int) -> np.ndarray | None:
    """The messages of one topic as a (n, L) uint8 array if they share one fixed layout.

    Equal lengths and equal bytes in ``[head, tail_start)`` (what lies between the stamp
    and the values: frame id, names, dimensions) mean every field sits where the first
    message has it; otherwise None (the per-message readers decide).
    """
    size = len(payloads[0])
    if any(len(p) != size for p in payloads):
        return None
    rows = np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(len(payloads), size)
    if tail_start > head and not np.all(rows[:, head:tail_start] == rows[0, head:tail_start]):
        return None
    return rows


class SummarySink:
    """A bag writer's interface that keeps only what a summary needs, as :class:`Samples`.

    The offline runner writes the same CDR bytes into it that it would write into a bag
    (``run_offline(..., sink=SummarySink())``), so ``summarize(sink.samples, ...)`` is the
    summary of the bag that run would have written (test_sweep checks it), at a fraction
    of the cost: no file, and only the summary topics are encoded. Batches of fixed-layout
    messages are read with one array view instead of one parse per message.
    """

    def __init__(self) -> None:
        self.samples = Samples()

    def add_topic(self, topic: str, msg_type: str, profile: Any = None) -> None:
        pass  # nothing to declare

    def close(self) -> None:
        pass

    def write(self, topic: str, cdr_bytes: bytes, log_time_ns: int, *_: Any) -> None:
        self._one(topic, cdr_bytes)

    def write_many(self, items: Iterable[tuple[str, bytes]], log_time_ns: int) -> None:
        for topic, data in items:
            self._one(topic, data)

    def write_batch(self, topics: Any, data: Any, log_times_ns: Any) -> None:
        by_topic: dict[str, list[bytes]] = {}
        for topic, payload in zip(topics, data, strict=True):
            by_topic.setdefault(topic, []).append(payload)
        for topic, payloads in by_topic.items():
            if topic in (T_JOINT_STATES, T_MOTOR_STATES):
                self._joint_states(topic, payloads)
            elif topic == T_STATUS:
                self._status(payloads)
            else:
                for p in payloads:
                    self._one(topic, p)

    def _one(self, topic: str, data: bytes) -> None:
        self.samples.add_message(topic, data)

    def _joint_states(self, topic: str, payloads: list[bytes]) -> None:
        first = payloads[0]
        pos_off = _joint_position_offset(first)
        rows = None if pos_off is None else _fixed_layout_rows(payloads, 12, pos_off)
        if rows is None:
            for p in payloads:
                self._one(topic, p)
            return
        sec = rows[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
        nsec = rows[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
        stamps = sec * 1_000_000_000 + nsec
        pos = rows[:, pos_off : pos_off + 24].copy().view("<f8").astype(float)
        target = self.samples.out_pos if topic == T_JOINT_STATES else self.samples.motor_pos
        target.update(zip(stamps.tolist(), pos, strict=True))

    def _status(self, payloads: list[bytes]) -> None:
        first = payloads[0]
        data_off = _array_data_offset(first)
        rows = None if data_off is None else _fixed_layout_rows(payloads, 0, data_off)
        if rows is None:
            for p in payloads:
                self._one(T_STATUS, p)
            return
        n = (rows.shape[1] - data_off) // 8
        if n < st.SIZE:
            return  # add_status drops short rows too
        values = rows[:, data_off : data_off + 8 * st.SIZE].copy().view("<f8").astype(float)
        self.samples.status_rows.extend(values)


def _joint_position_offset(cdr: bytes) -> int | None:
    """Offset (in the message bytes) of position[0] of a little-endian JointState, or None."""
    if cdr[:2] != _CDR_LE:
        return None
    buf = memoryview(cdr)[4:]
    off = _skip_string(buf, 8)
    off = _align(off, 4)
    (names,) = struct.unpack_from("<I", buf, off)
    off += 4
    for _ in range(names):
        off = _skip_string(buf, off)
    off = _align(off, 4)
    (count,) = struct.unpack_from("<I", buf, off)
    if count < 3:
        return None
    return 4 + _align(off + 4, 8)


def _array_data_offset(cdr: bytes) -> int | None:
    """Offset (in the message bytes) of data[0] of a little-endian Float64MultiArray, or None."""
    if cdr[:2] != _CDR_LE:
        return None
    buf = memoryview(cdr)[4:]
    (dims,) = struct.unpack_from("<I", buf, 0)
    off = 4
    for _ in range(dims):
        off = _align(_skip_string(buf, off), 4) + 8
    off = _align(off, 4) + 4
    (count,) = struct.unpack_from("<I", buf, off)
    if not count:
        return None
    return 4 + _align(off + 4, 8)
