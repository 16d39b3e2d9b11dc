"""The HIL UDP protocol: layout, round trip, CRC, fuzzed decoder, receiver checks (no ROS)."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jem_dynamics_sim import hil_protocol as hp


def _state(seq: int = 7, time_ns: int = 123_000_000) -> hp.StatePacket:
    rng = np.random.default_rng(seq)
    v = rng.normal(size=(5, 12))
    return hp.StatePacket(
        seq=seq,
        time_ns=time_ns,
        output_position=v[0],
        output_velocity=v[1],
        motor_position=v[2],
        motor_velocity=v[3],
        joint_effort=v[4],
        flags=hp.FLAG_BRAKED | hp.FLAG_STEPPED,
        session=0xDEADBEEF,
        applied_command_seq=5,
        round_trip_ns=1_234_567,
        commands_received=10,
        commands_dropped=2,
        commands_lost=1,
        overruns=3,
    )


def _command(seq: int = 3) -> hp.CommandPacket:
    return hp.CommandPacket(
        seq=seq,
        state_seq=9,
        state_time_ns=456_000_000,
        tau=np.linspace(-5.0, 5.0, 9),
        flags=0,
        session=0xDEADBEEF,
    )


def test_sizes_are_fixed_and_documented() -> None:
    # 60-byte header + 60 float64 + CRC; 36-byte header + 9 float64 + CRC.
    assert hp.STATE_SIZE == 60 + 60 * 8 + 4 == 544
    assert hp.COMMAND_SIZE == 36 + 9 * 8 + 4 == 112
    assert len(hp.encode_state(_state())) == hp.STATE_SIZE
    assert len(hp.encode_command(_command())) == hp.COMMAND_SIZE


def test_layout_is_little_endian_with_crc_over_the_rest() -> None:
    data = hp.encode_state(_state(seq=0x0102030405060708))
    assert data[:4] == b"JEMS"
    assert struct.unpack_from("<H", data, 4) == (hp.VERSION,)
    assert data[12:20] == bytes([8, 7, 6, 5, 4, 3, 2, 1])  # seq, little-endian
    assert struct.unpack_from("<I", data, hp.STATE_SIZE - 4) == (zlib.crc32(data[:-4]),)
    cmd = hp.encode_command(_command())
    assert cmd[:4] == b"JEMC"
    assert struct.unpack_from("<9d", cmd, 36) == tuple(np.linspace(-5.0, 5.0, 9))


def test_round_trip_is_exact() -> None:
    s = _state()
    back = hp.decode_state(hp.encode_state(s))
    for name in (
        "output_position",
        "output_velocity",
        "motor_position",
        "motor_velocity",
        "joint_effort",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name))  # float64: bitwise
    for name in (
        "seq",
        "time_ns",
        "flags",
        "session",
        "applied_command_seq",
        "round_trip_ns",
        "commands_received",
        "commands_dropped",
        "commands_lost",
        "overruns",
    ):
        assert getattr(back, name) == getattr(s, name), name
    assert back.braked
    c = _command()
    cb = hp.decode_command(hp.encode_command(c))
    np.testing.assert_array_equal(cb.tau, c.tau)
    assert (cb.seq, cb.state_seq, cb.state_time_ns, cb.session) == (3, 9, 456_000_000, 0xDEADBEEF)


def test_encoder_refuses_what_it_cannot_carry() -> None:
    with pytest.raises(ValueError, match="sequence"):
        hp.encode_command(hp.CommandPacket(seq=0, state_seq=1, state_time_ns=0))
    with pytest.raises(ValueError, match="expected 9"):
        hp.encode_command(hp.CommandPacket(seq=1, state_seq=1, state_time_ns=0, tau=np.zeros(8)))
    with pytest.raises(ValueError, match="negative"):
        hp.encode_state(_state(time_ns=-1))


@pytest.mark.parametrize(
    "decode,packet", [(hp.decode_state, _state), (hp.decode_command, _command)]
)
def test_every_single_bit_flip_is_rejected(decode, packet) -> None:
    data = bytearray(
        hp.encode_state(packet()) if decode is hp.decode_state else hp.encode_command(packet())
    )
    for i in range(len(data)):
        for bit in (0, 3, 7):
            bad = bytearray(data)
            bad[i] ^= 1 << bit
            with pytest.raises(hp.ProtocolError) as err:
                decode(bytes(bad))
            assert err.value.reason in ("magic", "version", "crc")


def _recrc(data: bytes) -> bytes:
    return data[:-4] + struct.pack("<I", zlib.crc32(data[:-4]))


def test_each_malformation_has_its_reason() -> None:
    good = hp.encode_state(_state())
    cases = {
        "size": [good[:-1], good + b"\0", b"", hp.encode_command(_command())],
        "magic": [b"XXXX" + good[4:], hp.encode_command(_command())[:4] + good[4:]],
        "version": [_recrc(good[:4] + struct.pack("<H", 2) + good[6:])],
        "crc": [good[:-4] + b"\0\0\0\0"],
        "value": [
            _recrc(good[:60] + struct.pack("<d", float("nan")) + good[68:]),
            _recrc(good[:60] + struct.pack("<d", float("inf")) + good[68:]),
            _recrc(good[:12] + struct.pack("<Q", 0) + good[20:]),  # sequence 0
            _recrc(good[:20] + struct.pack("<q", -5) + good[28:]),  # negative time
        ],
    }
    for reason, datagrams in cases.items():
        for d in datagrams:
            with pytest.raises(hp.ProtocolError) as err:
                hp.decode_state(d)
            assert err.value.reason == reason, (reason, str(err.value))
            assert str(err.value)
    cmd = hp.encode_command(_command())
    with pytest.raises(hp.ProtocolError, match="non-finite") as err:
        hp.decode_command(_recrc(cmd[:36] + struct.pack("<d", float("nan")) + cmd[44:]))
    assert err.value.reason == "value"
    with pytest.raises(hp.ProtocolError) as err:
        hp.decode_command(good)  # a state where a command belongs
    assert err.value.reason == "size"


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=700))
def test_fuzz_decoders_raise_only_protocol_errors(data: bytes) -> None:
    for decode in (hp.decode_state, hp.decode_command):
        try:
            decode(data)
        except hp.ProtocolError as exc:
            assert exc.reason in hp.DECODE_REASONS
            assert str(exc)


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(["state", "command"]),
    st.data(),
)
def test_fuzz_mutated_valid_packets_are_rejected_with_a_reason(
    kind: str, data: st.DataObject
) -> None:
    good = hp.encode_state(_state()) if kind == "state" else hp.encode_command(_command())
    decode = hp.decode_state if kind == "state" else hp.decode_command
    pos = data.draw(st.integers(0, len(good) - 1))
    value = data.draw(st.integers(0, 255).filter(lambda b: b != good[pos]))
    mutated = good[:pos] + bytes([value]) + good[pos + 1 :]
    with pytest.raises(hp.ProtocolError) as err:
        decode(mutated)
    assert err.value.reason in ("magic", "version", "crc")


@settings(max_examples=200, deadline=None)
@given(
    seq=st.integers(1, 2**64 - 1),
    time_ns=st.integers(0, 2**63 - 1),
    flags=st.integers(0, 0xFFFF),
    session=st.integers(0, 2**32 - 1),
    values=st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=9, max_size=9),
)
def test_fuzz_command_round_trip(seq, time_ns, flags, session, values) -> None:
    c = hp.CommandPacket(
        seq=seq,
        state_seq=seq,
        state_time_ns=time_ns,
        tau=np.array(values),
        flags=flags,
        session=session,
    )
    back = hp.decode_command(hp.encode_command(c))
    assert (back.seq, back.state_time_ns, back.flags, back.session) == (
        seq,
        time_ns,
        flags,
        session,
    )
    np.testing.assert_array_equal(back.tau, c.tau)


def test_sequence_check_counts_gaps_and_refuses_old() -> None:
    s = hp.SequenceCheck()
    assert s.check(1) is None
    assert s.check(2) is None
    assert s.check(2) == "duplicate"
    assert s.check(1) == "stale"
    assert s.check(5) is None
    assert s.lost == 2
    s.reset()
    assert s.check(1) is None
    assert s.lost == 2


def test_delay_stats_and_jitter() -> None:
    d = hp.DelayStats()
    assert d.as_ms("x")["x_last_ms"] == -1.0
    for ns in (1_000_000, 3_000_000):
        d.add(ns)
    assert d.as_ms("x") == {"x_count": 2, "x_mean_ms": 2.0, "x_max_ms": 3.0, "x_last_ms": 3.0}
    j = hp.InterarrivalJitter()
    for k in range(100):  # constant transit: no jitter, whatever the clock offset
        j.add(k * 1_000_000, 5_000_000_000 + k * 1_000_000)
    assert j.jitter_ns == 0.0
    j.add(100 * 1_000_000, 5_000_000_000 + 100 * 1_000_000 + 1_600_000)  # one late by 1.6 ms
    assert j.max_abs_ns == 1_600_000
    assert j.jitter_ns == pytest.approx(100_000)  # 1.6 ms / 16
