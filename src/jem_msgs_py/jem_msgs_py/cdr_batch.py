"""One step's messages encoded at once: fixed layouts sharing one packed stamp.

Why: a step of the offline runner writes ~10 messages stamped alike, each a
:class:`jem_msgs_py.cdr.FixedLayout`. :class:`CdrBatch` packs the step's stamp once
and joins each message from its template pieces and its arrays' bytes: per message one
``bytes.join``, per array one ``tobytes`` (~0.3 us per message; a numpy scatter into
one preallocated buffer measured 2-3x slower, its fixed costs dominate at this size).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from jem_msgs_py.cdr import CdrError, FixedLayout, pack_stamp


class CdrBatch:
    """The messages of one step, in a fixed order, from their :class:`FixedLayout` s.

    Every time slot of every message takes the step's stamp; ``values[i]`` are the
    float64 slots of message ``i`` in slot order (float64 arrays are used as they are).
    """

    def __init__(self, layouts: Sequence[FixedLayout]) -> None:
        self.layouts = list(layouts)
        self._packs = [layout.pack for layout in self.layouts]

    def encode(self, stamp_ns: int, values: Sequence[Sequence[Any]]) -> list[bytes]:
        """The CDR bytes of every message, stamped ``stamp_ns``, with ``values``."""
        if len(values) != len(self._packs):
            raise CdrError(f"values for {len(values)} messages, the batch has {len(self._packs)}")
        stamp = pack_stamp(stamp_ns)
        return [pack(stamp, floats) for pack, floats in zip(self._packs, values, strict=True)]
