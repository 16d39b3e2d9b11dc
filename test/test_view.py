"""jem_view serves the arm to a Foxglove WebSocket client.

The client here speaks the public Foxglove WebSocket protocol itself (foxglove-sdk's
server names it ``foxglove.sdk.v1``, the successor of ``foxglove.websocket.v1`` with the
same messages used here): the server's ``advertise``, a
``subscribe`` of chosen channels, then binary message data (opcode 1, subscription id,
log time, CDR payload), decoded with rosbags against the official definitions.
"""

from __future__ import annotations

import contextlib
import json
import re
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import PARAMS_DIR, frame_position, ros_env, run_cli
from rosbags.typesys import Stores, get_typestore

from jem_msgs_py import topics
from jem_msgs_py.convert import make_joint_state
from jem_msgs_py.transforms import ArmTransforms, default_urdf_text

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
JOINT_STATES = topics.resolve(topics.JOINT_STATES)


class Client:
    """A minimal Foxglove WebSocket client (what the Foxglove app does first)."""

    def __init__(self, url: str) -> None:
        from websockets.sync.client import connect

        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(
            connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10)
        )
        assert self.ws.subprotocol in SUBPROTOCOLS
        self.channels: dict[str, dict[str, Any]] = {}
        self.by_sub: dict[int, str] = {}

    def advertised(self, wanted: set[str], timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not wanted <= set(self.channels):
            frame = self.ws.recv(timeout=max(0.01, deadline - time.monotonic()))
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        self.channels[ch["topic"]] = ch

    def subscribe(self, names: list[str]) -> None:
        subs = []
        for i, name in enumerate(names, start=1):
            self.by_sub[i] = name
            subs.append({"id": i, "channelId": self.channels[name]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def receive(self, counts: dict[str, int], timeout: float) -> dict[str, list[tuple[int, Any]]]:
        """Messages (log time, decoded) per topic until each has ``counts[topic]``."""
        got: dict[str, list[tuple[int, Any]]] = {name: [] for name in counts}
        deadline = time.monotonic() + timeout
        while any(len(got[n]) < c for n, c in counts.items()):
            remaining = deadline - time.monotonic()
            assert remaining > 0, {n: len(v) for n, v in got.items()}
            try:
                frame = self.ws.recv(timeout=remaining)
            except TimeoutError:
                continue
            if isinstance(frame, str) or frame[0] != 0x01:
                continue
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            name = self.by_sub[sub]
            if name in got:
                ch = self.channels[name]
                assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg"
                got[name].append(
                    (log_time, TYPESTORE.deserialize_cdr(frame[13:], ch["schemaName"]))
                )
        return got

    def receive_in_background(
        self, counts: dict[str, int], timeout: float
    ) -> Callable[[], dict[str, list[tuple[int, Any]]]]:
        """:meth:`receive` on a thread; the returned function joins it (and re-raises).

        The client must read while the graph runs: the websocket client stops reading
        its socket when its frame queue is full, and the server then drops the slow
        client's messages."""
        result: dict[str, Any] = {}

        def work() -> None:
            try:
                result["got"] = self.receive(counts, timeout)
            except BaseException as exc:  # handed to the test's thread
                result["error"] = exc

        thread = threading.Thread(target=work, daemon=True)
        thread.start()

        def join() -> dict[str, list[tuple[int, Any]]]:
            thread.join(timeout + 5)
            if "error" in result:
                raise result["error"]
            return result["got"]

        return join

    def close(self) -> None:
        self._stack.close()


def test_live_view_serves_transforms_of_joint_states() -> None:
    """Without ROS: a joint state given to LiveView reaches a client as /tf and itself."""
    import foxglove
    from rclpy.serialization import serialize_message

    from jem_msgs_py.view_node import SERVED, LiveView

    context = foxglove.Context()
    server = foxglove.start_server(host="127.0.0.1", port=0, context=context)
    names = {topics.resolve(t): (m, thr) for t, m, _, thr in SERVED}
    now = [0.0]
    view = LiveView(context, names, default_urdf_text(), 50.0, clock=lambda: now[0])
    client = Client(f"ws://127.0.0.1:{server.port}")
    try:
        wanted = [topics.TF, topics.TF_STATIC, topics.ROBOT_DESCRIPTION, JOINT_STATES]
        client.advertised(set(wanted))
        client.subscribe(wanted)
        time.sleep(0.3)  # the subscription reaches the server
        q = np.linspace(-0.5, 0.6, 12)
        data = serialize_message(make_joint_state(1_500_000_000, topics.JOINT_NAMES, q, q, q))
        view.on_message(JOINT_STATES, data)
        now[0] += 0.001  # within the throttle period: not forwarded
        view.on_message(JOINT_STATES, data)
        got = client.receive(
            {topics.TF: 1, JOINT_STATES: 1, topics.TF_STATIC: 1, topics.ROBOT_DESCRIPTION: 1}, 10
        )
    finally:
        client.close()
        server.stop()
    assert view.served[JOINT_STATES] == 1
    ((log_time, tf_msg),) = got[topics.TF]
    assert log_time == 1_500_000_000
    assert [t.child_frame_id for t in tf_msg.transforms] == [f"link{i}" for i in range(1, 13)]
    arm = ArmTransforms(default_urdf_text(), topics.JOINT_NAMES)
    _, quat = arm.moving(q[None])
    for i, tr in enumerate(tf_msg.transforms):
        r = tr.transform.rotation
        assert np.allclose([r.x, r.y, r.z, r.w], quat[0, i], atol=1e-15)
    assert np.array_equal(got[JOINT_STATES][0][1].position, q)
    assert "<robot" in got[topics.ROBOT_DESCRIPTION][0][1].data
    assert got[topics.TF_STATIC][0][1].transforms[0].child_frame_id == topics.TOOL_FRAME


@pytest.mark.ros
def test_jem_view_serves_a_running_graph(tmp_path: Path, ros_domain: int, run_node) -> None:
    """The node: a client subscribed before the run gets /tf and joint states of the run."""
    view = run_node("jem_view", "--ros-args", "-p", "port:=0", "-p", "rate_hz:=200.0")
    assert view.wait_for_output("serving ws://", timeout=30), view.stderr()
    port = int(re.search(r"serving ws://127\.0\.0\.1:(\d+)", view.stderr()).group(1))
    client = Client(f"ws://127.0.0.1:{port}")
    try:
        wanted = [topics.TF, JOINT_STATES, topics.TF_STATIC]
        client.advertised(set(wanted))
        client.subscribe(wanted)
        time.sleep(0.3)
        received = client.receive_in_background(
            {topics.TF: 3, JOINT_STATES: 3, topics.TF_STATIC: 1}, 120
        )
        # The plant counts the viewer among the readers it waits for: a 1 s run can be
        # over before DDS discovery has matched a reader the plant does not wait for.
        scenario = tmp_path / "sim2_viewed.yaml"
        scenario.write_text(
            (PARAMS_DIR / "scenarios" / "sim2.yaml")
            .read_text(encoding="utf-8")
            .replace("lockstep_min_subscribers: 2", "lockstep_min_subscribers: 3"),
            encoding="utf-8",
        )
        res = run_cli(
            "jem_sim",
            "run",
            str(scenario),
            "--out",
            str(tmp_path / "run"),
            "--end-time",
            "1.0",
            "--quiet",
            env=ros_env(ros_domain),
            timeout=240,
        )
        assert res.returncode == 0, res.stderr
        try:
            got = received()
        except AssertionError as exc:
            view.stop()
            raise AssertionError(f"{exc}; jem_view: {view.stderr()}") from None
    finally:
        client.close()
    assert view.stop()[0] == 0
    # Each /tf is the joint state of the same stamp, through the URDF to the tool.
    states = {lt: m for lt, m in got[JOINT_STATES]}
    static = got[topics.TF_STATIC][0][1]
    arm = ArmTransforms(default_urdf_text(), topics.JOINT_NAMES)
    matched = 0
    for log_time, tf_msg in got[topics.TF]:
        assert 0 <= log_time <= 1_000_000_000
        if log_time in states:
            q = np.asarray(states[log_time].position)
            _, quat = arm.moving(q[None])
            r = tf_msg.transforms[1].transform.rotation
            assert np.allclose([r.x, r.y, r.z, r.w], quat[0, 1], atol=1e-15)
            matched += 1
        assert np.isfinite(frame_position(topics.TOOL_FRAME, tf_msg, static)).all()
    assert matched >= 1


@pytest.mark.ros
@pytest.mark.parametrize("node", ["jem_view", "jem_recorder"])
def test_a_bad_urdf_path_is_one_line_and_exit_2(node: str, tmp_path: Path, ros_domain: int) -> None:
    missing = tmp_path / "missing.urdf"
    args = ["--ros-args", "-p", f"urdf_path:={missing}"]
    if node == "jem_recorder":
        args += ["-p", f"output:={tmp_path / 'bag'}"]
    res = run_cli(node, *args, env=ros_env(ros_domain), timeout=60)
    assert res.returncode == 2, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "urdf_path" in lines[0] and str(missing) in lines[0], lines


@pytest.mark.ros
def test_a_taken_port_is_one_line_and_exit_2(ros_domain: int) -> None:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        res = run_cli("jem_view", "--ros-args", "-p", f"port:={port}", env=ros_env(ros_domain))
    assert res.returncode == 2, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and f"127.0.0.1:{port}" in lines[0], lines


@pytest.mark.ros
def test_jem_view_serves_a_replay(tmp_path: Path, ros_domain: int, run_node) -> None:
    """During jem_replay of a bag: /tf computed from the replayed joint states, at their
    stamps (jem_replay itself skips the bag's tf2_msgs topics here)."""
    bag = tmp_path / "bag"
    res = run_cli(
        "jem_sim",
        "run",
        str(PARAMS_DIR / "scenarios" / "sim2.yaml"),
        "--out",
        str(bag),
        "--end-time",
        "0.5",
        "--offline",
        "--quiet",
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    view = run_node("jem_view", "--ros-args", "-p", "port:=0")
    assert view.wait_for_output("serving ws://", timeout=30), view.stderr()
    port = int(re.search(r"serving ws://127\.0\.0\.1:(\d+)", view.stderr()).group(1))
    client = Client(f"ws://127.0.0.1:{port}")
    try:
        client.advertised({topics.TF, JOINT_STATES})
        client.subscribe([topics.TF, JOINT_STATES])
        time.sleep(0.3)
        # Give discovery time to match the view before a 0.5 s bag is played (the view
        # does not read every replayed topic, so the wait is the full 3 s).
        replay = run_node("jem_replay", str(bag), "--ros-args", "-p", "wait_for_subscribers_s:=3.0")
        got = client.receive({topics.TF: 3, JOINT_STATES: 3}, 30)
        assert replay.wait(timeout=60) == 0, replay.stderr()
    finally:
        client.close()
    assert "/tf: message type tf2_msgs/msg/TFMessage is not installed" in replay.stderr()
    stamps = [lt for lt, _ in got[topics.TF]]
    assert stamps == sorted(stamps) and all(0 <= s <= 500_000_000 for s in stamps)
    assert set(stamps) & {lt for lt, _ in got[JOINT_STATES]}
