"""The CDR encoder (jem_msgs_py.cdr, cdr_batch) against rclpy.serialization, byte for byte.

rclpy leaves alignment padding and the tail of its size estimate uninitialised, so
those bytes are compared as "carry nothing": our encoder writes them as zero, and
setting them to 0xFF changes nothing rclpy decodes. Every other byte and the length
must be rclpy's.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovariance, Vector3Stamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from jem_msgs_py import cdr
from jem_msgs_py.cdr_batch import CdrBatch
from jem_msgs_py.convert import make_joint_state, make_pose_stamped, make_status

FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Any double, NaN and infinities included; strings without NUL (a C string ends there)
# and without lone surrogates (not UTF-8).
doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)
texts = st.text(
    st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=9
)
double_lists = st.lists(doubles, max_size=13)
stamps = st.builds(Time, sec=st.integers(-(2**31), 2**31 - 1), nanosec=st.integers(0, 2**32 - 1))


def _header(msg, stamp: Time, frame: str):
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    return msg


@st.composite
def joint_states(draw) -> JointState:
    msg = JointState(
        name=draw(st.lists(texts, max_size=13)),
        position=draw(double_lists),
        velocity=draw(double_lists),
        effort=draw(double_lists),
    )
    return _header(msg, draw(stamps), draw(texts))


@st.composite
def poses(draw) -> PoseStamped:
    msg = PoseStamped()
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = draw(st.lists(doubles, min_size=7, max_size=7))
    return _header(msg, draw(stamps), draw(texts))


@st.composite
def vectors(draw) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.vector.x, msg.vector.y, msg.vector.z = draw(st.lists(doubles, min_size=3, max_size=3))
    return _header(msg, draw(stamps), draw(texts))


@st.composite
def multi_arrays(draw) -> Float64MultiArray:
    msg = Float64MultiArray(data=draw(double_lists))
    u32 = st.integers(0, 2**32 - 1)
    msg.layout.dim = [
        MultiArrayDimension(label=draw(texts), size=draw(u32), stride=draw(u32))
        for _ in range(draw(st.integers(0, 3)))
    ]
    msg.layout.data_offset = draw(u32)
    return msg


@st.composite
def diagnostics(draw) -> DiagnosticArray:
    statuses = [
        DiagnosticStatus(
            level=bytes([draw(st.integers(0, 255))]),
            name=draw(texts),
            message=draw(texts),
            hardware_id=draw(texts),
            values=[
                KeyValue(key=draw(texts), value=draw(texts)) for _ in range(draw(st.integers(0, 2)))
            ],
        )
        for _ in range(draw(st.integers(0, 2)))
    ]
    return _header(DiagnosticArray(status=statuses), draw(stamps), draw(texts))


messages = st.one_of(
    joint_states(),
    poses(),
    vectors(),
    multi_arrays(),
    diagnostics(),
    st.builds(Clock, clock=stamps),
    st.builds(String, data=texts),
)


def assert_like_rclpy(msg) -> bytes:
    """Our bytes: rclpy's length and defined bytes, zero elsewhere, and those carry nothing."""
    ours = cdr.serialize(msg)
    theirs = serialize_message(msg)
    assert len(ours) == len(theirs)
    mask = cdr.padding_mask(msg)
    a, b = np.frombuffer(ours, np.uint8), np.frombuffer(theirs, np.uint8)
    assert np.array_equal(a[~mask], b[~mask]), (ours.hex(" "), theirs.hex(" "))
    assert not a[mask].any()
    # The masked bytes hold no value: filled with 0xFF they decode to the same message.
    dirty = a.copy()
    dirty[mask] = 0xFF
    again = deserialize_message(dirty.tobytes(), type(msg))
    assert cdr.serialize(again) == ours
    return ours


@FUZZ
@given(messages)
def test_random_messages_encode_as_rclpy(msg) -> None:
    assert_like_rclpy(msg)


@pytest.mark.parametrize(
    "msg",
    [
        JointState(),  # every sequence empty: rclpy's size estimate pads each
        JointState(name=["a"], position=[1.0]),  # empty ones after a full one
        make_joint_state(0, ["j4", "j5"], effort=[math.nan, -math.inf]),  # the effort command
        JointState(name=["ä", "ß€"], velocity=[0.0, -0.0]),
        make_status([]),
        Float64MultiArray(),
        PoseWithCovariance(),  # a fixed array (double[36])
        String(),
        DiagnosticArray(),
    ],
)
def test_edge_cases_encode_as_rclpy(msg) -> None:
    assert_like_rclpy(msg)


def test_nan_payloads_survive() -> None:
    quiet = struct.unpack("<d", struct.pack("<Q", 0x7FF8_0000_DEAD_BEEF))[0]
    data = assert_like_rclpy(Float64MultiArray(data=[quiet, -math.nan]))
    assert struct.pack("<d", quiet) in data


def test_unhandled_types_are_refused() -> None:
    class Odd:  # a generated message with a wstring field has this shape
        def get_fields_and_field_types(self) -> dict[str, str]:
            return {"w": "wstring"}

        w = "x"

    with pytest.raises(cdr.CdrError, match="wstring"):
        cdr.serialize(Odd())


# -- fixed layouts and batches --------------------------------------------------------------


def _fill_joint_state(msg: JointState, ns: int, p, v, e) -> JointState:
    msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    msg.position, msg.velocity, msg.effort = list(p), list(v), list(e)
    return msg


vectors12 = st.lists(doubles, min_size=12, max_size=12)
stamp_ns = st.integers(0, (2**31 - 1) * 1_000_000_000 + 999_999_998)  # +1 still fits


@FUZZ
@given(stamp_ns, vectors12, vectors12, vectors12)
def test_layout_writes_only_the_numbers(ns: int, p, v, e) -> None:
    names = [f"j{i}" for i in range(1, 13)]
    proto = make_joint_state(0, names, np.zeros(12), np.zeros(12), np.zeros(12))
    layout = cdr.FixedLayout(proto, ["header.stamp", "position", "velocity", "effort"])
    assert [s.kind for s in layout.slots] == ["time", "float64", "float64", "float64"]
    got = layout.encode(ns, p, v, e)
    expected = _fill_joint_state(proto, ns, p, v, e)
    assert got == cdr.serialize(expected)
    assert_like_rclpy(expected)


@FUZZ
@given(stamp_ns, st.lists(doubles, min_size=3 + 4 + 3 + 4 + 3 + 9 + 5, max_size=31))
def test_batch_equals_one_layout_per_message(ns: int, values: list[float]) -> None:
    zero3, quat = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    pose = ["header.stamp", "pose.position", "pose.orientation"]
    layouts = [
        cdr.FixedLayout(Clock(), ["clock"]),
        cdr.FixedLayout(make_pose_stamped(0, "jem_base", zero3, quat), pose),
        cdr.FixedLayout(make_pose_stamped(0, "b", zero3, quat), pose),
        cdr.FixedLayout(Vector3Stamped(), ["header.stamp", "vector"]),
        cdr.FixedLayout(make_joint_state(0, ["j4"] * 9, effort=np.zeros(9)), ["effort"]),
        cdr.FixedLayout(make_status(np.zeros(5)), ["data"]),
    ]
    batch = CdrBatch(layouts)
    it = iter(values)
    floats = [
        [np.array([next(it) for _ in range(s.count)]) for s in lay.float_slots] for lay in layouts
    ]
    got = batch.encode(ns, floats)
    for layout, per_message, data in zip(layouts, floats, got, strict=True):
        parts = iter(per_message)
        args = [ns if s.kind == "time" else next(parts) for s in layout.slots]
        assert data == layout.encode(*args)
    # Lists and float32 are converted; the bytes are those of their float64 values.
    as_lists = [[list(map(float, a)) for a in per_message] for per_message in floats]
    assert batch.encode(ns, as_lists) == got


def test_layout_misuse_is_refused() -> None:
    with pytest.raises(cdr.CdrError, match="empty one"):
        cdr.FixedLayout(JointState(), ["position"])  # no length to fix
    with pytest.raises(cdr.CdrError, match="not a Time nor consecutive doubles"):
        cdr.FixedLayout(make_status(np.zeros(2)), ["layout"])
    with pytest.raises(cdr.CdrError, match="message order"):
        cdr.FixedLayout(Vector3Stamped(), ["vector", "header.stamp"])
    layout = cdr.FixedLayout(Vector3Stamped(), ["header.stamp", "vector"])
    with pytest.raises(cdr.CdrError, match="2 values for 3"):
        layout.encode(0, [1.0, 2.0])
    with pytest.raises(cdr.CdrError, match="more slots"):
        layout.pack(cdr.pack_stamp(0), [])
    with pytest.raises(cdr.CdrError, match="fewer slots"):
        layout.pack(cdr.pack_stamp(0), [np.zeros(3), np.zeros(3)])
    batch = CdrBatch([layout])
    with pytest.raises(cdr.CdrError, match="messages"):
        batch.encode(0, [])
    with pytest.raises(cdr.CdrError, match="int32"):
        batch.encode(2**31 * 1_000_000_000, [[np.zeros(3)]])
