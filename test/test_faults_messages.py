"""Bad messages on the subscribed topics the node tests do not already cover.

- controller (/jem/joint_states, /jem/motor_states): NaN, Inf, wrong lengths and
  names, duplicate and out-of-order stamps, and a 2 s burst of them at up to 10 kHz
  between valid states: every junk message is rejected and counted (log and
  /diagnostics ``rejected``), only the valid states are answered, in stamp
  order, and the node keeps running;
- HIL bridge (/jem/effort_command): NaN, Inf, wrong names and lengths, absurd
  values beyond the torque limit, unknown stamps: rejected by reason
  on /diagnostics, never sent to the target; the valid effort still is.

The plant's own cases (junk efforts by reason, a flood in realtime) are in
test_plant_node.py; see docs/reliability.md.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from helpers import start_bridge_to_socket
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_hil_bridge import SESSION, Diag, _commands, _state

from jem_description.model import Q0
from jem_msgs_py import qos, topics
from jem_msgs_py.convert import make_joint_state, stamp_to_ns
from jem_msgs_py.topics import ACTIVE_JOINT_NAMES, JOINT_NAMES

pytestmark = [pytest.mark.ros, pytest.mark.timeout(90)]

DT_NS = 1_000_000
CONTROLLER = "jem_controller"
BURST_S = 2.0  # [s] wall time of the junk burst
BURST_HZ = 10_000.0  # [Hz] upper bound of the burst rate


def _t(name: str) -> str:
    return f"{topics.DEFAULT_NAMESPACE}/{name}"


def _junk_states(stamp_ns: int) -> list[JointState]:
    """One of each kind of bad joint state, all stamped ``stamp_ns``."""
    q, v, e = Q0.copy(), np.zeros(12), np.zeros(12)
    nan_q = q.copy()
    nan_q[4] = math.nan
    inf_v = v.copy()
    inf_v[11] = -math.inf
    short = make_joint_state(stamp_ns, JOINT_NAMES[:11], q[:11], v[:11], e[:11])
    swapped = make_joint_state(stamp_ns, (*JOINT_NAMES[:3], "j5", "j4", *JOINT_NAMES[5:]), q, v, e)
    no_velocity = make_joint_state(stamp_ns, JOINT_NAMES, q, None, e)
    long_position = make_joint_state(stamp_ns, JOINT_NAMES, q, v, e)
    long_position.position = [*q.tolist(), 0.0]
    return [
        make_joint_state(stamp_ns, JOINT_NAMES, nan_q, v, e),
        make_joint_state(stamp_ns, JOINT_NAMES, q, inf_v, e),
        short,
        swapped,
        no_velocity,
        long_position,
    ]


def _controller_health(diagnostics: list[DiagnosticArray]) -> dict[str, str] | None:
    for arr in reversed(diagnostics):
        for s in arr.status:
            if s.name.startswith(CONTROLLER) and any(kv.key == "rejected" for kv in s.values):
                return {kv.key: kv.value for kv in s.values}
    return None


def test_controller_rejects_junk_states_and_bursts_and_answers_only_valid_ones(
    run_node, ros_peer, params_file
) -> None:
    # Every state answered in order (not only the newest): each one's verdict is checked.
    path = params_file(
        CONTROLLER,
        {"state_timeout_ms": 5000.0, "wait_for_subscribers": 1, "answer_states": "every"},
    )
    node = run_node("jem_controller", "--ros-args", "--params-file", str(path))
    joint = ros_peer.publisher(JointState, _t(topics.JOINT_STATES), qos.STATE_QOS)
    motor = ros_peer.publisher(JointState, _t(topics.MOTOR_STATES), qos.STATE_QOS)
    efforts = ros_peer.subscribe(JointState, _t(topics.EFFORT_COMMAND), qos.COMMAND_QOS)
    ros_peer.subscribe(JointState, _t(topics.EFFORT_COMMAND), qos.COMMAND_QOS)  # "the plant"
    out = qos.CONTROLLER_OUTPUT_QOS
    for msg_type, name in (
        (PoseStamped, topics.EE_POSE),
        (PoseStamped, topics.EE_POSE_DESIRED),
        (Vector3Stamped, topics.MOMENTUM),
        (Float64MultiArray, topics.STATUS),
    ):
        ros_peer.subscribe(msg_type, _t(name), out)
    diagnostics = ros_peer.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
    assert ros_peer.spin_until(
        lambda: joint.get_subscription_count() >= 1 and motor.get_subscription_count() >= 1, 20
    ), node.stderr()

    def valid(k: int) -> None:
        stamp = k * DT_NS
        q_motor = Q0.copy()
        motor.publish(make_joint_state(stamp, JOINT_NAMES, q_motor, np.zeros(12), np.zeros(12)))
        joint.publish(make_joint_state(stamp, JOINT_NAMES, Q0, np.zeros(12), np.zeros(12)))

    valid(0)
    assert ros_peer.spin_until(lambda: len(efforts) >= 1, 20), node.stderr()
    sent_junk = 0
    for k in (1, 2):
        for msg in _junk_states(k * DT_NS):
            joint.publish(msg)
            motor.publish(msg)
            sent_junk += 2
        valid(k)
    valid(2)  # a duplicate stamp
    valid(1)  # out of order
    assert ros_peer.spin_until(lambda: len(efforts) >= 3, 20), node.stderr()

    pre_burst = sent_junk
    # A bounded burst: junk at up to 10 kHz for 2 s, one valid state every 10 ms.
    junk = _junk_states(0)
    k = 3
    t0 = time.monotonic()
    i = 0
    while (now := time.monotonic()) - t0 < BURST_S:
        if i >= (now - t0) * BURST_HZ:
            ros_peer.executor.spin_once(timeout_sec=0.0)
            continue
        msg = junk[i % len(junk)]
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * DT_NS, 1_000_000_000)
        (joint if i % 2 else motor).publish(msg)
        sent_junk += 1
        i += 1
        if i % 100 == 0:
            valid(k)
            k += 1
    # After the burst, valid states at a moderate pace until the node answers again
    # (it first works off what it had queued), then ten more: each one answered.
    resume = k * DT_NS

    def answered_again() -> bool:
        nonlocal k
        valid(k)
        k += 1
        ros_peer.spin_for(0.05)
        return bool(efforts) and stamp_to_ns(efforts[-1].header.stamp) >= resume

    assert ros_peer.spin_until(answered_again, 60), (k, len(efforts), node.stderr()[-2000:])
    for _ in range(10):
        valid(k)
        k += 1
        ros_peer.spin_for(0.02)
    last = (k - 1) * DT_NS
    assert ros_peer.spin_until(
        lambda: bool(efforts) and stamp_to_ns(efforts[-1].header.stamp) == last, 30
    ), (
        k,
        len(efforts),
        str([stamp_to_ns(m.header.stamp) // DT_NS for m in efforts][-30:]),
        _controller_health(diagnostics),
    )
    ros_peer.spin_for(0.5)
    stamps = [stamp_to_ns(m.header.stamp) for m in efforts]
    # Only valid states are answered, each once, in stamp order. A burst beyond what the
    # node can take may overflow the 1000-deep reliable history (a valid state can then
    # be lost in transport), so the burst's valid states are not all required.
    assert stamps[:3] == [0, DT_NS, 2 * DT_NS]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert set(stamps) <= {j * DT_NS for j in range(k)}
    assert stamps[-10:] == [j * DT_NS for j in range(k - 10, k)]
    for msg in efforts:
        assert np.isfinite(np.array(msg.effort)).all() and len(msg.effort) == 9
    # Counted and reported: at least the junk sent before the burst, the duplicate and
    # the out-of-order stamp, and more during the burst.
    assert ros_peer.spin_until(
        lambda: (
            (h := _controller_health(diagnostics)) is not None and int(h["answered"]) == len(stamps)
        ),
        15,
    ), (_controller_health(diagnostics), len(stamps))
    rejected = int(_controller_health(diagnostics)["rejected"])
    assert pre_burst + 2 < rejected <= sent_junk + 2, (rejected, sent_junk)
    assert "rejected" in node.stderr() and "Traceback" not in node.stderr()
    assert node.alive()
    rc, _ = node.stop()
    assert rc == 0, node.stderr()


def test_bridge_rejects_bad_efforts_and_never_sends_them(run_node, ros_peer, params_file) -> None:
    bridge, target, port = start_bridge_to_socket(run_node, params_file, state_timeout_ms=5000.0)
    try:
        states = ros_peer.subscribe(JointState, _t(topics.JOINT_STATES), qos.STATE_QOS)
        diag = Diag(ros_peer)
        pub = ros_peer.publisher(JointState, _t(topics.EFFORT_COMMAND), qos.COMMAND_QOS)
        seq = 0

        def offer() -> bool:
            nonlocal seq
            seq += 1
            target.sendto(_state(seq, seq), ("127.0.0.1", port))
            ros_peer.spin_for(0.02)
            return bool(states)

        assert ros_peer.spin_until(offer, 20), bridge.stderr()
        first = stamp_to_ns(states[0].header.stamp)
        ros_peer.spin_for(0.2)
        _commands(target, 0.0)

        def effort(stamp, values, names=ACTIVE_JOINT_NAMES) -> None:
            msg = make_joint_state(stamp, names)
            msg.effort = [float(x) for x in values]
            pub.publish(msg)

        nine = [0.5] * 9
        effort(first, [math.nan, *nine[1:]])
        effort(first, [*nine[:8], math.inf])
        effort(first, nine, names=("j3", *ACTIVE_JOINT_NAMES[1:]))
        effort(first, nine[:8], names=ACTIVE_JOINT_NAMES[:8])
        effort(first, [*nine[:8], 1e12])  # absurd: beyond the torque limit
        effort(first, [])
        effort(first + 123, nine)  # answers no published state
        assert ros_peer.spin_until(
            lambda: all(
                int(diag.value(f"rejected_{r}") or 0) >= 1
                for r in ("nan", "inf", "names", "count", "limit", "missing", "stamp")
            ),
            15,
        ), (diag.last(), bridge.stderr())
        assert _commands(target, 0.3) == []  # none of them reached the target
        effort(first, nine)  # the valid answer
        got: list = []
        assert ros_peer.spin_until(lambda: bool(got.extend(_commands(target, 0.01)) or got), 15)
        assert len(got) == 1 and got[0].state_time_ns == first and got[0].session == SESSION
        np.testing.assert_array_equal(got[0].tau, np.full(9, 0.5))
        assert bridge.alive() and "Traceback" not in bridge.stderr()
        rc, _ = bridge.stop()
        assert rc == 0, bridge.stderr()
    finally:
        target.close()
