"""Property-based fuzz of the message-to-numpy conversions and the parameter validator.

Every node's input path goes through ``convert.joint_state_arrays`` (the
controller's states), ``convert.effort_array`` (the plant's and the bridge's
efforts), the stamp conversions and ``params.validate_value``. For any input,
each either returns values that satisfy the wire contract (right shape, float64,
finite, within the limit, exact stamps) or raises its own one-line error with a
known reason: never another exception, never a silently repaired value.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import JointState

from jem_msgs_py.convert import (
    NS_PER_S,
    ConversionError,
    effort_array,
    joint_state_arrays,
    make_joint_state,
    ns_to_stamp,
    stamp_to_ns,
)
from jem_msgs_py.params import ParamError, ParamSpec, validate_value
from jem_msgs_py.topics import ACTIVE_JOINT_NAMES, JOINT_NAMES

REASONS = {"names", "count", "missing", "nan", "inf", "limit", "stamp"}
FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])

doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)
# Names: mostly the contract's, sometimes shuffled, truncated, extended or foreign.
joint_name = st.sampled_from([*JOINT_NAMES, "j0", "j13", "", "J4", "j4 "])


def _names(base: tuple[str, ...]) -> st.SearchStrategy[list[str]]:
    return st.one_of(
        st.just(list(base)),
        st.permutations(list(base)),
        st.lists(joint_name, max_size=len(base) + 2),
    )


def _values(n: int) -> st.SearchStrategy[list[float]]:
    """Mostly n values, sometimes a wrong count or none."""
    return st.one_of(
        st.lists(doubles, min_size=n, max_size=n),
        st.lists(doubles, max_size=n + 3),
    )


def _joint_state(names: list[str], position, velocity, effort) -> JointState:
    msg = JointState()
    msg.name = names
    msg.position = position
    msg.velocity = velocity
    msg.effort = effort
    return msg


@FUZZ
@given(
    names=_names(JOINT_NAMES),
    position=_values(12),
    velocity=_values(12),
    effort=_values(12),
    allow_v=st.booleans(),
    allow_e=st.booleans(),
)
def test_joint_state_arrays_returns_valid_arrays_or_a_tagged_error(
    names, position, velocity, effort, allow_v, allow_e
) -> None:
    msg = _joint_state(names, position, velocity, effort)
    try:
        q, v, e = joint_state_arrays(
            msg, JOINT_NAMES, allow_missing_velocity=allow_v, allow_missing_effort=allow_e
        )
    except ConversionError as exc:
        assert exc.reason in REASONS
        assert "\n" not in str(exc) and str(exc)
        # The error is justified: the message really breaks the contract.
        ok_names = list(names) == list(JOINT_NAMES)
        fields = [position] + ([velocity] if velocity or not allow_v else [])
        fields += [effort] if effort or not allow_e else []
        all_ok = all(len(f) == 12 and all(math.isfinite(x) for x in f) for f in fields)
        assert not (ok_names and all_ok), (exc.reason, str(exc))
        return
    assert list(names) == list(JOINT_NAMES)
    for got, sent, allowed in ((q, position, False), (v, velocity, allow_v), (e, effort, allow_e)):
        if got is None:
            assert allowed and len(sent) == 0
            continue
        assert got.dtype == np.float64 and got.shape == (12,)
        assert np.isfinite(got).all()
        assert np.array_equal(got, np.array(sent, dtype=np.float64))  # never repaired


@FUZZ
@given(
    names=_names(ACTIVE_JOINT_NAMES),
    effort=_values(9),
    limit=st.one_of(
        st.none(), st.lists(st.floats(1e-3, 1e4), min_size=9, max_size=9).map(np.array)
    ),
)
def test_effort_array_returns_a_valid_command_or_a_tagged_error(names, effort, limit) -> None:
    msg = _joint_state(names, [], [], effort)
    try:
        tau = effort_array(msg, ACTIVE_JOINT_NAMES, limit)
    except ConversionError as exc:
        assert exc.reason in REASONS - {"stamp"}
        assert "\n" not in str(exc) and str(exc)
        within = limit is None or all(abs(x) <= lim for x, lim in zip(effort, limit, strict=False))
        valid = (
            list(names) == list(ACTIVE_JOINT_NAMES)
            and len(effort) == 9
            and all(math.isfinite(x) for x in effort)
            and within
        )
        assert not valid, (exc.reason, str(exc))
        return
    assert list(names) == list(ACTIVE_JOINT_NAMES)
    assert tau.dtype == np.float64 and tau.shape == (9,) and np.isfinite(tau).all()
    assert np.array_equal(tau, np.array(effort, dtype=np.float64))
    if limit is not None:
        assert (np.abs(tau) <= limit).all()  # never saturated silently: refused instead


@FUZZ
@given(ns=st.integers(min_value=-(2**70), max_value=2**70))
def test_stamp_conversions_are_exact_or_refused(ns: int) -> None:
    try:
        stamp = ns_to_stamp(ns)
    except ConversionError as exc:
        assert ns < 0 and exc.reason == "stamp"
        return
    except (ValueError, OverflowError, AssertionError) as exc:
        # Beyond int32 seconds (year 2038+) the ROS Time type itself refuses the value.
        assert ns // NS_PER_S >= 2**31, exc
        return
    assert 0 <= stamp.nanosec < NS_PER_S
    assert stamp_to_ns(stamp) == ns
    # make_joint_state takes the same integer and stores the same stamp.
    msg = make_joint_state(ns, ACTIVE_JOINT_NAMES)
    assert stamp_to_ns(msg.header.stamp) == ns


@FUZZ
@given(sec=st.integers(0, 2**31 - 1), nanosec=st.integers(0, NS_PER_S - 1))
def test_stamp_to_ns_is_monotone_in_the_stamp(sec: int, nanosec: int) -> None:
    ns = stamp_to_ns(Time(sec=sec, nanosec=nanosec))
    assert ns == sec * NS_PER_S + nanosec
    assert ns_to_stamp(ns) == Time(sec=sec, nanosec=nanosec)


SPECS = [
    ParamSpec("dt", "double", 0.001, "step [s]", range=(1e-5, 0.01)),
    ParamSpec("depth", "integer", 10, "queue depth", range=(1, 10000)),
    ParamSpec("flag", "bool", False, "a switch"),
    ParamSpec("mode", "string", "lockstep", "mode", choices=("lockstep", "realtime")),
    ParamSpec("k", "double_array", [1.0, 2.0, 3.0], "gains", range=(0.0, 1e4), length=3),
    ParamSpec("ids", "integer_array", [1, 2], "ids", range=(0, 100)),
    ParamSpec("topics", "string_array", ["/a"], "topics"),
]

anything = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(2**70), 2**70),
        doubles,
        st.text(max_size=12),
        st.sampled_from(["lockstep", "realtime", "/a"]),
    ),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=8,
)


def _in_range(spec: ParamSpec, x: float) -> bool:
    return spec.range is None or spec.range[0] <= x <= spec.range[1]


@pytest.mark.parametrize("spec", SPECS, ids=[s.type for s in SPECS])
@FUZZ
@given(value=anything)
def test_validate_value_accepts_only_what_the_spec_allows(spec: ParamSpec, value) -> None:
    try:
        got = validate_value(spec, value)
    except ParamError as exc:
        text = str(exc)
        assert "\n" not in text and f"'{spec.name}'" in text, text  # names the parameter
        return
    # Accepted: the canonical type, and every constraint holds.
    if spec.type == "double":
        assert type(got) is float and math.isfinite(got) and _in_range(spec, got)
        assert not isinstance(value, bool)
    elif spec.type == "integer":
        assert type(got) is int and _in_range(spec, got) and not isinstance(value, bool)
    elif spec.type == "bool":
        assert got is value
    elif spec.type == "string":
        assert isinstance(got, str) and (spec.choices is None or got in spec.choices)
    elif spec.type == "string_array":
        assert isinstance(got, tuple) and all(isinstance(s, str) for s in got)
    else:
        assert isinstance(got, np.ndarray)
        assert got.dtype == (np.float64 if spec.type == "double_array" else np.int64)
        assert np.isfinite(got).all() and all(_in_range(spec, float(x)) for x in got)
        assert not any(isinstance(x, bool) for x in value)
        if spec.length is not None:
            assert got.shape == (spec.length,)
