"""jem_hil_target's loop without ROS: a test socket plays the bridge.

- stepped: one step per command answering the current state, the trajectory
  of BrakedArm driven with the same torques bit for bit; an unanswered state
  is offered again under a new sequence number;
- realtime: starts braked, releases on the first command, goes to the safe
  state (brakes, zero torque) when the commands stop, releases again;
- every kind of bad command is dropped and counted, none moves the arm.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
import zlib
from collections.abc import Iterator

import numpy as np
import pytest

from jem_description.model import load_model
from jem_dynamics_sim import hil_protocol as hp
from jem_dynamics_sim.brakes import BrakedArm
from jem_dynamics_sim.hil_config import TARGET_SPECS, build_target_config
from jem_dynamics_sim.hil_target import Target

pytestmark = pytest.mark.timeout(60)
MODEL = load_model()


class Harness:
    """A target in a thread and a socket that plays the bridge."""

    def __init__(self, **params: object) -> None:
        self.bridge = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.bridge.bind(("127.0.0.1", 0))
        self.bridge.settimeout(5.0)
        tsock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tsock.bind(("127.0.0.1", 0))
        self.target_addr = tsock.getsockname()
        values = {s.name: s.default for s in TARGET_SPECS}
        values.update(bridge_port=self.bridge.getsockname()[1], port=self.target_addr[1])
        values.update(params)
        self.cfg = build_target_config(values, MODEL)
        self.logs: list[tuple[str, str]] = []
        self.target = Target(self.cfg, MODEL, lambda lv, t: self.logs.append((lv, t)), tsock)
        self._stop = threading.Event()
        self.result: list[int] = []
        self.thread = threading.Thread(
            target=lambda: self.result.append(self.target.run(lambda: not self._stop.is_set())),
            daemon=True,
        )
        self.seq = 0
        self.thread.start()

    def state(self) -> hp.StatePacket:
        while True:
            data, _ = self.bridge.recvfrom(2048)
            return hp.decode_state(data)

    def command(self, s: hp.StatePacket, tau: np.ndarray, **fields: object) -> bytes:
        self.seq += 1
        packet = hp.CommandPacket(
            seq=int(fields.pop("seq", self.seq)),  # type: ignore[arg-type]
            state_seq=s.seq,
            state_time_ns=s.time_ns,
            tau=tau,
            session=int(fields.pop("session", s.session)),  # type: ignore[arg-type]
        )
        data = hp.encode_command(packet)
        self.bridge.sendto(data, self.target_addr)
        return data

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5.0)
        self.target.sock.close()
        self.bridge.close()


@pytest.fixture
def harness() -> Iterator[type[Harness]]:
    made: list[Harness] = []

    def make(**params: object) -> Harness:
        h = Harness(**params)
        made.append(h)
        return h

    yield make  # type: ignore[misc]
    for h in made:
        h.close()


def _tau(k: int) -> np.ndarray:
    return 2.0 * np.sin(0.01 * k + np.arange(9))  # [N m]


def test_stepped_target_is_the_plant_driven_by_the_commands(harness) -> None:
    h = harness(mode="stepped", end_time=0.05, resend_ms=2000.0)
    cfg = h.cfg.plant
    ref = BrakedArm(MODEL, cfg.plant, cfg.q0)
    for k in range(51):
        s = h.state()
        while s.time_ns < k * 1_000_000:  # a resend (only if this host stalled for 2 s)
            s = h.state()
        assert s.time_ns == k * 1_000_000
        assert s.flags & hp.FLAG_STEPPED and not s.braked
        np.testing.assert_array_equal(s.output_position, ref.q)  # bit for bit
        np.testing.assert_array_equal(s.output_velocity, ref.v)
        assert bool(s.flags & hp.FLAG_END) == (k == 50)
        h.command(s, _tau(k))
        ref.step(_tau(k))
    h.thread.join(timeout=10.0)
    assert h.result == [0]
    assert h.target.counts["dropped"] == 0
    assert h.target.rtt.count == 51


def test_stepped_target_offers_an_unanswered_state_again(harness) -> None:
    h = harness(mode="stepped", resend_ms=30.0)
    first = h.state()
    again = h.state()  # nothing answered: the same state, a new sequence number
    assert again.time_ns == first.time_ns == 0 and again.seq == first.seq + 1
    h.command(again, np.zeros(9))
    s = h.state()
    while s.time_ns == 0:  # a resend may have crossed the command
        s = h.state()
    assert s.time_ns == 1_000_000
    assert h.target.counts["resent"] >= 1


def test_realtime_watchdog_brakes_and_releases(harness) -> None:
    h = harness(mode="realtime", command_timeout_ms=300.0)
    s = h.state()
    assert s.braked and not s.flags & hp.FLAG_WATCHDOG  # braked until the first command
    released = None
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:  # answer every state until one shows the release
        s = h.state()
        if not s.braked:
            released = s
            break
        h.command(s, np.full(9, 1.0))
    assert released is not None, "the first commands did not release the brakes"
    assert released.applied_command_seq > 0
    # Stop commanding: the watchdog must put the arm in the safe state.
    deadline = time.monotonic() + 20.0
    safe = None
    while time.monotonic() < deadline:
        s = h.state()
        if s.flags & hp.FLAG_WATCHDOG:
            safe = s
            break
    assert safe is not None and safe.braked
    np.testing.assert_array_equal(safe.output_velocity[3:], 0.0)  # j4-j12 held
    np.testing.assert_array_equal(safe.motor_velocity[3:], 0.0)
    assert h.target.counts["safe_state_entries"] >= 1  # more if this host stalled 300 ms
    assert any("safe state" in t for lv, t in h.logs if lv == "warn")
    # Torque in the safe state is the brakes', not the command's: zero motor torque.
    assert np.all(h.target.tau == 0.0)
    # Commands answering a state sent while braked release the brakes again.
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        s = h.state()
        if not s.braked:
            break
        h.command(s, np.zeros(9))
    assert not s.braked and not s.flags & hp.FLAG_WATCHDOG


def _recrc(data: bytes) -> bytes:
    return data[:-4] + struct.pack("<I", zlib.crc32(data[:-4]))


def test_bad_commands_are_dropped_and_counted(harness) -> None:
    h = harness(mode="stepped", resend_ms=100.0)
    s = h.state()
    good = h.command(s, np.zeros(9), seq=1000)  # a valid one to compare with (answers s)
    t = h.target
    # Wait until it is taken, then send the bad ones, each answering the new state.
    s = h.state()
    while s.time_ns == 0:
        s = h.state()
    before = dict(t.drops)
    foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    foreign.bind(("127.0.0.1", 0))
    try:
        base = hp.CommandPacket(
            seq=2000, state_seq=s.seq, state_time_ns=s.time_ns, session=s.session
        )
        valid = hp.encode_command(base)
        foreign.sendto(valid, h.target_addr)  # a stranger: sender
        bad = {
            "size": [valid[:-1], valid + b"\0"],
            "magic": [b"JEMS" + valid[4:]],
            "version": [_recrc(valid[:4] + struct.pack("<H", 9) + valid[6:])],
            "crc": [valid[:50] + bytes([valid[50] ^ 0x10]) + valid[51:]],
            "session": [
                hp.encode_command(
                    hp.CommandPacket(
                        seq=2001, state_seq=s.seq, state_time_ns=s.time_ns, session=s.session ^ 1
                    )
                )
            ],
            "duplicate": [good],  # sequence 1000 is the last one taken
            "stale": [
                hp.encode_command(
                    hp.CommandPacket(
                        seq=500, state_seq=s.seq, state_time_ns=s.time_ns, session=s.session
                    )
                )
            ],
            "unknown_state": [
                hp.encode_command(
                    hp.CommandPacket(
                        seq=2002, state_seq=s.seq + 50, state_time_ns=0, session=s.session
                    )
                )
            ],
            "limit": [
                hp.encode_command(
                    hp.CommandPacket(
                        seq=2003,
                        state_seq=s.seq,
                        state_time_ns=s.time_ns,
                        tau=np.full(9, 1e7),
                        session=s.session,
                    )
                )
            ],
        }
        for datagrams in bad.values():
            for d in datagrams:
                h.bridge.sendto(d, h.target_addr)
        want = {r: len(v) for r, v in bad.items()}
        want["sender"] = 1
        total = sum(want.values())
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and sum(t.drops.values()) - sum(before.values()) < total:
            time.sleep(0.05)
        assert {r: t.drops[r] - before[r] for r in want} == want
    finally:
        foreign.close()
    # None of them moved the arm on: the target still waits at the same state.
    assert t.k == 1
    s2 = h.state()
    while s2.commands_dropped < total:  # states sent before the last drop was counted
        s2 = h.state()
    assert s2.time_ns == s.time_ns
    assert s2.commands_dropped == total
