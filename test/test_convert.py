"""jem_msgs_py.convert: message <-> numpy, stamps, validation of effort commands."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jem_msgs_py import status
from jem_msgs_py.convert import (
    ConversionError,
    dt_to_ns,
    effort_array,
    joint_state_arrays,
    make_joint_state,
    make_pose_stamped,
    make_status,
    make_vector3_stamped,
    ns_to_stamp,
    pose_arrays,
    stamp_to_ns,
    status_array,
    vector3_array,
)
from jem_msgs_py.topics import ACTIVE_JOINT_NAMES, JOINT_NAMES

LIMIT = np.full(9, 100.0)


@given(st.integers(min_value=0, max_value=2**62))
def test_stamp_round_trip_is_exact(ns: int) -> None:
    assert stamp_to_ns(ns_to_stamp(ns)) == ns


def test_step_stamps_do_not_drift() -> None:
    dt_ns = dt_to_ns(1e-3)
    assert dt_ns == 1_000_000
    stamp = ns_to_stamp(40_000 * dt_ns)  # 40 s of 1 ms steps
    assert (stamp.sec, stamp.nanosec) == (40, 0)
    assert stamp_to_ns(ns_to_stamp(12_345 * dt_ns)) == 12_345_000_000


def test_negative_time_is_refused() -> None:
    with pytest.raises(ConversionError):
        ns_to_stamp(-1)


def test_joint_state_round_trip_is_bitwise() -> None:
    rng = np.random.default_rng(1)
    q, v, e = rng.normal(size=(3, 12))
    msg = make_joint_state(ns_to_stamp(5), JOINT_NAMES, q, v, e)
    q2, v2, e2 = joint_state_arrays(msg, JOINT_NAMES)
    assert q2.tobytes() == q.tobytes() and v2.tobytes() == v.tobytes()
    assert e2.tobytes() == e.tobytes()
    assert stamp_to_ns(msg.header.stamp) == 5


def test_joint_state_accepts_integer_ns_stamp() -> None:
    msg = make_joint_state(3_000_000_001, JOINT_NAMES, np.zeros(12))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 1)


def test_missing_fields_are_errors_unless_allowed() -> None:
    msg = make_joint_state(0, JOINT_NAMES, np.zeros(12))
    with pytest.raises(ConversionError) as err:
        joint_state_arrays(msg, JOINT_NAMES)
    assert err.value.reason == "missing"
    q, v, e = joint_state_arrays(
        msg, JOINT_NAMES, allow_missing_velocity=True, allow_missing_effort=True
    )
    assert q.shape == (12,) and v is None and e is None


def test_wrong_names_order_and_lengths() -> None:
    names = list(JOINT_NAMES)
    names[0], names[1] = names[1], names[0]
    msg = make_joint_state(0, names, np.zeros(12), np.zeros(12), np.zeros(12))
    with pytest.raises(ConversionError, match="name\\[0\\] is 'j2'") as err:
        joint_state_arrays(msg, JOINT_NAMES)
    assert err.value.reason == "names"
    msg = make_joint_state(0, JOINT_NAMES, np.zeros(12), np.zeros(12), np.zeros(12))
    msg.velocity = [0.0] * 11
    with pytest.raises(ConversionError) as err:
        joint_state_arrays(msg, JOINT_NAMES)
    assert err.value.reason == "count"
    with pytest.raises(ConversionError):
        make_joint_state(0, JOINT_NAMES, np.zeros(11))


def test_effort_array_accepts_a_valid_command() -> None:
    tau = np.linspace(-99.0, 99.0, 9)
    msg = make_joint_state(7, ACTIVE_JOINT_NAMES, effort=tau)
    out = effort_array(msg, limit=LIMIT)
    assert out.dtype == np.float64 and out.tobytes() == tau.tobytes()
    # Exactly at the limit is allowed; the bound is |tau_i| <= limit_i.
    assert (
        effort_array(make_joint_state(0, ACTIVE_JOINT_NAMES, effort=-LIMIT), limit=LIMIT)[0] == -100
    )


@pytest.mark.parametrize(
    ("names", "effort", "reason"),
    [
        (ACTIVE_JOINT_NAMES, [math.nan] + [0.0] * 8, "nan"),
        (ACTIVE_JOINT_NAMES, [0.0] * 8 + [math.inf], "inf"),
        (ACTIVE_JOINT_NAMES, [0.0] * 4 + [-math.inf] + [0.0] * 4, "inf"),
        (("j3", *ACTIVE_JOINT_NAMES[1:]), [0.0] * 9, "names"),
        (ACTIVE_JOINT_NAMES[:8], [0.0] * 8, "count"),
        (ACTIVE_JOINT_NAMES, [0.0] * 8, "count"),
        (ACTIVE_JOINT_NAMES, [0.0] * 8 + [100.5], "limit"),
        (ACTIVE_JOINT_NAMES, None, "missing"),
    ],
)
def test_effort_array_rejects_junk(names, effort, reason) -> None:
    msg = make_joint_state(0, names, effort=None)
    msg.name = list(names)
    if effort is not None:
        msg.effort = [float(x) for x in effort]
    with pytest.raises(ConversionError) as err:
        effort_array(msg, limit=LIMIT)
    assert err.value.reason == reason
    assert "\n" not in str(err.value)


def test_pose_vector_and_status_messages() -> None:
    p, q = np.array([1.0, -2.0, 3.5]), np.array([0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)])
    pose = make_pose_stamped(ns_to_stamp(1), "jem_base", p, q)
    assert pose.header.frame_id == "jem_base"
    p2, q2 = pose_arrays(pose)
    assert p2.tobytes() == p.tobytes() and q2.tobytes() == q.tobytes()
    vec = make_vector3_stamped(2, "jem_base", [0.1, 0.2, 0.3])
    assert vector3_array(vec).tolist() == [0.1, 0.2, 0.3]
    values = np.arange(status.SIZE, dtype=float) / 3.0
    msg = make_status(values)
    assert msg.layout.dim[0].size == status.SIZE
    assert status_array(msg).tobytes() == values.tobytes()
    with pytest.raises(ConversionError):
        make_pose_stamped(0, "jem_base", p, q[:3])


def test_fill_joint_state_reuses_a_message_exactly() -> None:
    from jem_msgs_py.convert import fill_joint_state

    rng = np.random.default_rng(2)
    msg = make_joint_state(0, JOINT_NAMES)
    for k in (1, 2_000_000_123):
        q, v, e = rng.normal(size=(3, 12))
        fill_joint_state(msg, k, q, v, e)
        assert stamp_to_ns(msg.header.stamp) == k
        q2, v2, e2 = joint_state_arrays(msg, JOINT_NAMES)
        assert q2.tobytes() == q.tobytes() and v2.tobytes() == v.tobytes()
        assert e2.tobytes() == e.tobytes()
