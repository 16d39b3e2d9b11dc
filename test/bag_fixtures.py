"""Shared pieces of the bag tests: a 1 kHz publisher of the wire-contract types."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from jem_msgs_py import qos

JOINTS = [f"j{i}" for i in range(1, 13)]
DT_NS = 1_000_000  # [ns] 1 kHz

# topic -> (class, QoS) of what the publisher sends
PUBLISHED = {
    "/clock": (Clock, qos.CLOCK_QOS),
    "/jem/joint_states": (JointState, qos.STATE_QOS),
    "/jem/controller/ee_pose": (PoseStamped, qos.CONTROLLER_OUTPUT_QOS),
    "/jem/controller/status": (Float64MultiArray, qos.CONTROLLER_OUTPUT_QOS),
    "/jem/controller/mode": (String, qos.MODE_QOS),
    # Not the contract's DIAGNOSTICS_QOS (depth 10): at 100 Hz a writer with 10 samples of
    # history overwrites unacknowledged ones whenever a subscriber lags 0.1 s, which a
    # loaded host does; the test is about the recorder, so the publisher keeps 1 s.
    "/diagnostics": (DiagnosticArray, qos.stream_qos()),
}
MODE_STEPS = (0, 400, 900)  # steps at which the mode changes (step 0 before recording starts)


def stamp(k: int) -> Time:
    ns = k * DT_NS
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def messages_at(k: int) -> dict[str, Any]:
    """The messages of step k (every value a function of k, so a test can rebuild them)."""
    out: dict[str, Any] = {"/clock": Clock(clock=stamp(k))}
    js = JointState()
    js.header.stamp = stamp(k)
    js.name = JOINTS
    js.position = [0.001 * k + 0.1 * i for i in range(12)]
    js.velocity = [1e-3 * i for i in range(12)]
    js.effort = [float(k % 7 - i) for i in range(12)]
    out["/jem/joint_states"] = js
    pose = PoseStamped()
    pose.header.stamp = stamp(k)
    pose.header.frame_id = "jem_base"
    pose.pose.position.z = 1e-4 * k
    pose.pose.orientation.w = 1.0
    out["/jem/controller/ee_pose"] = pose
    out["/jem/controller/status"] = Float64MultiArray(data=[1.0, 0.5 + 1e-4 * k, float(k)])
    if k % 10 == 0:
        status = DiagnosticStatus(level=b"\x00", name="jem_test", message=f"step {k}")
        status.values = [KeyValue(key="k", value=str(k))]
        diag = DiagnosticArray(status=[status])
        diag.header.stamp = stamp(k)
        out["/diagnostics"] = diag
    if k in MODE_STEPS:
        out["/jem/controller/mode"] = String(data=["rmc", "vsc", "mcc"][MODE_STEPS.index(k)])
    return out


@dataclass
class Published:
    """What the publisher sent, per topic, in order."""

    by_topic: dict[str, list[Any]] = field(default_factory=dict)

    def count(self, topic: str) -> int:
        return len(self.by_topic.get(topic, []))


def publish_run(peer: Any, steps: int, wait_subscribers: float = 15.0) -> Published:
    """Publish ``steps`` steps at ~1 kHz once every topic has a subscriber (the recorder)."""
    pubs = {t: peer.publisher(cls, t, profile) for t, (cls, profile) in PUBLISHED.items()}
    sent = Published({t: [] for t in PUBLISHED})
    # Step 0's mode goes out before anyone listens: only transient local can deliver it.
    first = messages_at(0)
    pubs["/jem/controller/mode"].publish(first["/jem/controller/mode"])
    sent.by_topic["/jem/controller/mode"].append(first["/jem/controller/mode"])
    deadline = time.monotonic() + wait_subscribers
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() >= 1 for p in pubs.values()):
            break
        peer.spin_for(0.05)
    else:
        raise AssertionError("the recorder did not subscribe every topic in time")
    peer.spin_for(0.3)  # let the reliable readers match the writers on both sides
    t0 = time.monotonic()
    for k in range(steps):
        for topic, msg in messages_at(k).items():
            if topic == "/jem/controller/mode" and k == 0:
                continue
            pubs[topic].publish(msg)
            sent.by_topic[topic].append(msg)
        delay = t0 + (k + 1) * 1e-3 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    peer.spin_for(0.5)  # reliable resends of the tail
    return sent
