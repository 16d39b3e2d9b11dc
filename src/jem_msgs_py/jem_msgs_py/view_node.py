"""``jem_view``: the arm and the controller's state live in the Foxglove app.

A Foxglove WebSocket server (foxglove-sdk, protocol ``foxglove.websocket.v1``) fed from
the ROS graph: it subscribes to the suite's topics (raw CDR, polled as the recorder does)
and serves them on channels of the same names, types (``ros2msg`` schemas, the complete
definitions rosbag2 writes) and encoding (``cdr``), so Foxglove decodes them as it
decodes a bag. Besides the graph's topics it serves what the bags carry and no node
publishes (``jem_msgs_py.transforms``): ``/robot_description`` (the URDF), ``/tf_static``
and ``/tf`` computed from the output-side joint states. It works the same while a
scenario runs (``jem_sim run``) and while ``jem_replay`` plays a bag back.

Rates: the 1 kHz streams (joint states and their ``/tf``, motor states, status) are
forwarded at most ``rate_hz`` (wall clock, per topic): a browser draws 60 frames a
second. The latched messages (robot description, ``/tf_static``, the last mode) are
served again every second, so a client that connects later gets them.

Log time of a served message: its header stamp (sim time in lockstep), else the newest
stamp seen.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from jem_msgs_py import qos as wire_qos
from jem_msgs_py import stop
from jem_msgs_py import topics as wire
from jem_msgs_py import transforms as tf
from jem_msgs_py.bag import schemas
from jem_msgs_py.bag.sink import cdr_stamp_ns, is_stamped_type
from jem_msgs_py.params import ParamError, ParamSpec, declare_parameters, node_main
from jem_msgs_py.state_cdr import JointStateBytes
from jem_msgs_py.take import take_pending

POLL_S = 0.005  # [s] sleep after a pass that took nothing
LATCHED_EVERY_S = 1.0  # [s] the robot description, /tf_static and the mode again

# Relative names of the served graph topics: type, QoS, throttled to rate_hz.
SERVED: tuple[tuple[str, str, Any, bool], ...] = (
    (wire.JOINT_STATES, "sensor_msgs/msg/JointState", wire_qos.STATE_QOS, True),
    (wire.MOTOR_STATES, "sensor_msgs/msg/JointState", wire_qos.STATE_QOS, True),
    (wire.STATUS, "std_msgs/msg/Float64MultiArray", wire_qos.CONTROLLER_OUTPUT_QOS, True),
    (wire.EE_POSE, "geometry_msgs/msg/PoseStamped", wire_qos.CONTROLLER_OUTPUT_QOS, False),
    (wire.EE_POSE_DESIRED, "geometry_msgs/msg/PoseStamped", wire_qos.CONTROLLER_OUTPUT_QOS, False),
    (wire.MOMENTUM, "geometry_msgs/msg/Vector3Stamped", wire_qos.CONTROLLER_OUTPUT_QOS, False),
    (wire.MODE, "std_msgs/msg/String", wire_qos.MODE_QOS, False),
    (wire.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", wire_qos.DIAGNOSTICS_QOS, False),
)

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "address",
        "string",
        "127.0.0.1",
        "address the WebSocket server listens on (loopback by default; 0.0.0.0: every "
        "interface, then anyone on the network can watch)",
    ),
    ParamSpec(
        "port", "integer", 8765, "TCP port of the server (0: any free port)", range=(0, 65535)
    ),
    ParamSpec(
        "rate_hz",
        "double",
        50.0,
        "most messages a second forwarded per 1 kHz topic (joint states and /tf, motor "
        "states, status) [Hz]",
        range=(1.0, 1000.0),
    ),
    ParamSpec(
        "urdf_path",
        "string",
        "",
        "URDF of the arm: file or package:// URI (empty: the default model)",
    ),
)

DESCRIPTION = (
    "Serve the arm (robot description, transforms), joint states, status and mode to the "
    "Foxglove app over a WebSocket, live from the graph or from jem_replay."
)


class LiveView:
    """Graph messages in, Foxglove channels out (no ROS here: testable alone).

    ``context``: the foxglove ``Context`` the server serves; ``names``: fully
    qualified topic -> (type, throttled).
    """

    def __init__(
        self,
        context: Any,
        names: dict[str, tuple[str, bool]],
        urdf: str,
        rate_hz: float,
        clock: Any = time.monotonic,
    ) -> None:
        import foxglove

        def channel(topic: str, msg_type: str) -> Any:
            schema = foxglove.Schema(
                name=schemas.normalize_type(msg_type),
                encoding=schemas.SCHEMA_ENCODING,
                data=schemas.full_definition(msg_type).encode("utf-8"),
            )
            return foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=context)

        self.arm = tf.ArmTransforms(urdf, wire.JOINT_NAMES)
        self._channels = {name: channel(name, t) for name, (t, _) in names.items()}
        self._stamped = {name: is_stamped_type(t) for name, (t, _) in names.items()}
        self._throttled = {name for name, (_, thr) in names.items() if thr}
        for name, (msg_type, _) in tf.bag_topics().items():
            self._channels[name] = channel(name, msg_type)
        self._period_s = 1.0 / rate_hz
        self._clock = clock
        self._last_sent: dict[str, float] = {}
        self._joint_states = wire.resolve(wire.JOINT_STATES)
        self._mode = wire.resolve(wire.MODE)
        self._reader = JointStateBytes(wire.JOINT_NAMES)
        self._latest_ns = 0
        self._latched: dict[str, bytes] = {
            wire.ROBOT_DESCRIPTION: tf.string_message(urdf),
            wire.TF_STATIC: self.arm.static_message(0),
        }
        self._latched_at = -1e300
        self.served: dict[str, int] = {name: 0 for name in self._channels}

    def _log(self, topic: str, data: bytes, log_ns: int) -> None:
        self._channels[topic].log(data, log_time=log_ns)
        self.served[topic] += 1

    def on_message(self, topic: str, data: bytes) -> None:
        """One sample of a served topic, as CDR bytes."""
        now = self._clock()
        if topic in self._throttled:
            if now - self._last_sent.get(topic, -1e300) < self._period_s:
                return
            self._last_sent[topic] = now
        stamp = cdr_stamp_ns(data) if self._stamped.get(topic) else None
        if stamp is not None:
            self._latest_ns = max(self._latest_ns, stamp)
        log_ns = self._latest_ns if stamp is None else stamp
        self._log(topic, data, log_ns)
        if topic == self._mode:
            self._latched[topic] = data
        elif topic == self._joint_states:
            state = self._reader.read(data)
            if state is not None:
                msg = self.arm.tf_messages(np.array([state[0]]), state[1][None])[0]
                self._log(wire.TF, msg, state[0])
        self.tick()

    def summary(self) -> str:
        """What was served, per topic, as one line (printed at stop)."""
        counts = ", ".join(f"{n} {c}" for n, c in sorted(self.served.items()) if c)
        return f"served {counts or 'nothing'}"

    def tick(self) -> None:
        """Serve the latched messages again when due (also called when idle)."""
        now = self._clock()
        if now - self._latched_at < LATCHED_EVERY_S:
            return
        self._latched_at = now
        for topic, data in self._latched.items():
            self._log(topic, data, self._latest_ns)


def run(_options: argparse.Namespace | None, _argv: list[str]) -> int:
    import foxglove
    import rclpy
    from rclpy.executors import ExternalShutdownException

    node = rclpy.create_node(wire.VIEW_NODE, namespace=wire.DEFAULT_NAMESPACE)
    params = declare_parameters(node, SPECS)
    try:
        urdf = tf.urdf_text(params["urdf_path"])
        tf.ArmTransforms(urdf, wire.JOINT_NAMES)
    except tf.UrdfError as exc:
        raise ParamError(f"parameter 'urdf_path': {exc}") from None
    context = foxglove.Context()
    try:
        server = foxglove.start_server(
            name=wire.VIEW_NODE, host=params["address"], port=params["port"], context=context
        )
    except Exception as exc:  # the SDK raises its own error types for a taken port
        raise ParamError(
            f"parameters 'address'/'port': cannot listen on {params['address']}:"
            f"{params['port']}: {exc}"
        ) from None
    namespace = node.get_namespace()
    names = {wire.resolve(t, namespace): (m, thr) for t, m, _, thr in SERVED}
    view = LiveView(context, names, urdf, params["rate_hz"])
    subs = {}
    for rel, msg_type, profile, _ in SERVED:
        name = wire.resolve(rel, namespace)
        subs[name] = node.create_subscription(
            schemas.message_class(msg_type), name, _never_called, profile, raw=True
        )
    print(
        f"jem_view: serving ws://{params['address']}:{server.port} (Foxglove: open "
        f"connection, Foxglove WebSocket)",
        file=sys.stderr,
        flush=True,
    )
    try:
        while stop.running():
            took = 0
            for name, sub in subs.items():
                for data, _info in take_pending(sub, 256):
                    view.on_message(name, data)
                    took += 1
            if not took:
                view.tick()
                time.sleep(POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        server.stop()
        node.destroy_node()
        print(f"jem_view: {view.summary()}", file=sys.stderr, flush=True)
    return 0


def _never_called(_data: bytes) -> None:  # pragma: no cover (no executor spins)
    raise AssertionError("jem_view takes its samples by polling")


def main(argv: Sequence[str] | None = None) -> int:
    return node_main(wire.VIEW_NODE, SPECS, DESCRIPTION, run, argv)


if __name__ == "__main__":
    sys.exit(main())
