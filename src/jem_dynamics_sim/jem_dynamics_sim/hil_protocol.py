"""The hardware-in-the-loop UDP protocol, version 1 (pure Python, no ROS).

Two fixed-size, little-endian datagrams (``docs/hil-protocol.md``):

- a **state** packet, target -> bridge, one per target sample: the target's
  time [ns], output-side and motor-side positions [rad] and velocities
  [rad/s] of j1..j12, measured joint torques [N m] of j1..j12, status flags,
  and the target's own link figures (round trip it measured, commands it
  received, dropped and missed);
- a **command** packet, bridge -> target, one per controller effort: the
  sequence number and time of the state it answers and the 9 torques [N m] of
  j4..j12.

Every packet starts with a 4-byte magic, a ``uint16`` version and ``uint16``
flags, carries a ``uint64`` sequence number (1, 2, ... per sender and
session) and a ``uint32`` session id, and ends with the CRC-32 (``zlib.crc32``,
the IEEE 802.3 polynomial) of every byte before the CRC field. Floats are
IEEE 754 binary64.

:func:`decode_state` and :func:`decode_command` check, in this order, the size,
the magic, the version, the CRC and the values (finite floats, time >= 0,
sequence >= 1), and raise :class:`ProtocolError` -- never anything else --
whose ``reason`` names the first check that failed (:data:`REASONS`).
Sequence order (stale, duplicate, ahead: :class:`SequenceCheck`) and the
sender's address are the receiver's business: they need its state.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

VERSION = 1
STATE_MAGIC = b"JEMS"
COMMAND_MAGIC = b"JEMC"
N_JOINTS = 12
N_ACTIVE = 9

# State flags (bit values); reserved bits are sent as 0 and ignored on receipt.
FLAG_BRAKED = 1 << 0  # brakes on j4..j12, zero motor torque (the target's safe state)
FLAG_WATCHDOG = 1 << 1  # the target's command watchdog tripped (no valid command in time)
FLAG_END = 1 << 2  # the last state of the run (the target stops after it)
FLAG_STEPPED = 1 << 3  # the target advances one step per command (not real time)
FLAG_OVERRUN = 1 << 4  # this sample started more than one period late
# Command flags.
FLAG_CMD_END = 1 << 0  # the bridge stops commanding after this one

# Reasons a datagram is rejected; the receivers count each under ``dropped_<reason>``.
DECODE_REASONS = ("size", "magic", "version", "crc", "value")
RECEIVER_REASONS = ("stale", "duplicate", "ahead", "sender", "session")
REASONS = DECODE_REASONS + RECEIVER_REASONS

# magic, version, flags, session, seq, target time [ns], last applied command seq,
# round trip [ns] (-1 = none), commands received, dropped, lost, overruns (all since start).
_STATE_HEAD = struct.Struct("<4sHHIQqQqIIII")
_STATE_BODY = struct.Struct(f"<{5 * N_JOINTS}d")
# magic, version, flags, session, seq, answered state seq, answered state time [ns].
_COMMAND_HEAD = struct.Struct("<4sHHIQQq")
_COMMAND_BODY = struct.Struct(f"<{N_ACTIVE}d")
_CRC = struct.Struct("<I")

STATE_SIZE = _STATE_HEAD.size + _STATE_BODY.size + _CRC.size  # 544 bytes
COMMAND_SIZE = _COMMAND_HEAD.size + _COMMAND_BODY.size + _CRC.size  # 112 bytes
_U32 = 2**32 - 1
_U64 = 2**64 - 1


class ProtocolError(ValueError):
    """A datagram that is not a valid packet; ``reason`` is one of :data:`DECODE_REASONS`."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


def _vec(x: object, n: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.size != n:
        raise ValueError(f"{what}: expected {n} values, got {a.size}")
    return a


@dataclass(frozen=True, eq=False)
class StatePacket:
    """One target sample (arrays (12,), joint order j1..j12)."""

    seq: int
    time_ns: int  # target time [ns]
    output_position: np.ndarray  # [rad]
    output_velocity: np.ndarray  # [rad/s]
    motor_position: np.ndarray  # [rad]
    motor_velocity: np.ndarray  # [rad/s]
    joint_effort: np.ndarray  # [N m] measured joint torque
    flags: int = 0
    session: int = 0
    applied_command_seq: int = 0  # 0 = no command applied yet
    round_trip_ns: int = -1  # target-measured: state sent -> its answer received
    commands_received: int = 0
    commands_dropped: int = 0
    commands_lost: int = 0  # gaps in the command sequence
    overruns: int = 0
    version: int = VERSION

    @property
    def braked(self) -> bool:
        return bool(self.flags & FLAG_BRAKED)


@dataclass(frozen=True, eq=False)
class CommandPacket:
    """One effort for the target: torques (9,) [N m] of j4..j12."""

    seq: int
    state_seq: int  # the state packet it answers
    state_time_ns: int  # that state's target time [ns]
    tau: np.ndarray = field(default_factory=lambda: np.zeros(N_ACTIVE))
    flags: int = 0
    session: int = 0
    version: int = VERSION


def _check_header_ints(seq: int, session: int, flags: int, time_ns: int) -> None:
    if not 1 <= seq <= _U64:
        raise ValueError(f"sequence {seq} out of range 1..2^64-1")
    if not 0 <= session <= _U32:
        raise ValueError(f"session {session} out of range 0..2^32-1")
    if not 0 <= flags <= 0xFFFF:
        raise ValueError(f"flags {flags} out of range 0..0xffff")
    if time_ns < 0:
        raise ValueError(f"time {time_ns} ns is negative")
    if time_ns >= 2**63:  # an int64 on the wire
        raise ValueError(f"time {time_ns} ns out of range 0..2^63-1")


def _sat32(n: int) -> int:
    return min(max(int(n), 0), _U32)


def encode_state(p: StatePacket) -> bytes:
    """The datagram of ``p`` (:data:`STATE_SIZE` bytes); ``ValueError`` on unencodable fields.

    The counters saturate at 2^32 - 1 rather than wrap.
    """
    _check_header_ints(p.seq, p.session, p.flags, p.time_ns)
    head = _STATE_HEAD.pack(
        STATE_MAGIC,
        p.version,
        p.flags,
        p.session,
        p.seq,
        p.time_ns,
        p.applied_command_seq,
        p.round_trip_ns,
        _sat32(p.commands_received),
        _sat32(p.commands_dropped),
        _sat32(p.commands_lost),
        _sat32(p.overruns),
    )
    body = _STATE_BODY.pack(
        *_vec(p.output_position, N_JOINTS, "output_position"),
        *_vec(p.output_velocity, N_JOINTS, "output_velocity"),
        *_vec(p.motor_position, N_JOINTS, "motor_position"),
        *_vec(p.motor_velocity, N_JOINTS, "motor_velocity"),
        *_vec(p.joint_effort, N_JOINTS, "joint_effort"),
    )
    data = head + body
    return data + _CRC.pack(zlib.crc32(data))


def encode_command(p: CommandPacket) -> bytes:
    """The datagram of ``p`` (:data:`COMMAND_SIZE` bytes); ``ValueError`` on unencodable fields."""
    _check_header_ints(p.seq, p.session, p.flags, p.state_time_ns)
    if not 0 <= p.state_seq <= _U64:
        raise ValueError(f"state sequence {p.state_seq} out of range")
    head = _COMMAND_HEAD.pack(
        COMMAND_MAGIC, p.version, p.flags, p.session, p.seq, p.state_seq, p.state_time_ns
    )
    data = head + _COMMAND_BODY.pack(*_vec(p.tau, N_ACTIVE, "tau"))
    return data + _CRC.pack(zlib.crc32(data))


def _check_frame(data: bytes, size: int, magic: bytes, what: str) -> memoryview:
    """Size, magic, version and CRC of a datagram, in that order."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError("size", f"{what}: not a byte string ({type(data).__name__})")
    view = memoryview(data).cast("B")
    if len(view) != size:
        raise ProtocolError("size", f"{what}: {len(view)} bytes, expected {size}")
    if bytes(view[:4]) != magic:
        raise ProtocolError("magic", f"{what}: magic {bytes(view[:4])!r}, expected {magic!r}")
    (version,) = struct.unpack_from("<H", view, 4)
    if version != VERSION:
        raise ProtocolError("version", f"{what}: version {version}, expected {VERSION}")
    (crc,) = _CRC.unpack_from(view, size - _CRC.size)
    actual = zlib.crc32(view[: size - _CRC.size])
    if crc != actual:
        raise ProtocolError("crc", f"{what}: CRC {crc:#010x}, computed {actual:#010x}")
    return view


def decode_state(data: bytes) -> StatePacket:
    """The :class:`StatePacket` in ``data``; :class:`ProtocolError` if it is not a valid one."""
    view = _check_frame(data, STATE_SIZE, STATE_MAGIC, "state packet")
    (_, version, flags, session, seq, time_ns, applied, rtt, rx, dropped, lost, overruns) = (
        _STATE_HEAD.unpack_from(view, 0)
    )
    values = np.array(_STATE_BODY.unpack_from(view, _STATE_HEAD.size))
    if not np.all(np.isfinite(values)):
        bad = int(np.flatnonzero(~np.isfinite(values))[0])
        raise ProtocolError("value", f"state packet: non-finite value at float {bad}")
    if seq == 0:
        raise ProtocolError("value", "state packet: sequence 0 (sequences start at 1)")
    if time_ns < 0:
        raise ProtocolError("value", f"state packet: negative target time {time_ns} ns")
    v = values.reshape(5, N_JOINTS)
    return StatePacket(
        seq=seq,
        time_ns=time_ns,
        output_position=v[0].copy(),
        output_velocity=v[1].copy(),
        motor_position=v[2].copy(),
        motor_velocity=v[3].copy(),
        joint_effort=v[4].copy(),
        flags=flags,
        session=session,
        applied_command_seq=applied,
        round_trip_ns=rtt,
        commands_received=rx,
        commands_dropped=dropped,
        commands_lost=lost,
        overruns=overruns,
        version=version,
    )


def decode_command(data: bytes) -> CommandPacket:
    """The :class:`CommandPacket` in ``data``; :class:`ProtocolError` if it is not a valid one."""
    view = _check_frame(data, COMMAND_SIZE, COMMAND_MAGIC, "command packet")
    _, version, flags, session, seq, state_seq, state_time_ns = _COMMAND_HEAD.unpack_from(view, 0)
    tau = np.array(_COMMAND_BODY.unpack_from(view, _COMMAND_HEAD.size))
    if not all(math.isfinite(x) for x in tau):
        raise ProtocolError("value", "command packet: non-finite torque")
    if seq == 0:
        raise ProtocolError("value", "command packet: sequence 0 (sequences start at 1)")
    if state_time_ns < 0:
        raise ProtocolError("value", f"command packet: negative state time {state_time_ns} ns")
    return CommandPacket(
        seq=seq,
        state_seq=state_seq,
        state_time_ns=state_time_ns,
        tau=tau,
        flags=flags,
        session=session,
        version=version,
    )


# A newer packet may skip at most this many sequence numbers (lost on the link); one
# further ahead is dropped as ``ahead``, so a forged or corrupted 2^64-1 cannot make
# every genuine packet after it ``stale``.
SEQ_WINDOW = 1000
# After this many rejected packets in a row whose sequence numbers themselves climb
# (each within SEQ_WINDOW of the one before), the receiver takes the newest as its new
# reference: the sender restarted its numbering, or the number taken last was bad.
SEQ_RESYNC_AFTER = 8


class SequenceCheck:
    """Receiver-side order check of one sender's sequence numbers.

    ``check(seq)`` returns ``None`` for a new, newer packet (and counts the gap
    before it as lost), ``"duplicate"`` / ``"stale"`` for a repeat of the newest
    or an older one, ``"ahead"`` for one more than ``window`` past the newest.
    Packets that arrive out of order are thereby dropped: a controller wants the
    newest sample, not an old one late.

    No single packet can lock the link out: a run of ``resync_after`` rejected
    packets in a row that climb steadily (each newer than the one before, by at
    most ``window``: a genuine sender, as seen after a forged or corrupted
    number was taken, or after the sender restarted its numbering) is adopted,
    its last packet accepted (``resyncs`` + 1). Repeats of one number and
    random numbers do not climb. A burst of that many packets delayed on the
    link is followed too; the bridge still refuses their older sample times.
    The first packet after :meth:`reset` (a new session) is taken as it is.
    """

    def __init__(self, window: int = SEQ_WINDOW, resync_after: int = SEQ_RESYNC_AFTER) -> None:
        self.window = int(window)
        self.resync_after = int(resync_after)
        self.last = 0
        self.lost = 0
        self.resyncs = 0
        self._run_last = 0  # newest sequence of the current run of rejections
        self._run = 0  # length of that run (rejections that climbed)

    def reset(self) -> None:
        self.last = 0
        self._run_last = 0
        self._run = 0

    def check(self, seq: int) -> str | None:
        if self.last == 0 or self.last < seq <= self.last + self.window:
            if self.last:
                self.lost += seq - self.last - 1
            self.last = seq
            self._run = 0
            return None
        if seq == self.last:
            verdict = "duplicate"
        elif seq < self.last:
            verdict = "stale"
        else:
            verdict = "ahead"
        if self._run and self._run_last < seq <= self._run_last + self.window:
            self._run += 1
        else:
            self._run = 1
        self._run_last = seq
        if self._run >= self.resync_after:
            self.last = seq  # a steady sender: follow it (its gap is not counted as lost)
            self._run = 0
            self.resyncs += 1
            return None
        return verdict


class DelayStats:
    """Count, mean, maximum and last of a delay [ns] (a latency), for the diagnostics."""

    def __init__(self) -> None:
        self.count = 0
        self.total_ns = 0
        self.max_ns = 0
        self.last_ns = -1

    def add(self, delay_ns: int) -> None:
        delay_ns = max(int(delay_ns), 0)
        self.count += 1
        self.total_ns += delay_ns
        self.max_ns = max(self.max_ns, delay_ns)
        self.last_ns = delay_ns

    @property
    def mean_ns(self) -> float:
        return self.total_ns / self.count if self.count else 0.0

    def as_ms(self, prefix: str) -> dict[str, float | int]:
        """``{prefix}_count``, ``_mean_ms``, ``_max_ms``, ``_last_ms`` (``-1`` = none yet)."""
        return {
            f"{prefix}_count": self.count,
            f"{prefix}_mean_ms": self.mean_ns * 1e-6,
            f"{prefix}_max_ms": self.max_ns * 1e-6,
            f"{prefix}_last_ms": self.last_ns * 1e-6 if self.last_ns >= 0 else -1.0,
        }


class InterarrivalJitter:
    """Interarrival jitter of a stream stamped by its sender (RFC 3550, section 6.4.1).

    With send time S_i (the target time) and arrival time R_i (the receiver's
    monotonic clock) of packet i, D = (R_i - R_{i-1}) - (S_i - S_{i-1}) and
    J <- J + (|D| - J) / 16: a running mean deviation of the transit time [ns],
    independent of any offset between the two clocks. ``max_abs_ns`` is the
    largest |D| seen.
    """

    def __init__(self) -> None:
        self.jitter_ns = 0.0
        self.max_abs_ns = 0
        self._prev: tuple[int, int] | None = None

    def reset(self) -> None:
        self._prev = None

    def add(self, send_ns: int, arrival_ns: int) -> None:
        if self._prev is not None:
            d = abs((arrival_ns - self._prev[1]) - (send_ns - self._prev[0]))
            self.jitter_ns += (d - self.jitter_ns) / 16.0
            self.max_abs_ns = max(self.max_abs_ns, d)
        self._prev = (send_ns, arrival_ns)
