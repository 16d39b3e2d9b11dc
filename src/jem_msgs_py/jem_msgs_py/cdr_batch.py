"""One step's messages encoded at once: fixed layouts in one aligned buffer, one scatter.

Why: encoding a message through :class:`jem_msgs_py.cdr.FixedLayout` still costs a few
Python calls per changing field; a step of the offline runner has ~10 messages and ~15
fields. :class:`CdrBatch` lays the templates of a step's messages end to end in one
buffer, each starting 4 bytes past a multiple of 8: every double and every
``builtin_interfaces/Time`` of every message (8-aligned after the 4-byte header) then
falls on an 8-aligned index of the whole buffer. A step is then one ``float64`` scatter
of all its values, one ``uint64`` scatter of its stamp (``int32 sec`` in the low, ``uint32
nanosec`` in the high half, little endian), one copy out and one slice per message.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from jem_msgs_py.cdr import CdrError, FixedLayout

NS_PER_S = 1_000_000_000


class CdrBatch:
    """The messages of one step, in a fixed order, from their :class:`FixedLayout` s.

    Every time slot of every layout takes the step's stamp; the float64 slots take, in
    layout order then slot order, consecutive values of the one array given to
    :meth:`encode` (:attr:`values` has its length, :meth:`value_slices` its parts).
    """

    def __init__(self, layouts: Sequence[FixedLayout]) -> None:
        self.layouts = list(layouts)
        spans: list[tuple[int, int]] = []
        pos = 4  # message i starts at pos_i = 4 (mod 8)
        for layout in self.layouts:
            spans.append((pos, pos + len(layout.template)))
            pos += len(layout.template)
            pos += -(pos - 4) % 8
        self._spans = spans
        self._buf = np.zeros(pos + 4, dtype=np.uint8)
        self._f64 = self._buf.view("<f8")
        self._u64 = self._buf.view("<u8")
        float_index: list[int] = []
        time_index: list[int] = []
        self._parts: list[tuple[str, slice]] = []
        for layout, (start, end) in zip(self.layouts, spans, strict=True):
            self._buf[start:end] = np.frombuffer(layout.template, dtype=np.uint8)
            for slot in layout.slots:
                at = start + slot.offset
                if at % 8:
                    raise CdrError(f"{slot.path}: not 8-aligned in the batch")  # never (module doc)
                if slot.kind == "time":
                    time_index.append(at // 8)
                else:
                    begin = len(float_index)
                    float_index.extend(range(at // 8, at // 8 + slot.count))
                    self._parts.append((slot.path, slice(begin, len(float_index))))
        self._float_index = np.array(float_index, dtype=np.intp)
        self._time_index = np.array(time_index, dtype=np.intp)
        self.values = np.zeros(len(float_index))  # the float64 values of a step, preallocated

    def value_slices(self) -> list[tuple[str, slice]]:
        """(field path, slice of :attr:`values`) of every float64 slot, in order."""
        return list(self._parts)

    def encode(self, stamp_ns: int, values: np.ndarray | None = None) -> list[bytes]:
        """The CDR bytes of every message, stamped ``stamp_ns`` (>= 0), with ``values``.

        ``values``: all float64 values of the step in order (default :attr:`values`,
        which a caller may fill in place).
        """
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        if not 0 <= sec < 2**31:
            raise CdrError(f"stamp {stamp_ns} ns is out of the int32 seconds range")
        if values is None:
            values = self.values
        elif np.shape(values) != self.values.shape:  # numpy would broadcast a single value
            raise CdrError(f"{np.size(values)} values for {self.values.size} float64 slots")
        self._u64[self._time_index] = sec | (nanosec << 32)
        self._f64[self._float_index] = values
        raw = self._buf.tobytes()
        return [raw[start:end] for start, end in self._spans]
