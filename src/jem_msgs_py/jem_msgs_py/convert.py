"""Message <-> numpy conversions of the wire contract, used by nodes and bag tools.

Every array that crosses the wire is float64 (``sensor_msgs/JointState`` and
``std_msgs/Float64MultiArray`` carry IEEE doubles, and CDR keeps them bit for
bit), so a value converted here and back is exactly the value computed.

Time: step k of a run is stamped ``ns_to_stamp(k * dt_ns)`` with
``dt_ns = round(dt * 1e9)`` integer nanoseconds, so stamps never drift; an
effort answering state k carries exactly the stamp of state k.
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from jem_msgs_py.topics import ACTIVE_JOINT_NAMES

NS_PER_S = 1_000_000_000


class ConversionError(ValueError):
    """A message does not fit the wire contract. ``reason`` is a short tag.

    Tags: ``names`` (wrong or reordered joint names), ``count`` (wrong number of
    values), ``missing`` (an empty field that is required), ``nan``, ``inf``,
    ``limit`` (an effort beyond the torque limit), ``stamp``.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


def stamp_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` (or anything with ``sec``/``nanosec``) -> integer ns."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds -> ``builtin_interfaces/Time`` (exact; ``ns >= 0``)."""
    ns = int(ns)
    if ns < 0:
        raise ConversionError("stamp", f"negative time {ns} ns has no ROS stamp")
    sec, nanosec = divmod(ns, NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def dt_to_ns(dt: float) -> int:
    """Step period [s] -> integer nanoseconds (``round(dt * 1e9)``)."""
    return round(dt * 1e9)


def _as_stamp(stamp: Any) -> Time:
    if isinstance(stamp, Time):
        return stamp
    if isinstance(stamp, (int, np.integer)):
        return ns_to_stamp(int(stamp))
    return Time(sec=int(stamp.sec), nanosec=int(stamp.nanosec))


def _check_finite(values: np.ndarray, field: str, names: Sequence[str]) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        kind = "nan" if np.isnan(values[i]) else "inf"
        raise ConversionError(kind, f"{field} of joint '{names[i]}' is {float(values[i])}")


def _field(
    msg: JointState, field: str, names: Sequence[str], allow_missing: bool
) -> np.ndarray | None:
    return _values(getattr(msg, field), field, names, allow_missing)


def _values(raw: Any, field: str, names: Sequence[str], allow_missing: bool) -> np.ndarray | None:
    values = np.asarray(raw, dtype=np.float64)
    if values.size == 0:
        if allow_missing:
            return None
        raise ConversionError("missing", f"JointState has no {field} values")
    if values.shape != (len(names),):
        raise ConversionError(
            "count", f"JointState has {values.size} {field} values for {len(names)} joints"
        )
    _check_finite(values, field, names)
    return values


def _check_names(msg: JointState, names: Sequence[str]) -> None:
    got = list(msg.name)
    if len(got) != len(names):
        raise ConversionError(
            "count", f"JointState has {len(got)} joint names, expected {len(names)}"
        )
    if got != list(names):
        wrong = next(i for i, (a, b) in enumerate(zip(got, names, strict=True)) if a != b)
        raise ConversionError(
            "names", f"JointState name[{wrong}] is '{got[wrong]}', expected '{names[wrong]}'"
        )


def joint_state_arrays(
    msg: JointState,
    names: Sequence[str],
    *,
    allow_missing_velocity: bool = False,
    allow_missing_effort: bool = False,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Position, velocity and effort of ``msg`` as float64 arrays in the order of ``names``.

    The message must name exactly ``names`` in that order (the wire contract
    fixes the order; no reordering). Position is always required; a missing
    (empty) velocity or effort is an error unless allowed, then ``None``.

    Raises:
        ConversionError: wrong names or count, wrong field lengths, NaN/Inf.
    """
    _check_names(msg, names)
    position = _field(msg, "position", names, allow_missing=False)
    velocity = _field(msg, "velocity", names, allow_missing=allow_missing_velocity)
    effort = _field(msg, "effort", names, allow_missing=allow_missing_effort)
    assert position is not None
    return position, velocity, effort


def make_joint_state(
    stamp: Any,
    names: Sequence[str],
    position: np.ndarray | Sequence[float] | None = None,
    velocity: np.ndarray | Sequence[float] | None = None,
    effort: np.ndarray | Sequence[float] | None = None,
) -> JointState:
    """``sensor_msgs/JointState`` with ``stamp`` (Time or integer ns) and the given fields.

    Fields given as ``None`` stay empty (the JointState convention for "not
    measured"). Each given field must have one value per name.
    """
    msg = JointState()
    msg.header.stamp = _as_stamp(stamp)
    msg.name = list(names)
    for field, values in (("position", position), ("velocity", velocity), ("effort", effort)):
        if values is None:
            continue
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != (len(names),):
            raise ConversionError("count", f"{field} has {arr.size} values for {len(names)} joints")
        setattr(msg, field, _doubles(arr))
    return msg


def _doubles(values: np.ndarray) -> array.array:
    """float64 values as ``array.array('d')``: rclpy takes it without a per-element check."""
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).tobytes())


def fill_joint_state(
    msg: JointState,
    stamp_ns: int,
    position: np.ndarray,
    velocity: np.ndarray,
    effort: np.ndarray,
) -> JointState:
    """Refill a JointState made by :func:`make_joint_state` (names kept) for a new sample.

    The 1 kHz fast path: building a JointState costs tens of microseconds in
    rclpy, refilling one a few. Safe to reuse after ``publish`` (rclpy
    serialises the message inside ``publish``). Arrays must have one value per
    name (not checked here).
    """
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    msg.position = _doubles(position)
    msg.velocity = _doubles(velocity)
    msg.effort = _doubles(effort)
    return msg


def effort_array(
    msg: JointState,
    names: Sequence[str] = ACTIVE_JOINT_NAMES,
    limit: np.ndarray | None = None,
) -> np.ndarray:
    """The validated effort vector [N m] of an effort command, in the order of ``names``.

    An effort command names ``j4``..``j12`` and fills ``effort`` only (position
    and velocity are ignored). With ``limit`` ((len(names),) [N m], positive),
    any ``|effort_i| > limit_i`` is rejected: the plant never saturates a bad
    command silently.

    Raises:
        ConversionError: ``reason`` one of names, count, missing, nan, inf, limit.
    """
    _check_names(msg, names)
    return effort_values(msg.effort, names, limit)


def effort_values(
    values: Any,
    names: Sequence[str] = ACTIVE_JOINT_NAMES,
    limit: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`effort_array` of the values an effort command carries, without the message.

    For a caller that has the torques and no wire in between (the offline runner): the
    same checks and errors as on the decoded message, on a float64 copy (CDR carries
    doubles exactly, so the copy is what the plant node would decode).

    Raises:
        ConversionError: ``reason`` one of count, missing, nan, inf, limit.
    """
    effort = _values(np.array(values, dtype=np.float64), "effort", names, allow_missing=False)
    assert effort is not None
    if limit is not None:
        over = np.abs(effort) > np.asarray(limit, dtype=np.float64)
        if over.any():
            i = int(np.flatnonzero(over)[0])
            raise ConversionError(
                "limit",
                f"effort of joint '{names[i]}' is {effort[i]:.6g} N m, "
                f"beyond the limit {float(limit[i]):.6g} N m",
            )
    return effort


def make_pose_stamped(
    stamp: Any,
    frame_id: str,
    position: np.ndarray | Sequence[float],
    quaternion_xyzw: np.ndarray | Sequence[float],
) -> PoseStamped:
    """``geometry_msgs/PoseStamped`` from a position [m] and a unit quaternion (x, y, z, w)."""
    p = np.asarray(position, dtype=np.float64)
    q = np.asarray(quaternion_xyzw, dtype=np.float64)
    if p.shape != (3,) or q.shape != (4,):
        raise ConversionError("count", "pose needs a 3-vector and a 4-vector quaternion (xyzw)")
    msg = PoseStamped()
    msg.header.stamp = _as_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in q)
    return msg


def pose_arrays(msg: PoseStamped) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) [m] and quaternion (x, y, z, w) (4,) of a PoseStamped."""
    p, o = msg.pose.position, msg.pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])


def make_vector3_stamped(
    stamp: Any, frame_id: str, vector: np.ndarray | Sequence[float]
) -> Vector3Stamped:
    """``geometry_msgs/Vector3Stamped`` from a 3-vector."""
    v = np.asarray(vector, dtype=np.float64)
    if v.shape != (3,):
        raise ConversionError("count", f"vector has {v.size} values, expected 3")
    msg = Vector3Stamped()
    msg.header.stamp = _as_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = (float(x) for x in v)
    return msg


def vector3_array(msg: Vector3Stamped) -> np.ndarray:
    """The (3,) vector of a Vector3Stamped."""
    return np.array([msg.vector.x, msg.vector.y, msg.vector.z])


def make_status(values: np.ndarray | Sequence[float]) -> Float64MultiArray:
    """``std_msgs/Float64MultiArray`` of the controller status (layout: jem_msgs_py.status).

    One dimension labelled ``status`` so generic tools show the length.
    """
    arr = np.asarray(values, dtype=np.float64).ravel()
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="status", size=arr.size, stride=arr.size)]
    msg.data = arr.tolist()
    return msg


def status_array(msg: Float64MultiArray) -> np.ndarray:
    """The flat float64 array of a status message."""
    return np.asarray(msg.data, dtype=np.float64)
