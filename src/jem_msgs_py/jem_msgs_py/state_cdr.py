"""Joint states read straight from their CDR bytes when they have the contract's layout.

Why: turning a ``sensor_msgs/JointState`` into a Python message (12 name strings, three
arrays) and checking it with :func:`jem_msgs_py.convert.joint_state_arrays` costs
~40 us per message here; the controller takes two per 1 kHz state. A state from the
plant always has the same layout (names ``j1``..``j12``, 12 positions, velocities and
efforts), so :class:`JointStateBytes` compares the bytes that carry the names, the
lengths and the frame id with the expected ones and reads the numbers in place (~11 us).
Any other message (another layout, a non-finite value) gets ``None``: the caller then
deserialises it and applies the full checks, so what is accepted or rejected, and why,
is exactly what ``joint_state_arrays`` decides.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from jem_msgs_py.cdr import FixedLayout, padding_mask
from jem_msgs_py.convert import make_joint_state

_STAMP = struct.Struct("<iI")


class JointStateBytes:
    """Reads serialised JointStates with exactly ``names`` and a value per name in each of
    position, velocity and effort, and an empty frame id (what the plant publishes)."""

    def __init__(self, names: Sequence[str]) -> None:
        zeros = np.zeros(len(names))
        proto = make_joint_state(0, names, zeros, zeros, zeros)
        layout = FixedLayout(proto, ["header.stamp", "position", "velocity", "effort"])
        fixed = ~padding_mask(proto)  # rclpy leaves the padding uninitialised: skip it
        for slot in layout.slots:
            fixed[slot.offset : slot.offset + 8 * slot.count] = False
        self._size = len(layout.template)
        self._fixed = np.flatnonzero(fixed)
        self._expected = np.frombuffer(layout.template, np.uint8)[self._fixed]
        self._stamp_at = layout.slots[0].offset
        self._arrays = [(slot.offset, slot.count) for slot in layout.slots[1:]]

    def stamp(self, data: bytes) -> int | None:
        """The stamp [ns] of ``data`` if it has this layout's size (None otherwise), without
        checking the rest: a cheap look before :meth:`read`."""
        if len(data) != self._size:
            return None
        sec, nanosec = _STAMP.unpack_from(data, self._stamp_at)
        return sec * 1_000_000_000 + nanosec

    def read(self, data: bytes) -> tuple[int, np.ndarray, np.ndarray, np.ndarray] | None:
        """(stamp [ns], position, velocity, effort), or None when ``data`` has another
        layout or a non-finite value (then use the message and its checks)."""
        stamp = self.stamp(data)
        if stamp is None:
            return None
        if not np.array_equal(np.frombuffer(data, np.uint8)[self._fixed], self._expected):
            return None
        pos, vel, eff = (
            np.frombuffer(data, "<f8", count, offset).astype(np.float64)
            for offset, count in self._arrays
        )
        if not (np.isfinite(pos).all() and np.isfinite(vel).all() and np.isfinite(eff).all()):
            return None
        return stamp, pos, vel, eff
