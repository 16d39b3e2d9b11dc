"""``jem_recorder``: records topics to a rosbag2-layout MCAP bag (``<output>/<name>_0.mcap``).

Thin ROS adapter around :mod:`jem_msgs_py.bag`: raw subscriptions hand the
CDR bytes rmw received to a :class:`~jem_msgs_py.bag.sink.RecordingSink`
(queue + writer thread), so payloads are stored as received, never
re-encoded, and the taking thread never waits for compression or disk.
No executor: the main thread polls every subscription (``take_message`` until
empty), then sleeps ``POLL_S`` when nothing came. rclpy's executor rebuilt its
wait set on each wake-up and spent ~65 % of the recorder's CPU doing so at
4 000 messages/s, and the recorder fell behind a realtime run.

Which topics: ``topics``, names or patterns (default ``/jem/**``,
``/diagnostics``, ``/clock``), minus those matching ``exclude_regex``.
The wire-contract topics (known types and QoS) are subscribed at start-up,
before their publishers exist, so a lockstep plant that waits for its
subscribers loses nothing; others are found by graph discovery every
``discovery_period_s``. QoS follows ``ros2 bag record``: reliable if every
publisher offers reliable, transient local if every publisher offers it
(latched ``/jem/controller/mode``), else best effort / volatile; a
subscription is re-created when the publishers' offers change that answer.
The channel records the publishers' offered profiles and type hash.

Besides what it subscribes, the bag gets ``/robot_description``, ``/tf_static`` and
``/tf`` (at ``tf_rate_hz`` of the joint states' stamps), computed from the
``joint_states`` it records (:class:`jem_msgs_py.transforms.BagTransforms`, the offline
runner's own); the sink writes everything in log-time order through its reorder buffer
(``reorder_window_s``, :mod:`jem_msgs_py.bag.sink`).

SIGINT/SIGTERM: the queue is drained, the file finished (summary, metadata
record) and ``metadata.yaml`` written; exit 0. A SIGKILL leaves every chunk
closed so far readable (``jem_bag reindex`` restores the rest).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from jem_msgs_py import qos as wire_qos
from jem_msgs_py import stop
from jem_msgs_py import topics as wire
from jem_msgs_py import transforms as tf
from jem_msgs_py.bag import metadata as md
from jem_msgs_py.bag import schemas
from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.bag.select import TopicSelector
from jem_msgs_py.bag.sink import RecordingSink
from jem_msgs_py.bag.writer import BagWriter
from jem_msgs_py.params import ParamError, ParamSpec, declare_parameters, node_main
from jem_msgs_py.state_cdr import JointStateBytes
from jem_msgs_py.take import take_pending

DEFAULT_TOPICS = ("/jem/**", "/diagnostics", "/clock")
DEFAULT_STAMP_TOPICS = ("/clock", "/jem/**")  # stamped with sim time in lockstep runs
# The controller publishes status (unstamped) and effort_command (stamped) with every
# answer (ee_pose only at pose_rate_hz); a divergent answer has no effort, its status
# takes the newest stamp when the bag closes (the divergent state's in lockstep).
DEFAULT_STAMP_PAIRS = (f"{wire.resolve(wire.STATUS)}={wire.resolve(wire.EFFORT_COMMAND)}",)
STREAM_DEPTH = wire_qos.STREAM_DEPTH  # [messages] subscription history: 1 s at 1 kHz
DRAIN_LIMIT = 256  # [messages] taken per topic and pass before other topics get their turn
POLL_S = 0.002  # [s] sleep after a pass that took nothing

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "output",
        "string",
        "",
        "bag folder to write (its name is the bag name: <output>/<name>_0.mcap); "
        "empty: bags/jem_<UTC date>_<time>",
    ),
    ParamSpec("overwrite", "bool", False, "replace a bag already in the output folder"),
    ParamSpec(
        "topics",
        "string_array",
        list(DEFAULT_TOPICS),
        "topics to record: fully qualified names or patterns ('*' one name token, "
        "'**' any number of tokens)",
    ),
    ParamSpec("exclude_regex", "string", "", "topics never recorded (empty: none)"),
    ParamSpec(
        "contract_topics",
        "bool",
        True,
        "subscribe the wire-contract topics at start-up with their known types and QoS, "
        "before their publishers appear (nothing lost at the start of a lockstep run)",
    ),
    ParamSpec(
        "discovery_period_s",
        "double",
        0.5,
        "period of the graph scan for new topics and changed QoS offers [s]",
        range=(0.05, 60.0),
    ),
    ParamSpec(
        "time_source",
        "string",
        "header",
        "log time: 'header' = message stamp (sim time in lockstep runs; unstamped messages "
        "take the newest stamp), 'receive' = wall-clock receive time",
        choices=("header", "receive"),
    ),
    ParamSpec(
        "stamp_topics",
        "string_array",
        list(DEFAULT_STAMP_TOPICS),
        "with time_source 'header': topics whose header stamp is the log time (patterns); "
        "others take the newest stamp (diagnostics carry each node's own clock)",
    ),
    ParamSpec(
        "stamp_pairs",
        "string_array",
        list(DEFAULT_STAMP_PAIRS),
        "with time_source 'header': 'UNSTAMPED=STAMPED' topic pairs published once each per "
        "step; the n-th UNSTAMPED message is logged at the stamp of the n-th STAMPED one",
    ),
    ParamSpec(
        "flush_period_s",
        "double",
        0.25,
        "close the open chunk at least this often [s]: a SIGKILL loses this much of "
        "writing, plus the reorder buffer (reorder_window_s)",
        range=(0.01, 10.0),
    ),
    ParamSpec(
        "chunk_size",
        "integer",
        1048576,
        "uncompressed chunk size that closes a chunk early [bytes]",
        range=(4096, 1 << 30),
    ),
    ParamSpec("compression", "string", "zstd", "chunk compression", choices=("zstd", "none")),
    ParamSpec(
        "reorder_window_s",
        "double",
        0.5,
        "messages are held until the newest log time is this far past theirs, then written "
        "in log-time order (the file stays in log-time order) [s of log time]; covers the "
        "spread of one polling pass (256 samples a topic: 0.256 s of a 1 kHz stream)",
        range=(0.0, 60.0),
    ),
    ParamSpec(
        "transforms",
        "bool",
        True,
        "write /tf (from the joint_states topic at tf_rate_hz), /tf_static and "
        "/robot_description (the URDF of urdf_path) into the bag",
    ),
    ParamSpec(
        "tf_rate_hz",
        "double",
        100.0,
        "rate of /tf in the joint states' stamps (0: every joint state) [Hz]",
        range=(0.0, 10000.0),
    ),
    ParamSpec(
        "urdf_path",
        "string",
        "",
        "URDF of the arm for the transforms: file or package:// URI (empty: the default model)",
    ),
)

DESCRIPTION = (
    "Record topics to a rosbag2-compatible MCAP bag (ros2 bag info/play and Foxglove open it)."
)


def _times(info: Any) -> tuple[int, int]:
    """(receive, source) wall-clock times [ns] of a sample, as rmw stamped it."""
    try:
        return int(info["received_timestamp"]), int(info["source_timestamp"])
    except (TypeError, KeyError, ValueError):
        now = time.time_ns()
        return now, now


def contract_topics(namespace: str = wire.DEFAULT_NAMESPACE) -> dict[str, tuple[str, Any]]:
    """Fully qualified wire-contract topic -> (type, QoS its publishers offer)."""
    table = {
        wire.JOINT_STATES: ("sensor_msgs/msg/JointState", wire_qos.STATE_QOS),
        wire.MOTOR_STATES: ("sensor_msgs/msg/JointState", wire_qos.STATE_QOS),
        wire.EFFORT_COMMAND: ("sensor_msgs/msg/JointState", wire_qos.COMMAND_QOS),
        wire.EE_POSE: ("geometry_msgs/msg/PoseStamped", wire_qos.CONTROLLER_OUTPUT_QOS),
        wire.EE_POSE_DESIRED: ("geometry_msgs/msg/PoseStamped", wire_qos.CONTROLLER_OUTPUT_QOS),
        wire.MOMENTUM: ("geometry_msgs/msg/Vector3Stamped", wire_qos.CONTROLLER_OUTPUT_QOS),
        wire.STATUS: ("std_msgs/msg/Float64MultiArray", wire_qos.CONTROLLER_OUTPUT_QOS),
        wire.MODE: ("std_msgs/msg/String", wire_qos.MODE_QOS),
        wire.CLOCK: ("rosgraph_msgs/msg/Clock", wire_qos.CLOCK_QOS),
        wire.DIAGNOSTICS: ("diagnostic_msgs/msg/DiagnosticArray", wire_qos.DIAGNOSTICS_QOS),
    }
    return {wire.resolve(name, namespace): value for name, value in table.items()}


def parse_pairs(entries: Sequence[str]) -> dict[str, str]:
    """``["/a=/b", ...]`` -> ``{"/a": "/b"}`` (empty entries ignored)."""
    pairs: dict[str, str] = {}
    for entry in entries:
        if not entry:
            continue
        left, sep, right = entry.partition("=")
        if not sep or not left.startswith("/") or not right.startswith("/"):
            raise ParamError(
                f"parameter 'stamp_pairs': {entry!r} is not '/unstamped_topic=/stamped_topic'"
            )
        if right in pairs.values():
            raise ParamError(f"parameter 'stamp_pairs': {right} is paired twice")
        pairs[left] = right
    return pairs


def default_output() -> Path:
    return Path("bags") / datetime.now(timezone.utc).strftime("jem_%Y%m%d_%H%M%S")


def adapt_qos(offers: Sequence[Any], fallback: Any | None = None) -> Any:
    """The subscription QoS of ``ros2 bag record`` for the publishers' ``offers``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if not offers:
        if fallback is not None:
            return fallback
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH)
    reliable = all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    depth = max([STREAM_DEPTH, *[int(o.depth) for o in offers]])
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class Recorder:
    """The node's logic: subscriptions, discovery, hand-off to the sink."""

    def __init__(self, node: Any, params: dict[str, Any]) -> None:
        self.node = node
        self.log = node.get_logger()
        try:
            self.selector = TopicSelector(params["topics"], params["exclude_regex"])
            stamp_selector = TopicSelector(params["stamp_topics"])
        except ValueError as exc:
            raise ParamError(f"parameter 'topics'/'stamp_topics'/'exclude_regex': {exc}") from None
        output = Path(params["output"]) if params["output"] else default_output()
        try:
            writer = BagWriter(
                output.parent,
                output.name,
                overwrite=params["overwrite"],
                chunk_size=params["chunk_size"],
                flush_period_s=params["flush_period_s"],
                compression=params["compression"],
                # The compiled backend stores publish time = log time; "receive" keeps
                # the publisher's source time as the publish time.
                backend="python" if params["time_source"] == "receive" else "auto",
            )
        except BagError as exc:
            raise ParamError(f"parameter 'output': {exc}") from None
        self.bag_dir = writer.bag_dir
        self.transforms = bag_transforms(params)
        self.sink = RecordingSink(
            writer,
            params["time_source"],
            stamp_selector.wants,
            parse_pairs(params["stamp_pairs"]),
            reorder_window_ns=round(params["reorder_window_s"] * 1e9),
            derive=None if self.transforms is None else _TfFromStates(self.transforms),
        )
        self._subs: dict[str, Any] = {}  # topic -> subscription
        self._sub_qos: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._declared: set[str] = set()
        self._warned: set[str] = set()
        self._received: dict[str, int] = {}
        self._own: dict[str, tuple[str, Any]] = {}  # topics the recorder writes itself
        self._own_written = 0
        if self.transforms is not None:
            self._own = tf.bag_topics()
            for name, (msg_type, profile) in self._own.items():
                self.sink.declare(name, msg_type, [md.qos_to_dict(profile)], "")
            # Logged at the first stamp (unstamped messages wait for it), before the states.
            for name, data in self.transforms.start_messages(0):
                self.sink.put(name, data, time.time_ns())
                self._own_written += 1
        if params["contract_topics"]:
            for name, (msg_type, profile) in contract_topics().items():
                if self.selector.wants(name):
                    self._subscribe(name, msg_type, profile)
        self.discover()
        self.discovery_period_s = float(params["discovery_period_s"])
        self.log.info(
            f"recording to {writer.mcap_path} ({len(self._subs)} topics subscribed so far)"
        )

    # -- graph --------------------------------------------------------------------------------

    def _offers(self, name: str) -> list[Any]:
        return [info.qos_profile for info in self.node.get_publishers_info_by_topic(name)]

    def discover(self) -> None:
        for name, types in self.node.get_topic_names_and_types():
            if not self.selector.wants(name):
                continue
            if len(types) != 1:
                self._warn_once(name, f"{name}: several types {types}, not recorded")
                continue
            msg_type = types[0]
            if name in self._subs:
                if self._types[name] != msg_type:
                    self._warn_once(name, f"{name}: type changed to {msg_type}, not followed")
                    continue
                offers = self._offers(name)
                if offers:
                    wanted = adapt_qos(offers)
                    have = self._sub_qos[name]
                    if (wanted.reliability, wanted.durability) != (
                        have.reliability,
                        have.durability,
                    ):
                        self.log.warning(
                            f"{name}: publishers offer {wanted.reliability.name.lower()}/"
                            f"{wanted.durability.name.lower()}; re-subscribing"
                        )
                        self.node.destroy_subscription(self._subs.pop(name))
                        self._subscribe(name, msg_type, wanted)
                continue
            self._subscribe(name, msg_type, adapt_qos(self._offers(name)))

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.log.warning(text)

    def _subscribe(self, name: str, msg_type: str, profile: Any) -> None:
        if name in self._own:
            self._warn_once(
                name, f"{name}: written by the recorder itself (transforms), not subscribed"
            )
            return
        try:
            cls = schemas.message_class(msg_type)
            schemas.full_definition(msg_type)
        except schemas.SchemaError as exc:
            self._warn_once(name, f"{name}: {exc}; not recorded")
            return
        from rclpy.qos import QoSProfile

        profile = QoSProfile(
            history=profile.history,
            depth=max(int(profile.depth), STREAM_DEPTH),
            reliability=profile.reliability,
            durability=profile.durability,
        )
        self._types[name] = schemas.normalize_type(msg_type)
        self._sub_qos[name] = profile
        # Never spun (poll() takes the samples): the callback only satisfies the API.
        self._subs[name] = self.node.create_subscription(
            cls, name, _never_called, profile, raw=True
        )
        self._received.setdefault(name, 0)

    def poll(self) -> int:
        """Take what is waiting on every subscription (up to ``DRAIN_LIMIT`` per topic);
        return how many samples were taken."""
        total = 0
        sink = self.sink
        for name, sub in list(self._subs.items()):
            samples = take_pending(sub, DRAIN_LIMIT)
            if not samples:
                continue
            if name not in self._declared:
                self._declare(name)
            for data, info in samples:
                sink.put(name, data, *_times(info))
            self._received[name] += len(samples)
            total += len(samples)
        return total

    def _declare(self, name: str) -> None:
        infos = self.node.get_publishers_info_by_topic(name)
        offers = [md.qos_to_dict(i.qos_profile, unspecified_as_infinite=False) for i in infos]
        type_hash = ""
        for info in infos:
            type_hash = schemas.format_type_hash(
                info.topic_type_hash.version, info.topic_type_hash.value
            )
            if type_hash:
                break
        if not offers:  # the publisher left already: record what was subscribed
            offers = [md.qos_to_dict(self._sub_qos[name])]
        self.sink.declare(name, self._types[name], offers, type_hash)
        self._declared.add(name)

    # -- end ----------------------------------------------------------------------------------

    def drain_all(self, quiet_s: float = 0.15, max_s: float = 5.0) -> None:
        """Take every sample still waiting in the subscriptions (after the last spin).

        Stops once nothing new arrived for ``quiet_s`` (reliable resends of the tail
        come in within it), or after ``max_s``.
        """
        start = last = time.monotonic()
        while time.monotonic() - last < quiet_s and time.monotonic() - start < max_s:
            if self.poll():
                last = time.monotonic()
            else:
                time.sleep(0.01)

    def finish(self) -> int:
        self.sink.close()
        total = sum(self._received.values()) + self._own_written
        if self.sink.error is not None:
            print(f"jem_recorder: bag {self.bag_dir}: {self.sink.error}", file=sys.stderr)
            return 1
        print(
            f"jem_recorder: wrote {self.sink.written} of {total} received messages on "
            f"{len(self._declared)} topics to {self.bag_dir} (max writer backlog "
            f"{self.sink.max_backlog}; {self.sink.derived} /tf written; "
            f"{self.sink.late} logged late)",
            file=sys.stderr,
        )
        return 0 if self.sink.written == total else 1


def bag_transforms(params: dict[str, Any]) -> tf.BagTransforms | None:
    """The transforms the recorder writes (None: parameter ``transforms`` false)."""
    if not params["transforms"]:
        return None
    try:
        return tf.BagTransforms(
            tf.urdf_text(params["urdf_path"]), params["tf_rate_hz"], wire.JOINT_NAMES
        )
    except tf.UrdfError as exc:
        raise ParamError(f"parameter 'urdf_path': {exc}") from None


class _TfFromStates:
    """The sink's ``derive``: a ``/tf`` for each joint state the schedule picks."""

    def __init__(self, transforms: tf.BagTransforms) -> None:
        self.transforms = transforms
        self.topic = wire.resolve(wire.JOINT_STATES)
        self.reader = JointStateBytes(wire.JOINT_NAMES)

    def __call__(self, topic: str, data: bytes) -> list[tuple[str, bytes]]:
        if topic != self.topic:
            return []
        # Most states get no /tf (100 Hz of a 1 kHz stream): look at the stamp before
        # parsing the message, which the recorder would otherwise do 1000 times a second.
        stamp = self.reader.stamp(data)
        if stamp is None or not self.transforms.schedule.would_be_due(stamp):
            return []
        state = self.reader.read(data)
        if state is None:  # not the plant's layout (or not finite): no transform from it
            return []
        stamp, position = state[0], state[1]
        if not self.transforms.schedule.due(stamp):
            return []
        return [(wire.TF, self.transforms.tf(np.array([stamp]), position[None])[0])]


def _never_called(_data: bytes) -> None:  # pragma: no cover (no executor spins)
    raise AssertionError("jem_recorder takes its samples by polling")


def run(_options: argparse.Namespace | None, _argv: list[str]) -> int:
    import rclpy

    node = rclpy.create_node(wire.RECORDER_NODE)
    params = declare_parameters(node, SPECS)
    recorder = Recorder(node, params)
    # At SIGINT/SIGTERM (node_main's stop flag; the context stays up): stop polling,
    # then take what DDS has delivered but nobody has taken yet. A second signal must
    # not cut the closing of the bag short (jem_sim escalates to SIGTERM after 5 s).
    stop.finish_on_every_signal()
    try:
        next_discovery = time.monotonic() + recorder.discovery_period_s
        while stop.running():
            if not recorder.poll():
                time.sleep(POLL_S)
            if time.monotonic() >= next_discovery:
                recorder.discover()
                next_discovery = time.monotonic() + recorder.discovery_period_s
        recorder.drain_all()
    finally:
        code = recorder.finish()
        node.destroy_node()
    return code


def main(argv: Sequence[str] | None = None) -> int:
    return node_main(wire.RECORDER_NODE, SPECS, DESCRIPTION, run, argv)


if __name__ == "__main__":
    sys.exit(main())
