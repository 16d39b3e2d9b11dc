"""The per-step messages of a chunk of closed-loop steps, all K of a type encoded at once.

Why: :class:`jem_controller.runner.step_messages.StepMessages` joins each message from its
template (~1 us each, ~8 a step); the fused closed loop (``jem_core.run_closed_loop``)
leaves a chunk's values in one record array (a row per step, ``jem_core.RECORD_LAYOUT``),
so each message type becomes one ``(K, size)`` uint8 array: the fixed CDR template
broadcast, the stamps and the doubles written column-wise through numpy views.

The templates, slots and topics are :class:`StepMessages`' own (same prototypes, same
recorded subset), so the bytes are the per-step encoder's; :meth:`ChunkMessages.encode`
puts them in the order the per-step runner writes them, with the rare messages of a step
(mode, diagnostics) after that step's controller messages.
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
        groups = (step_messages.plant_group, step_messages.controller_group)
        self._types = [
            _MessageType(layout, [cols[name] for name in names])
            for group in groups
            for layout, names in zip(group.layouts, group.columns, strict=True)
        ]
        self.topics = [topic for group in groups for topic in group.topics]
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
        step (status DIVERGED set, no effort, as ``StepMessages.controller``); the record's
        status column is set in place.
        """
        k, m = record.shape[0], len(self._types)
        if diverged_last and k:
            record[k - 1, self._status_diverged] = 1.0
        stamps = stamp_bytes(stamps_ns)
        data: list = [None] * (k * m)
        for j, kind in enumerate(self._types):
            data[j::m] = kind.encode(stamps, record)
        topics = self.topics * k
        times = np.repeat(np.asarray(stamps_ns, dtype=np.int64), m).tolist()
        rows = set(extras or ())
        if diverged_last and k:
            rows.add(k - 1)
        for i in sorted(rows, reverse=True):  # from the end: earlier positions stay valid
            more = list((extras or {}).get(i, ()))
            end = (i + 1) * m
            data[end:end] = [payload for _, payload in more]
            topics[end:end] = [topic for topic, _ in more]
            times[end:end] = [int(stamps_ns[i])] * len(more)
            if diverged_last and i == k - 1 and self._effort_index is not None:
                drop = i * m + self._effort_index
                del data[drop], topics[drop], times[drop]
        return topics, data, times
