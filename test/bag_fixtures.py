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


def publish_run(
    peer: Any,
    steps: int,
    wait_subscribers: float = 15.0,
    at_step: Any = None,
    wait_acked: bool = True,
) -> Published:
    """Publish ``steps`` steps at ~1 kHz once every topic has a subscriber (the recorder).

    ``at_step(k)``, when given, is called after step k is published. With
    ``wait_acked`` it returns once the subscribers acknowledged every sample.
    """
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
        if at_step is not None:
            at_step(k)
        delay = t0 + (k + 1) * 1e-3 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    # Every sample acknowledged by the reliable readers (the recorder) before the
    # caller stops them: a loaded host can hold the tail back for longer than any
    # fixed wait, and Fast DDS resends it only on the next heartbeat.
    from rclpy.duration import Duration

    if not wait_acked:  # e.g. the subscriber was killed
        peer.spin_for(0.5)
        return sent
    for topic, pub in pubs.items():
        if not pub.wait_for_all_acked(Duration(seconds=30)):
            raise AssertionError(f"{topic}: the subscribers did not acknowledge every sample")
    return sent


def write_run_bag(
    parent: Any, name: str, steps: int = 400, amplitude: float = 0.01, chunk_size: int = 1 << 20
) -> Any:
    """An offline bag shaped like a lockstep run (plant + controller topics, 1 kHz).

    Known signals, so a test can check what is read back: deflection of joint 2 is
    ``amplitude * sin(2 pi t)`` [rad], of joint 3 ``-amplitude * t``; det A = 1 - t;
    measure = 2 - t; ee z = 0.1 t; position error 1e-4 t; orientation error 2e-4 t;
    momentum z = 0.5 t; status is published on every step.
    """
    import math

    from geometry_msgs.msg import Vector3Stamped

    from jem_msgs_py import status as st
    from jem_msgs_py.bag import BagWriter

    topics = {
        "/clock": ("rosgraph_msgs/msg/Clock", qos.CLOCK_QOS),
        "/jem/joint_states": ("sensor_msgs/msg/JointState", qos.STATE_QOS),
        "/jem/motor_states": ("sensor_msgs/msg/JointState", qos.STATE_QOS),
        "/jem/controller/ee_pose": ("geometry_msgs/msg/PoseStamped", qos.CONTROLLER_OUTPUT_QOS),
        "/jem/controller/momentum": (
            "geometry_msgs/msg/Vector3Stamped",
            qos.CONTROLLER_OUTPUT_QOS,
        ),
        "/jem/controller/status": ("std_msgs/msg/Float64MultiArray", qos.CONTROLLER_OUTPUT_QOS),
        "/jem/controller/mode": ("std_msgs/msg/String", qos.MODE_QOS),
    }
    q0 = [0.1 * i for i in range(12)]
    with BagWriter(parent, name, chunk_size=chunk_size) as writer:
        for topic, (msg_type, profile) in topics.items():
            writer.add_topic(topic, msg_type, profile)
        writer.write_message("/jem/controller/mode", String(data="vsc"), 0)
        for k in range(steps):
            t = k * 1e-3
            ns = k * DT_NS
            writer.write_message("/clock", Clock(clock=stamp(k)), ns)
            motor = JointState(name=JOINTS, position=list(q0))
            motor.header.stamp = stamp(k)
            out = JointState(name=JOINTS, position=list(q0))
            out.header.stamp = stamp(k)
            out.position[1] += amplitude * math.sin(2 * math.pi * t)
            out.position[2] += -amplitude * t
            writer.write_message("/jem/motor_states", motor, ns)
            writer.write_message("/jem/joint_states", out, ns)
            pose = PoseStamped()
            pose.header.stamp = stamp(k)
            pose.pose.position.z = 0.1 * t
            pose.pose.orientation.w = 1.0
            writer.write_message("/jem/controller/ee_pose", pose, ns)
            mom = Vector3Stamped()
            mom.header.stamp = stamp(k)
            mom.vector.z = 0.5 * t
            writer.write_message("/jem/controller/momentum", mom, ns)
            data = [0.0] * st.SIZE
            data[st.MODE] = 1.0
            data[st.MEASURE] = 2.0 - t
            data[st.DET_A] = 1.0 - t
            data[st.EE_POS_ERROR] = 1e-4 * t
            data[st.EE_ORI_ERROR] = 2e-4 * t
            data[st.SIM_TIME] = t
            writer.write_message("/jem/controller/status", Float64MultiArray(data=data), ns)
    return writer.bag_dir
