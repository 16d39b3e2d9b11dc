"""The per-step messages of a chunk of closed-loop steps, all K of a type encoded at once.

Why: :class:`jem_bringup.runner.step_messages.StepMessages` joins each message from its
template (~1 us each, ~8 a step); the fused closed loop (``jem_core.run_closed_loop``)
leaves a chunk's values in one record array (a row per step, ``jem_core.RECORD_LAYOUT``),
so each message type becomes one ``(K, size)`` uint8 array: the fixed CDR template
broadcast, the stamps and the doubles written column-wise through numpy views.

The templates, slots and topics are :class:`StepMessages`' own (same prototypes, same
recorded subset), so the bytes are the per-step encoder's; :meth:`ChunkMessages.encode`
puts them in the order the per-step runner writes them, with the rare messages of a step
(mode, diagnostics) after that step's controller messages. The poses and the momentum go
only with the steps the controller's :class:`~jem_controller.answer_wire.PoseSchedule`
picks (the same schedule object as the per-step encoder's, so the two paths can hand a run
over to each other), and with a divergent step.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from jem_msgs_py import status
from jem_msgs_py.cdr import CdrError, FixedLayout

from .step_messages import StepMessages

NS_PER_S = 1_000_000_000
_STAMP = np.dtype([("sec", "<i4"), ("nanosec", "<u4")])  # builtin_interfaces/Time in CDR
_F8 = np.dtype("<f8")


def record_columns() -> dict[str, slice]:
    """Name -> columns of a closed-loop record row (the controller outputs by their names)."""
    import jem_core

    cols = {name: slice(o, o + n) for name, o, n in jem_core.RECORD_LAYOUT}
    base = cols.pop("output").start
    cols.update({name: slice(base + o, base + o + n) for name, o, n in jem_core.OUTPUT_LAYOUT})
    return cols


def stamp_bytes(stamps_ns: np.ndarray) -> np.ndarray:
    """(K, 8) uint8: the CDR ``builtin_interfaces/Time`` of each stamp [ns] (int64, >= 0)."""
    sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), NS_PER_S)
    if sec.size and (sec.min() < -(2**31) or sec.max() >= 2**31):
        raise CdrError("a stamp is out of the int32 seconds range")
    out = np.empty(sec.shape, dtype=_STAMP)
    out["sec"] = sec
    out["nanosec"] = nanosec
    return out.view(np.uint8).reshape(-1, 8)


class _MessageType:
    """One :class:`FixedLayout` whose float64 slots are columns of the record."""

    def __init__(self, layout: FixedLayout, columns: Sequence[slice]) -> None:
        self.template = np.frombuffer(layout.template, dtype=np.uint8)
        self.size = self.template.size
        floats = iter(columns)
        self.slots: list[tuple[int, int, slice | None]] = []  # (offset, bytes, column | stamp)
        for slot in layout.slots:
            if slot.kind == "time":
                self.slots.append((slot.offset, 8, None))
            else:
                col = next(floats)
                if col.stop - col.start != slot.count:
                    raise CdrError(f"{slot.path}: {col.stop - col.start} columns for {slot.count}")
                self.slots.append((slot.offset, 8 * slot.count, col))
        if next(floats, None) is not None:
            raise CdrError("more record columns than float64 slots")

    def encode(self, stamps: np.ndarray, record: np.ndarray) -> list[bytes]:
        """The K messages of ``record`` (K rows) stamped ``stamps`` ((K, 8) uint8)."""
        k = record.shape[0]
        out = np.empty((k, self.size), dtype=np.uint8)
        out[:] = self.template
        for offset, nbytes, col in self.slots:
            if col is None:
                out[:, offset : offset + nbytes] = stamps
            else:  # a (K, n) view with contiguous rows, seen as its bytes
                out[:, offset : offset + nbytes] = (
                    record[:, col].astype(_F8, copy=False).view(np.uint8)
                )
        blob, size = out.tobytes(), self.size
        return [blob[i : i + size] for i in range(0, k * size, size)]


class ChunkMessages:
    """The plant's and the controller's messages of K consecutive steps, in writing order."""

    def __init__(self, step_messages: StepMessages) -> None:
        self.columns = cols = record_columns()
        self._status_diverged = cols["status"].start + status.DIVERGED
        plant, answers = step_messages.plant_group, step_messages.answers
        self._types = [
            _MessageType(layout, [cols[name] for name in names])
            for layout, names in zip(plant.layouts, plant.columns, strict=True)
        ] + [
            _MessageType(layout, [cols[name] for name in names])
            for _, _, layout, _, names in answers.entries
        ]
        self.topics = list(plant.topics) + [topic for topic, *_ in answers.entries]
        n_plant = len(plant.topics)
        self._pose_types = [
            n_plant + i for i, (_, is_pose, *_) in enumerate(answers.entries) if is_pose
        ]
        self._schedule = answers.schedule
        effort = step_messages.effort_topic
        self._effort_index = self.topics.index(effort) if effort in self.topics else None

    def encode(
        self,
        stamps_ns: np.ndarray,
        record: np.ndarray,
        *,
        diverged_last: bool = False,
        extras: Mapping[int, Sequence[tuple[str, bytes]]] | None = None,
    ) -> tuple[list[str], list[bytes], list[int]]:
        """(topics, CDR bytes, log times) of the steps of ``record`` (K rows) stamped
        ``stamps_ns`` (K,), in the per-step order: a step's plant messages, its controller
        messages, then ``extras[i]`` of row i. ``diverged_last``: the last row is a divergent
        step (status DIVERGED set, no effort, the poses, as ``StepMessages.controller``);
        the record's status column is set in place. Advances the pose schedule by K steps.
        """
        k, m = record.shape[0], len(self._types)
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        present = np.ones((k, m), dtype=bool)  # which message of each step is written
        if self._pose_types:
            due = np.fromiter((self._schedule.due(int(s)) for s in stamps_ns), bool, count=k)
            present[:, self._pose_types] = due[:, None]
        if diverged_last and k:
            record[k - 1, self._status_diverged] = 1.0
            present[k - 1, self._pose_types] = True
            if self._effort_index is not None:
                present[k - 1, self._effort_index] = False
        stamps = stamp_bytes(stamps_ns)
        grid = np.empty((k, m), dtype=object)
        for j, kind in enumerate(self._types):
            rows = np.flatnonzero(present[:, j])
            if rows.size:
                payloads = np.empty(rows.size, dtype=object)
                payloads[:] = kind.encode(stamps[rows], record[rows])
                grid[rows, j] = payloads
        keep = present.ravel()
        data: list = grid.ravel()[keep].tolist()
        topics = np.array(self.topics * k, dtype=object)[keep].tolist()
        times = np.repeat(stamps_ns, m)[keep].tolist()
        ends = np.cumsum(present.sum(axis=1))  # end of each step's messages in ``data``
        for i in sorted(extras or (), reverse=True):  # from the end: earlier ends stay valid
            more = list((extras or {})[i])
            end = int(ends[i])
            data[end:end] = [payload for _, payload in more]
            topics[end:end] = [topic for topic, _ in more]
            times[end:end] = [int(stamps_ns[i])] * len(more)
        return topics, data, times
