"""jem_hil_bridge as a process: the plant's ROS interface over the HIL link.

With a fake target (a test socket): no command before the first valid state;
each effort becomes one command answering its state; malformed, foreign,
stale, duplicate and foreign-session packets are dropped and counted; a
silent target is reported lost and no longer commanded. With the real
target: a killed target is reported, a killed bridge sends the target to
its safe state.
"""

from __future__ import annotations

import select
import signal
import socket
import struct
import time
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from helpers import start_bridge_to_socket
from sensor_msgs.msg import JointState

from jem_bringup.runner.hil import free_udp_port
from jem_dynamics_sim import hil_protocol as hp
from jem_msgs_py import diagnostics, qos
from jem_msgs_py.convert import make_joint_state, stamp_to_ns
from jem_msgs_py.topics import ACTIVE_JOINT_NAMES

pytestmark = pytest.mark.timeout(90)
NAME = "jem_hil_bridge: hil link"
SESSION = 0x5EED


def _state(seq: int, k: int, session: int = SESSION) -> bytes:
    q = np.full(12, 0.001 * k)
    return hp.encode_state(
        hp.StatePacket(
            seq=seq,
            time_ns=k * 1_000_000,
            output_position=q,
            output_velocity=np.zeros(12),
            motor_position=q,
            motor_velocity=np.zeros(12),
            joint_effort=np.zeros(12),
            session=session,
        )
    )


def _recrc(data: bytes) -> bytes:
    return data[:-4] + struct.pack("<I", zlib.crc32(data[:-4]))


def _commands(sock: socket.socket, wait_s: float) -> list[hp.CommandPacket]:
    out = []
    deadline = time.monotonic() + wait_s
    while True:
        ready, _, _ = select.select([sock], [], [], max(deadline - time.monotonic(), 0.0))
        if not ready:
            return out
        data, _ = sock.recvfrom(2048)
        out.append(hp.decode_command(data))


class Diag:
    def __init__(self, peer) -> None:
        self.msgs: list = peer.subscribe(DiagnosticArray, "/diagnostics", qos.DIAGNOSTICS_QOS)

    def last(self) -> tuple[int, str, dict[str, str]] | None:
        for msg in reversed(self.msgs):
            for status in msg.status:
                if status.name == NAME:
                    return (
                        diagnostics.level_of(status),
                        status.message,
                        {kv.key: kv.value for kv in status.values},
                    )
        return None

    def value(self, key: str) -> str | None:
        last = self.last()
        return None if last is None else last[2].get(key)


def _wait(peer, cond: Callable[[], bool], timeout: float = 20.0) -> bool:
    return peer.spin_until(cond, timeout=timeout)


def test_bridge_relays_drops_counts_and_watches(run_node, ros_peer, params_file) -> None:
    bridge, target, port = start_bridge_to_socket(run_node, params_file, state_timeout_ms=3000.0)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    bridge_addr = ("127.0.0.1", port)
    try:
        states: list[JointState] = ros_peer.subscribe(
            JointState, "/jem/joint_states", qos.STATE_QOS
        )
        diag = Diag(ros_peer)
        effort_pub = ros_peer.publisher(JointState, "/jem/effort_command", qos.COMMAND_QOS)

        def effort(stamp_ns: int, value: float = 1.5) -> None:
            effort_pub.publish(make_joint_state(stamp_ns, ACTIVE_JOINT_NAMES, effort=[value] * 9))

        # 1. No command before the first valid state.
        def before_counted() -> bool:
            effort(0)
            ros_peer.spin_for(0.05)
            return int(diag.value("efforts_before_state") or 0) >= 1

        assert _wait(ros_peer, before_counted), bridge.stderr()
        assert _commands(target, 0.3) == []
        level, _, _ = diag.last()
        assert level == diagnostics.WARN

        # 2. States are published (once the peers are matched); each effort -> one command.
        seq = 0

        def offer() -> bool:
            nonlocal seq
            seq += 1
            target.sendto(_state(seq, seq), bridge_addr)
            ros_peer.spin_for(0.02)
            return bool(states)

        assert _wait(ros_peer, offer), bridge.stderr()
        first = stamp_to_ns(states[0].header.stamp)
        assert first % 1_000_000 == 0 and states[0].position[0] == pytest.approx(first * 1e-9)
        _commands(target, 0.0)  # nothing yet; drain anyway
        effort(first, 2.5)
        got: list[hp.CommandPacket] = []
        assert _wait(ros_peer, lambda: bool(got.extend(_commands(target, 0.01)) or got))
        assert len(got) == 1
        cmd = got[0]
        assert cmd.state_time_ns == first and cmd.state_seq == first // 1_000_000
        assert cmd.session == SESSION
        np.testing.assert_array_equal(cmd.tau, np.full(9, 2.5))

        # 3. Malformed, foreign, stale, duplicate, foreign-session packets: dropped, counted.
        _wait(ros_peer, lambda: diag.value("dropped_crc") is not None)
        counts0 = diag.last()[2]
        published0 = len(states)
        seq += 1
        last_good = _state(seq, seq)
        target.sendto(last_good, bridge_addr)
        nxt = _state(seq + 1, seq + 1)
        bad = {
            "size": [nxt[:-2], nxt + b"\0\0", hp.encode_command(cmd)],
            "magic": [b"ABCD" + nxt[4:]],
            "version": [_recrc(nxt[:4] + struct.pack("<H", 7) + nxt[6:])],
            "crc": [nxt[:100] + bytes([nxt[100] ^ 1]) + nxt[101:]],
            "value": [_recrc(nxt[:100] + struct.pack("<d", float("nan")) + nxt[108:])],
            "duplicate": [last_good],
            "stale": [_state(1, 1)],
            "session": [_state(seq + 5, seq + 5, session=SESSION + 1)],
        }
        for datagrams in bad.values():
            for d in datagrams:
                target.sendto(d, bridge_addr)
        stranger.sendto(nxt, bridge_addr)  # valid, but not from the target
        want = {f"dropped_{r}": len(v) for r, v in bad.items()}
        want["dropped_sender"] = 1

        def dropped() -> dict[str, int]:
            last = diag.last()[2]
            return {k: int(last[k]) - int(counts0[k]) for k in want}

        assert _wait(ros_peer, lambda: dropped() == want), (dropped(), want)
        ros_peer.spin_for(0.3)
        # Only last_good got through: nothing newer (nxt, the foreign session) was published.
        stamps = [stamp_to_ns(m.header.stamp) for m in states[published0:]]
        assert seq * 1_000_000 in stamps and max(stamps) == seq * 1_000_000
        assert dropped() == want

        # 4. Killed target: reported lost, no command any more.
        assert _wait(ros_peer, lambda: diag.value("link") == "lost"), bridge.stderr()
        level, message, values = diag.last()
        assert level == diagnostics.ERROR and "lost" in message
        assert values["target_lost"] == "1"
        _commands(target, 0.0)
        effort(seq * 1_000_000)  # answers a published state: would be sent if the link were up
        assert _wait(ros_peer, lambda: int(diag.value("efforts_unsent") or 0) >= 1)
        assert _commands(target, 0.5) == []
        assert "target lost" in bridge.stderr()
        # States resume -> commands again.
        seq += 10
        target.sendto(_state(seq, seq), bridge_addr)
        assert _wait(ros_peer, lambda: diag.value("link") == "up")
        assert bridge.alive()
    finally:
        target.close()
        stranger.close()


def _answer_states(peer) -> list[int]:
    """A stand-in controller: every joint state answered with a small effort."""
    pub = peer.publisher(JointState, "/jem/effort_command", qos.COMMAND_QOS)
    answered: list[int] = []

    def on_state(msg: JointState) -> None:
        pub.publish(make_joint_state(msg.header.stamp, ACTIVE_JOINT_NAMES, effort=[0.1] * 9))
        answered.append(stamp_to_ns(msg.header.stamp))

    peer.node.create_subscription(JointState, "/jem/joint_states", on_state, qos.STATE_QOS)
    return answered


def _start_pair(run_node, params_file, tmp_path: Path, **target_params):
    t_port, b_port = free_udp_port(), free_udp_port()
    tparams = params_file(
        "jem_hil_target",
        {"mode": "realtime", "port": t_port, "bridge_port": b_port, **target_params},
    )
    bparams = params_file(
        "jem_hil_bridge",
        {"port": b_port, "target_port": t_port, "diagnostics_period_s": 0.2},
    )
    bridge = run_node("jem_hil_bridge", "--ros-args", "--params-file", str(bparams))
    target = run_node("jem_hil_target", "--ros-args", "--params-file", str(tparams))
    return target, bridge, b_port


def test_killed_target_is_reported(run_node, ros_peer, params_file, tmp_path) -> None:
    answered = _answer_states(ros_peer)
    diag = Diag(ros_peer)
    target, bridge, _ = _start_pair(run_node, params_file, tmp_path, command_timeout_ms=2000.0)
    assert _wait(ros_peer, lambda: len(answered) > 200, 30.0), target.stderr() + bridge.stderr()
    assert _wait(ros_peer, lambda: int(diag.value("target_commands_received") or 0) > 100)
    assert target.alive()
    target.kill()
    assert _wait(ros_peer, lambda: diag.value("link") == "lost"), bridge.stderr()
    assert diag.last()[0] == diagnostics.ERROR
    sent = int(diag.value("commands_sent"))
    ros_peer.spin_for(0.5)
    assert int(diag.value("commands_sent")) == sent  # commanding stopped
    assert bridge.alive()


def test_killed_bridge_sends_the_target_to_its_safe_state(
    run_node, ros_peer, params_file, tmp_path
) -> None:
    answered = _answer_states(ros_peer)
    target, bridge, b_port = _start_pair(run_node, params_file, tmp_path, command_timeout_ms=300.0)
    assert _wait(ros_peer, lambda: len(answered) > 200, 30.0), target.stderr() + bridge.stderr()
    assert target.wait_for_output("brakes released", timeout=10.0), target.stderr()
    bridge.stop(signal.SIGKILL)
    # Listen where the bridge was: the target keeps sending its states there.
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", b_port))
    sock.settimeout(5.0)
    try:
        deadline = time.monotonic() + 20.0
        safe = None
        while time.monotonic() < deadline and safe is None:
            s = hp.decode_state(sock.recvfrom(2048)[0])
            if s.flags & hp.FLAG_WATCHDOG:
                safe = s
        assert safe is not None and safe.braked, target.stderr()
        np.testing.assert_array_equal(safe.output_velocity[3:], 0.0)  # j4-j12 held
    finally:
        sock.close()
    assert target.wait_for_output("safe state: no valid command", timeout=5.0)
    assert target.alive()
