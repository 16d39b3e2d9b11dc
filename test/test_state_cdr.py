"""JointStateBytes reads the plant's states from their bytes exactly as the message checks
would, and hands everything else back (None) to those checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from jem_msgs_py import topics
from jem_msgs_py.convert import fill_joint_state, joint_state_arrays, make_joint_state
from jem_msgs_py.state_cdr import JointStateBytes

NAMES = topics.JOINT_NAMES


def _state(stamp_ns: int = 7_123_456_789, seed: int = 1, **fields):
    rng = np.random.default_rng(seed)
    values = {f: rng.normal(size=12) for f in ("position", "velocity", "effort")}
    values.update(fields)
    return make_joint_state(stamp_ns, NAMES, **values)


def test_reads_the_plants_states_bit_for_bit() -> None:
    reader = JointStateBytes(NAMES)
    plant_msg = make_joint_state(0, NAMES)  # refilled like the plant node's
    for k in range(20):
        src = _state(stamp_ns=k * 1_000_000 + 5 * 10**9, seed=k)
        fill_joint_state(
            plant_msg,
            k * 1_000_000 + 5 * 10**9,
            *(np.array(getattr(src, f)) for f in ("position", "velocity", "effort")),
        )
        got = reader.read(serialize_message(plant_msg))
        assert got is not None, k
        stamp, q, v, e = got
        q_ref, v_ref, e_ref = joint_state_arrays(plant_msg, NAMES)
        assert stamp == k * 1_000_000 + 5 * 10**9
        for a, b in ((q, q_ref), (v, v_ref), (e, e_ref)):
            assert a.dtype == np.float64 and a.flags.writeable and np.array_equal(a, b)


@pytest.mark.parametrize(
    "change",
    [
        lambda m: setattr(m.header, "frame_id", "x"),
        lambda m: setattr(m, "name", list(NAMES[::-1])),
        lambda m: setattr(m, "name", [*NAMES[:11], "j13"]),
        lambda m: setattr(m, "name", list(NAMES[:11])),
        lambda m: setattr(m, "velocity", []),
        lambda m: setattr(m, "effort", [0.0] * 13),
        lambda m: m.position.__setitem__(3, math.nan),
        lambda m: m.velocity.__setitem__(0, math.inf),
        lambda m: m.effort.__setitem__(11, -math.inf),
    ],
)
def test_anything_else_goes_back_to_the_message_checks(change) -> None:
    msg = _state()
    assert JointStateBytes(NAMES).read(serialize_message(msg)) is not None
    change(msg)
    assert JointStateBytes(NAMES).read(serialize_message(msg)) is None
