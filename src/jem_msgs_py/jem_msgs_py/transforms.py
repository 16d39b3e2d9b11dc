"""The arm's transforms from its joint positions: ``/tf``, ``/tf_static`` and their CDR.

Why: Foxglove's 3D panel (and RViz, ``tf2_echo``) draw a robot from its URDF
(``/robot_description``) and the transforms between its links. The suite's bags carry
the output-side joint states; this module turns them into ``tf2_msgs/msg/TFMessage``:

- ``/tf``: one transform per movable URDF joint, parent link -> child link
  (``jem_base -> link1``, ..., ``link11 -> link12``), from the joint's origin and
  axis and the measured position, all stamped with the state's stamp;
- ``/tf_static``: one per fixed joint (``link12 -> tool``), once.

The kinematics are the URDF's own (origin ``xyz``/``rpy`` then the rotation about
``axis`` by q, as urdfdom and Pinocchio read them), so chaining the transforms from
``jem_base`` to ``tool`` gives the end-effector pose that the controller reports
(``controller/ee_pose``) from the same joint states, to rounding.

No ``tf2_msgs`` Python package exists in a virtual environment, so :class:`TfEncoder`
writes the CDR itself: with fixed frame names a TFMessage has a fixed layout (the
template is encoded once, stamps and doubles are written in place through numpy, K
messages at a time). The type's definition and hash ship with
:mod:`jem_msgs_py.bag.schemas`.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jem_description.files import default_urdf_path, resolve_urdf_path

TF_TYPE = "tf2_msgs/msg/TFMessage"
NS_PER_S = 1_000_000_000
_MOVABLE = ("revolute", "continuous")
_STAMP = np.dtype([("sec", "<i4"), ("nanosec", "<u4")])


class UrdfError(ValueError):
    """The URDF cannot give the transforms; the message names the problem."""


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str  # revolute | continuous | fixed
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]


def default_urdf_text() -> str:
    """The URDF of the arm's default model as jem_description ships it."""
    return default_urdf_path().read_text(encoding="utf-8")


def urdf_text(path: str | Path | None) -> str:
    """The text of the URDF a ``urdf_path`` names: a file, a ``package://`` URI, or empty
    or None for the default model (:func:`jem_description.files.resolve_urdf_path`)."""
    try:
        return resolve_urdf_path(path).read_text(encoding="utf-8")
    except ValueError as exc:
        raise UrdfError(str(exc)) from None
    except OSError as exc:
        raise UrdfError(f"model file {path}: {exc.strerror}") from None


def _floats(text: str | None, default: tuple[float, float, float], what: str) -> tuple:
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        values = ()
    if len(values) != 3:
        raise UrdfError(f"{what}: {text!r} is not three numbers")
    return values


def parse_joints(text: str) -> tuple[str, list[UrdfJoint]]:
    """(root link, joints in file order) of a URDF given as text."""
    try:
        robot = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfError(f"URDF does not parse: {exc}") from None
    joints = []
    for el in robot.findall("joint"):
        name, kind = el.get("name", ""), el.get("type", "")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise UrdfError(f"joint {name!r}: no parent or child link")
        if kind not in (*_MOVABLE, "fixed"):
            raise UrdfError(f"joint {name!r}: type {kind!r} has no transform here")
        origin, axis = el.find("origin"), el.find("axis")
        joints.append(
            UrdfJoint(
                name,
                kind,
                parent.get("link", ""),
                child.get("link", ""),
                _floats(None if origin is None else origin.get("xyz"), (0.0, 0.0, 0.0), name),
                _floats(None if origin is None else origin.get("rpy"), (0.0, 0.0, 0.0), name),
                _floats(None if axis is None else axis.get("xyz"), (1.0, 0.0, 0.0), name),
            )
        )
    children = {j.child for j in joints}
    roots = [el.get("name", "") for el in robot.findall("link") if el.get("name") not in children]
    if len(roots) != 1:
        raise UrdfError(f"URDF has {len(roots)} root links {roots}, not one")
    return roots[0], joints


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF ``rpy``: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def quaternions(rot: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w) of rotation matrices (..., 3, 3).

    Each from the largest of 1 + trace and the diagonal's 1 + 2 R_ii - trace
    (Shepperd), so none divides by a small number; w >= 0.
    """
    m = rot
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cand = np.stack(
        [
            1.0 + tr,
            1.0 + 2 * m[..., 0, 0] - tr,
            1.0 + 2 * m[..., 1, 1] - tr,
            1.0 + 2 * m[..., 2, 2] - tr,
        ],
        axis=-1,
    )
    pick = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, pick[..., None], -1)[..., 0], 1e-300)) * 2
    d21, d02, d10 = (
        m[..., 2, 1] - m[..., 1, 2],
        m[..., 0, 2] - m[..., 2, 0],
        m[..., 1, 0] - m[..., 0, 1],
    )
    s01, s02, s12 = (
        m[..., 0, 1] + m[..., 1, 0],
        m[..., 0, 2] + m[..., 2, 0],
        m[..., 1, 2] + m[..., 2, 1],
    )
    options = np.stack(
        [
            np.stack([d21 / s, d02 / s, d10 / s, s / 4], -1),
            np.stack([s / 4, s01 / s, s02 / s, d21 / s], -1),
            np.stack([s01 / s, s / 4, s12 / s, d02 / s], -1),
            np.stack([s02 / s, s12 / s, s / 4, d10 / s], -1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(options, pick[..., None, None], -2)[..., 0, :]
    q = np.where(q[..., 3:4] < 0.0, -q, q)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def stamp_bytes(stamps_ns: np.ndarray) -> np.ndarray:
    """(K, 8) uint8: CDR ``builtin_interfaces/Time`` of each stamp [ns] (>= 0)."""
    sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), NS_PER_S)
    out = np.empty(sec.shape, dtype=_STAMP)
    out["sec"], out["nanosec"] = sec, nanosec
    return out.view(np.uint8).reshape(-1, 8)


def _cdr_string(buf: bytearray, text: str) -> None:
    data = text.encode("utf-8") + b"\0"
    buf.extend(b"\0" * (-(len(buf) - 4) % 4))  # alignment counts from after the header
    buf.extend(struct.pack("<I", len(data)))
    buf.extend(data)


class TfEncoder:
    """CDR (little endian) of ``tf2_msgs/msg/TFMessage`` with fixed ``(parent, child)`` frames.

    Every transform of a message carries the same stamp. :meth:`encode` writes K messages
    at once from (K, n, 3) translations and (K, n, 4) quaternions (x, y, z, w).
    """

    def __init__(self, frames: Sequence[tuple[str, str]]) -> None:
        self.frames = list(frames)
        buf = bytearray(b"\x00\x01\x00\x00")  # encapsulation: CDR_LE
        buf.extend(struct.pack("<I", len(self.frames)))
        self._stamp_at: list[int] = []
        self._values_at: list[int] = []
        for parent, child in self.frames:
            # TransformStamped: header (stamp, frame_id), child_frame_id, 7 doubles
            self._stamp_at.append(len(buf))
            buf.extend(b"\0" * 8)
            _cdr_string(buf, parent)
            _cdr_string(buf, child)
            buf.extend(b"\0" * (-(len(buf) - 4) % 8))
            self._values_at.append(len(buf))
            buf.extend(b"\0" * 56)
        self.template = np.frombuffer(bytes(buf), dtype=np.uint8)

    def encode(
        self, stamps_ns: np.ndarray, translations: np.ndarray, rotations: np.ndarray
    ) -> list[bytes]:
        stamps = stamp_bytes(stamps_ns)
        k, size = stamps.shape[0], self.template.size
        values = np.concatenate(
            [np.asarray(translations, "<f8"), np.asarray(rotations, "<f8")], axis=-1
        ).reshape(k, len(self.frames), 56 // 8)
        out = np.empty((k, size), dtype=np.uint8)
        out[:] = self.template
        raw = values.view(np.uint8).reshape(k, len(self.frames), 56)
        for i, (s_at, v_at) in enumerate(zip(self._stamp_at, self._values_at, strict=True)):
            out[:, s_at : s_at + 8] = stamps
            out[:, v_at : v_at + 56] = raw[:, i]
        blob = out.tobytes()
        return [blob[i : i + size] for i in range(0, k * size, size)]


class ArmTransforms:
    """The transforms of a URDF's links for joint positions named ``joint_names``.

    ``moving_frames``: (parent, child) of each movable joint, in URDF order, its
    position taken from ``joint_names``' column of the same name; ``static_frames``
    the fixed joints'.
    """

    def __init__(self, text: str, joint_names: Sequence[str]) -> None:
        self.urdf = text
        self.root, joints = parse_joints(text)
        moving = [j for j in joints if j.kind in _MOVABLE]
        fixed = [j for j in joints if j.kind == "fixed"]
        names = list(joint_names)
        missing = [j.name for j in moving if j.name not in names]
        if missing:
            raise UrdfError(f"URDF joints {missing} are not among the joint states {names}")
        self.columns = np.array([names.index(j.name) for j in moving], dtype=np.intp)
        self.moving_frames = [(j.parent, j.child) for j in moving]
        self.static_frames = [(j.parent, j.child) for j in fixed]
        self._origin_t = np.array([j.xyz for j in moving], dtype=np.float64).reshape(-1, 3)
        # Per movable joint, the terms of its rotation R0 (c I + (1 - c) a a^T + s [a]x),
        # stacked so that one numpy expression serves every joint (a /tf a 1 kHz recorder
        # computes one state at a time: per-joint calls were most of its cost).
        self._origin_r = np.array([rpy_matrix(j.rpy) for j in moving]).reshape(-1, 3, 3)
        axes = np.array([j.axis for j in moving], dtype=np.float64).reshape(-1, 3)
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        self._axis_outer = axes[:, :, None] * axes[:, None, :]
        self._axis_cross = np.zeros((len(axes), 3, 3))
        self._axis_cross[:, 0, 1], self._axis_cross[:, 0, 2] = -axes[:, 2], axes[:, 1]
        self._axis_cross[:, 1, 0], self._axis_cross[:, 1, 2] = axes[:, 2], -axes[:, 0]
        self._axis_cross[:, 2, 0], self._axis_cross[:, 2, 1] = -axes[:, 1], axes[:, 0]
        self._static_t = np.array([j.xyz for j in fixed], dtype=np.float64).reshape(-1, 3)
        self._static_q = quaternions(np.array([rpy_matrix(j.rpy) for j in fixed])).reshape(-1, 4)
        self.encoder = TfEncoder(self.moving_frames)
        self.static_encoder = TfEncoder(self.static_frames)

    def moving(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(translations (K, n, 3), quaternions (K, n, 4)) of the movable joints for the joint
        positions (K, len(joint_names)) [rad]."""
        q = np.atleast_2d(np.asarray(positions, dtype=np.float64))[:, self.columns]
        k, n = q.shape
        c, s = np.cos(q)[..., None, None], np.sin(q)[..., None, None]
        about_axis = c * np.eye(3) + (1.0 - c) * self._axis_outer + s * self._axis_cross
        rot = self._origin_r @ about_axis  # (k, n, 3, 3)
        return np.broadcast_to(self._origin_t, (k, n, 3)), quaternions(rot)

    def tf_messages(self, stamps_ns: np.ndarray, positions: np.ndarray) -> list[bytes]:
        """``/tf`` CDR of each row of ``positions`` stamped with ``stamps_ns`` (K,)."""
        return self.encoder.encode(np.asarray(stamps_ns, np.int64), *self.moving(positions))

    def static_message(self, stamp_ns: int) -> bytes:
        """``/tf_static`` CDR: the fixed joints, stamped ``stamp_ns``."""
        n = len(self.static_frames)
        return self.static_encoder.encode(
            np.array([stamp_ns], np.int64), self._static_t[None], self._static_q.reshape(1, n, 4)
        )[0]


def string_message(text: str) -> bytes:
    """CDR of a ``std_msgs/msg/String`` (``/robot_description``)."""
    buf = bytearray(b"\x00\x01\x00\x00")
    _cdr_string(buf, text)
    return bytes(buf)


class RateSchedule:
    """Which stamps get a ``/tf``: the first, then the first at or after each multiple of
    the period since it (integer ns, the rule of the controller's poses); 0 Hz: every one."""

    def __init__(self, rate_hz: float) -> None:
        self.period_ns = round(1e9 / rate_hz) if rate_hz > 0.0 else 0
        self._first_ns: int | None = None
        self._next_ns = 0

    def would_be_due(self, stamp_ns: int) -> bool:
        """What :meth:`due` would answer for ``stamp_ns``, without advancing the schedule."""
        if self.period_ns == 0 or self._first_ns is None:
            return True
        return stamp_ns - self._first_ns >= self._next_ns

    def due(self, stamp_ns: int) -> bool:
        if not self.would_be_due(stamp_ns):
            return False
        if self.period_ns == 0:
            return True
        if self._first_ns is None:
            self._first_ns = stamp_ns
        since = stamp_ns - self._first_ns
        self._next_ns = (since // self.period_ns + 1) * self.period_ns
        return True

    def due_many(self, stamps_ns: np.ndarray) -> np.ndarray:
        """:meth:`due` of each of increasing ``stamps_ns`` in turn, as a bool array.

        A stamp is due when its period index (since the first stamp) is above every
        earlier one's, and at least the index the schedule waits for.
        """
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        if self.period_ns == 0 or stamps.size == 0:
            return np.full(stamps.shape, self.period_ns == 0)
        if self._first_ns is None:
            self._first_ns = int(stamps[0])
        since = stamps - self._first_ns
        slot = np.where(since >= 0, since // self.period_ns, -1)
        waiting = self._next_ns // self.period_ns  # the first index not yet served
        before = np.maximum.accumulate(np.concatenate(([waiting - 1], slot)))[:-1]
        due = slot > before
        if due.any():
            last = int(since[np.flatnonzero(due)[-1]])
            self._next_ns = (last // self.period_ns + 1) * self.period_ns
        return due


class BagTransforms:
    """What a bag gets besides the recorded topics: ``/robot_description`` and ``/tf_static``
    at its start, ``/tf`` from the output-side joint states at ``rate_hz`` of their stamps.

    Shared by ``jem_recorder`` and the offline runner, so both write the same messages.
    """

    def __init__(self, urdf: str, rate_hz: float, joint_names: Sequence[str]) -> None:
        self.arm = ArmTransforms(urdf, joint_names)
        self.schedule = RateSchedule(rate_hz)

    def start_messages(self, stamp_ns: int) -> list[tuple[str, bytes]]:
        from jem_msgs_py import topics

        return [
            (topics.ROBOT_DESCRIPTION, string_message(self.arm.urdf)),
            (topics.TF_STATIC, self.arm.static_message(stamp_ns)),
        ]

    def due_rows(self, stamps_ns: np.ndarray) -> np.ndarray:
        """Indices of the stamps (in order) that get a ``/tf``; advances the schedule."""
        return np.flatnonzero(self.schedule.due_many(stamps_ns))

    def tf(self, stamps_ns: np.ndarray, positions: np.ndarray) -> list[bytes]:
        return self.arm.tf_messages(stamps_ns, positions)


def bag_topics() -> dict[str, tuple[str, object]]:
    """Topic -> (type, offered QoS) of the messages :class:`BagTransforms` writes."""
    from jem_msgs_py import qos, topics

    return {
        topics.TF: (TF_TYPE, qos.TF_QOS),
        topics.TF_STATIC: (TF_TYPE, qos.LATCHED_QOS),
        topics.ROBOT_DESCRIPTION: ("std_msgs/msg/String", qos.LATCHED_QOS),
    }


@dataclass
class TFMessage:
    """A decoded ``tf2_msgs/msg/TFMessage`` (``transforms``: geometry_msgs TransformStamped)."""

    transforms: list


def decode_tf_message(data: bytes) -> TFMessage:
    """A ``tf2_msgs/msg/TFMessage`` from its CDR (either byte order): what
    :class:`jem_msgs_py.bag.BagReader` gives for ``/tf`` where no tf2_msgs is installed."""
    from geometry_msgs.msg import TransformStamped

    view = memoryview(data)
    if len(view) < 8:
        raise UrdfError("TFMessage: shorter than its header")
    order = "<" if view[1] & 1 else ">"
    pos = 4

    def take(fmt: str, align: int) -> tuple:
        nonlocal pos
        pos += -(pos - 4) % align
        values = struct.unpack_from(order + fmt, view, pos)
        pos += struct.calcsize(order + fmt)
        return values

    def string() -> str:
        nonlocal pos
        (n,) = take("I", 4)
        if n == 0 or pos + n > len(view):
            raise UrdfError("TFMessage: a string runs past the end")
        text = bytes(view[pos : pos + n - 1]).decode("utf-8")
        pos += n
        return text

    try:
        (count,) = take("I", 4)
        out = []
        for _ in range(count):
            t = TransformStamped()
            t.header.stamp.sec, t.header.stamp.nanosec = take("iI", 4)
            t.header.frame_id = string()
            t.child_frame_id = string()
            tx, ty, tz, rx, ry, rz, rw = take("7d", 8)
            tr, rot = t.transform.translation, t.transform.rotation
            tr.x, tr.y, tr.z = tx, ty, tz
            rot.x, rot.y, rot.z, rot.w = rx, ry, rz, rw
            out.append(t)
    except struct.error:
        raise UrdfError("TFMessage: the data ends inside a transform") from None
    return TFMessage(out)
