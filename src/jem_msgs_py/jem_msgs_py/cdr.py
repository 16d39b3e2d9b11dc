"""CDR encoding of ROS 2 messages as rclpy writes them (Jazzy, rmw_fastrtps), in Python.

Why: ``rclpy.serialization.serialize_message`` converts the Python message into a C
struct before serialising it, 10-30 us per message. The offline runner writes about ten
messages per 1 ms step whose layout never changes (same joint names, frame ids, array
lengths): only numbers change. :class:`FixedLayout` encodes a prototype once, remembers
where its numbers sit, and then writes only the numbers (:mod:`jem_msgs_py.cdr_batch`
does it for a whole step at once).

The format (classic CDR, XCDR1): the encapsulation header ``00 01 00 00`` (little
endian), then the fields in order, each primitive aligned to its size (at most 8)
counted from the end of the header; a string is ``uint32`` length (with the NUL), the
bytes, a NUL; a sequence is ``uint32`` count then its elements; a fixed array its
elements only.

Byte for byte with rclpy: every byte rclpy defines is the same here, and so is the
length. rclpy does not initialise the alignment padding, and it sizes the message with
rmw's estimate, which aligns an *empty* sequence of 2/4/8-byte items as if it had one
(the writer does not), so the estimate may end up to 8 bytes past the last written byte:
those bytes are whatever the allocator held. Here every such byte is zero, so one
message always gives the same bytes (and a bag is reproducible).
"""

from __future__ import annotations

import itertools
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, no options
HEADER_SIZE = len(ENCAPSULATION)

# ROS IDL primitive -> (struct code, size [bytes])
_PRIMITIVES: dict[str, tuple[str, int]] = {
    "boolean": ("?", 1),
    "octet": ("B", 1),
    "char": ("B", 1),
    "uint8": ("B", 1),
    "int8": ("b", 1),
    "uint16": ("H", 2),
    "int16": ("h", 2),
    "uint32": ("I", 4),
    "int32": ("i", 4),
    "uint64": ("Q", 8),
    "int64": ("q", 8),
    "float": ("f", 4),
    "double": ("d", 8),
}
_PRIMITIVES_SIZE = {code: size for code, size in _PRIMITIVES.values()}
_SEQUENCE = re.compile(r"^sequence<(.+?)(?:,\s*\d+)?>$")
_ARRAY = re.compile(r"^(.+)\[(\d+)\]$")
_STRING = re.compile(r"^string(?:<=\d+)?$")
_U32 = struct.Struct("<I")


class CdrError(ValueError):
    """A message (or a field type) this encoder does not handle, or a layout misuse."""


@dataclass(frozen=True)
class Leaf:
    """One primitive run as it was encoded: ``count`` values of ``code`` from ``offset``."""

    path: str  # dotted field path, e.g. "header.stamp.sec", "position"
    offset: int  # [bytes] from the start of the message (encapsulation header included)
    code: str  # struct code
    count: int


class _Encoder:
    """Walks a message, writing the CDR bytes and the size rclpy's estimate gives."""

    def __init__(self, record: bool) -> None:
        self.buf = bytearray(ENCAPSULATION)
        self.est = HEADER_SIZE  # rmw's size estimate, as a position
        self.leaves: list[Leaf] | None = [] if record else None
        self.defined: list[tuple[int, int]] = []  # [start, end) of value bytes, when recording

    def _align(self, size: int, *, written: bool = True) -> None:
        if size > 1:
            self.est += -(self.est - HEADER_SIZE) % size
            if written:
                self.buf += bytes(-(len(self.buf) - HEADER_SIZE) % size)

    def _leaf(self, path: str, code: str, count: int) -> None:
        if self.leaves is not None:
            self.leaves.append(Leaf(path, len(self.buf), code, count))
            self.defined.append((len(self.buf), len(self.buf) + count * _PRIMITIVES_SIZE[code]))

    def primitives(self, path: str, type_name: str, values: Any, count: int) -> None:
        code, size = _PRIMITIVES[type_name]
        self._align(size, written=count > 0)  # the writer skips it for no values
        self.est += size * count
        if count == 0:
            return
        self._leaf(path, code, count)
        if code == "d" and hasattr(values, "tobytes"):
            self.buf += np.asarray(values, dtype="<f8").tobytes()  # array('d') or ndarray
        else:
            if type_name in ("octet", "char"):
                values = [v[0] if isinstance(v, bytes) else ord(v) for v in values]
            self.buf += struct.pack(f"<{count}{code}", *values)

    def string(self, path: str, text: str) -> None:
        data = text.encode("utf-8") + b"\x00"
        self.u32(len(data))
        if self.leaves is not None:
            self.defined.append((len(self.buf), len(self.buf) + len(data)))
        self.buf += data
        self.est += len(data)

    def u32(self, value: int) -> None:
        self._align(4)
        if self.leaves is not None:
            self.defined.append((len(self.buf), len(self.buf) + 4))
        self.buf += _U32.pack(value)
        self.est += 4

    def message(self, msg: Any, prefix: str) -> None:
        fields = msg.get_fields_and_field_types()
        if not fields:
            raise CdrError(f"{type(msg).__name__} has no fields (not handled)")
        for name, type_str in fields.items():
            self.field(f"{prefix}{name}", type_str, getattr(msg, name))

    def field(self, path: str, type_str: str, value: Any) -> None:
        seq = _SEQUENCE.match(type_str)
        arr = None if seq else _ARRAY.match(type_str)
        if seq or arr:
            item = (seq or arr).group(1)  # type: ignore[union-attr]
            count = len(value)
            if seq:
                self.u32(count)
            elif count != int(arr.group(2)):  # type: ignore[union-attr]
                raise CdrError(f"{path}: {count} values for {type_str}")
            if item in _PRIMITIVES:
                self.primitives(path, item, value, count)
            else:
                for i, element in enumerate(value):
                    self.scalar(f"{path}[{i}]", item, element)
            return
        self.scalar(path, type_str, value)

    def scalar(self, path: str, type_str: str, value: Any) -> None:
        if type_str in _PRIMITIVES:
            self.primitives(path, type_str, (value,), 1)
        elif _STRING.match(type_str):
            self.string(path, value)
        elif "/" in type_str:
            self.message(value, path + ".")
        else:
            raise CdrError(f"{path}: field type {type_str} is not handled")

    def finish(self) -> bytes:
        if self.est < len(self.buf):  # never: the estimate only adds padding
            raise CdrError("size estimate below the written size")
        return bytes(self.buf) + bytes(self.est - len(self.buf))


def serialize(msg: Any) -> bytes:
    """CDR bytes of a generated ROS 2 message (rclpy's, with zeroed padding: module doc).

    The general path (any message, ~50-200 us): for messages written once in a while.
    """
    enc = _Encoder(record=False)
    enc.message(msg, "")
    return enc.finish()


def encode_with_leaves(msg: Any) -> tuple[bytes, list[Leaf]]:
    """:func:`serialize` plus where every primitive run was written (for layouts and tests)."""
    enc = _Encoder(record=True)
    enc.message(msg, "")
    assert enc.leaves is not None
    return enc.finish(), enc.leaves


def padding_mask(msg: Any) -> np.ndarray:
    """Bool (len(serialize(msg)),): True on the bytes that carry nothing (padding, tail).

    These are the bytes rclpy leaves uninitialised; tests compare all the others.
    """
    enc = _Encoder(record=True)
    enc.message(msg, "")
    mask = np.ones(len(enc.finish()), dtype=bool)
    mask[:HEADER_SIZE] = False
    for start, end in enc.defined:
        mask[start:end] = False
    return mask


@dataclass(frozen=True)
class Slot:
    """Where one changing value sits in a :class:`FixedLayout`.

    ``kind`` ``"time"``: a ``builtin_interfaces/Time`` (``int32 sec, uint32 nanosec``,
    8 bytes); ``"float64"``: ``count`` consecutive doubles.
    """

    path: str
    kind: str
    offset: int  # [bytes] from the start of the message
    count: int


def _slot(path: str, leaves: Sequence[Leaf]) -> Slot:
    mine = [
        lf
        for lf in leaves
        if lf.path == path or lf.path.startswith(path + ".") or lf.path.startswith(path + "[")
    ]
    if not mine:
        raise CdrError(f"{path}: no such field, or an empty one (a layout fixes its length)")
    if [lf.code for lf in mine] == ["i", "I"] and mine[1].offset == mine[0].offset + 4:
        return Slot(path, "time", mine[0].offset, 1)
    offset, count = mine[0].offset, 0
    for lf in mine:
        if lf.code != "d" or lf.offset != offset + 8 * count:
            raise CdrError(f"{path}: not a Time nor consecutive doubles")
        count += lf.count
    return Slot(path, "float64", offset, count)


_STAMP = struct.Struct("<iI")
_F8 = np.dtype("<f8")


def pack_stamp(stamp_ns: int) -> bytes:
    """The 8 bytes of a ``builtin_interfaces/Time`` of ``stamp_ns`` (int32 s, uint32 ns)."""
    try:
        return _STAMP.pack(*divmod(int(stamp_ns), 1_000_000_000))
    except struct.error:
        raise CdrError(f"stamp {stamp_ns} ns is out of the int32 seconds range") from None


def _doubles(values: Any, slot: Slot) -> bytes:
    if type(values) is not np.ndarray or values.dtype != _F8:
        values = np.asarray(values, dtype=_F8)  # a copy only for other types (lists, float32)
    data = values.tobytes()
    if len(data) != 8 * slot.count:
        raise CdrError(f"{slot.path}: {len(data) // 8} values for {slot.count}")
    return data


class FixedLayout:
    """A message type with fixed strings and sequence lengths, and where its numbers sit.

    ``FixedLayout(prototype, ["header.stamp", "position", ...])`` encodes ``prototype``
    once (strings, lengths and every value not named stay as in it) and finds each named
    field: a ``builtin_interfaces/Time`` or a run of doubles (a ``float64`` field, array or
    sequence, or a message of doubles such as ``geometry_msgs/Pose``). The template is
    kept cut at the slots: a message is one ``bytes.join`` of the constant pieces and the
    slots' bytes (a float64 array's ``tobytes``), nothing else is touched per message.
    """

    def __init__(self, prototype: Any, slots: Sequence[str]) -> None:
        self.template, leaves = encode_with_leaves(prototype)
        self.slots = [_slot(path, leaves) for path in slots]
        self.msg_type = type(prototype)
        order = sorted(self.slots, key=lambda slot: slot.offset)
        if order != self.slots or any(
            a.offset + 8 * a.count > b.offset for a, b in itertools.pairwise(order)
        ):
            raise CdrError("slots must be named in message order, each field once")
        pieces, pos = [], 0
        for slot in self.slots:
            pieces.append(self.template[pos : slot.offset])
            pos = slot.offset + 8 * slot.count
        pieces.append(self.template[pos:])
        self._head = pieces[0]
        self._plan = tuple(
            (slot.kind == "time", slot, tail)
            for slot, tail in zip(self.slots, pieces[1:], strict=True)
        )

    @property
    def float_slots(self) -> list[Slot]:
        return [slot for slot in self.slots if slot.kind == "float64"]

    def pack(self, stamp: bytes, floats: Sequence[Any]) -> bytes:
        """Bytes with every time slot ``stamp`` (:func:`pack_stamp`) and the float64 slots
        ``floats`` in order (float64 arrays are used as they are).

        The per-step path, hence written out (no helper calls): ~1 us for a JointState.
        """
        out = [self._head]
        append = out.append
        it = iter(floats)
        try:
            for is_time, slot, tail in self._plan:
                if is_time:
                    append(stamp)
                else:
                    values = next(it)
                    if type(values) is not np.ndarray or values.dtype is not _F8:
                        values = np.asarray(values, dtype=_F8)  # lists, float32, big endian
                    data = values.tobytes()
                    if len(data) != 8 * slot.count:
                        raise CdrError(f"{slot.path}: {len(data) // 8} values for {slot.count}")
                    append(data)
                append(tail)
        except StopIteration:
            raise CdrError(f"{len(floats)} float64 values for more slots") from None
        if next(it, None) is not None:
            raise CdrError(f"{len(floats)} float64 values for fewer slots")
        return b"".join(out)

    def encode(self, *values: Any) -> bytes:
        """Bytes with the slots set: an integer ns per time slot, floats per float64 slot
        (the convenience path; :meth:`pack` is the per-step one)."""
        if len(values) != len(self.slots):
            raise CdrError(f"{len(values)} values for {len(self.slots)} slots")
        buf = bytearray(self.template)
        for slot, value in zip(self.slots, values, strict=True):
            data = pack_stamp(value) if slot.kind == "time" else _doubles(value, slot)
            buf[slot.offset : slot.offset + len(data)] = data
        return bytes(buf)
