"""``jem_hil_target``: a stand-in hardware target behind the HIL protocol.

It runs the plant's physics (:class:`~jem_dynamics_sim.brakes.BrakedArm` of
RK4 eq. 17, and :class:`~jem_dynamics_sim.sensors.Sensors`) behind the UDP
protocol of :mod:`jem_dynamics_sim.hil_protocol`, as a rig or a hardware
simulator would: it sends one state packet per sample to ``jem_hil_bridge``
and applies the command packets it gets back. Its physics parameters are the
plant's (``jem_plant``'s names and defaults). The node is a ROS node only to
read its parameters; it publishes nothing (its link figures travel in the
state packets and the bridge publishes them).

Modes (``mode``):

realtime
    A 1 kHz loop on absolute deadlines (``time.monotonic_ns``). Between two
    deadlines it waits on the socket and takes every valid command; at the
    deadline it integrates one step with the newest valid command (zero-order
    hold), samples the sensors and sends state k (target time t_k = k dt).
    Starts braked, waiting for the first command. Torque watchdog: no valid
    command for ``command_timeout_ms`` -> **safe state**: zero motor torque and
    the brakes on j4..j12 (the macro arm keeps swinging on its flexible joints,
    damped), flags BRAKED | WATCHDOG in every state; a command answering a
    state sent after the brakes went on releases them.
stepped
    Sends state k and waits for a command answering it (same target time),
    then integrates one step with it: the trajectory is the plant's lockstep
    one, bit for bit. A state not answered within ``resend_ms`` is sent again
    under a new sequence number (same time), so a lost datagram costs a resend
    period, not the run. No valid command for ``stepped_timeout_s`` -> the same
    safe state (brakes on, time stands still), released as in realtime.

A command is valid when it decodes (size, magic, version, CRC, finite values),
comes from ``bridge_address:bridge_port``, carries this run's session id, has a
newer sequence number than the last one taken, answers a state this target
sent, and stays within ``torque_limit``; every other datagram is dropped and
counted (``commands_dropped`` in the state packets, the reason in the log).

``end_time`` > 0: the state at t = end_time carries flag END; the target exits
0 after it (stepped: after its answer). SIGINT/SIGTERM stop it (exit 0).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import random
import select
import socket
import sys
import time
from collections.abc import Callable

import numpy as np

from jem_msgs_py import stop
from jem_msgs_py.params import (
    EXIT_OK,
    ParamError,
    declare_parameters,
    load_model_parameter,
    node_main,
)

from . import hil_protocol as hp
from .brakes import BrakedArm
from .hil_config import TARGET_SPECS, TargetConfig, build_target_config
from .sensors import Sensors

NAME = "jem_hil_target"
DESCRIPTION = (
    "Stand-in hardware target: the simulated JEM-RMS/SFA (plant dynamics, 1 kHz real time "
    "or stepped) behind the HIL UDP protocol that jem_hil_bridge speaks."
)
SENT_WINDOW = 4096  # state sequence numbers remembered for the round trip [packets]
RESYNC_PERIODS = 50  # realtime: further behind than this, drop the backlog of deadlines
COMMAND_REASONS = (*hp.REASONS, "unknown_state", "limit")


class Target:
    """The target's loop, without ROS: physics + protocol on one UDP socket.

    ``log(level, text)`` receives the target's messages (``"info"``,
    ``"warn"``, ``"error"``).
    """

    def __init__(
        self,
        cfg: TargetConfig,
        model: object,
        log: Callable[[str, str], None],
        sock: socket.socket | None = None,
    ) -> None:
        self.cfg = cfg
        self.log = log
        p = cfg.plant
        self.arm = BrakedArm(model, p.plant, p.q0)  # type: ignore[arg-type]
        self.sensors = Sensors(p.sensors)
        self.sock = sock or socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if sock is None:
            try:
                self.sock.bind(cfg.link.bind)
            except OSError as exc:
                raise ParamError(
                    f"parameters 'bind_address'/'port': cannot bind {cfg.link.bind[0]}:"
                    f"{cfg.link.bind[1]} ({exc.strerror})"
                ) from None
        self.sock.setblocking(False)
        self.session = random.SystemRandom().randrange(1, 2**32)
        self.k = 0
        self.seq = 0
        self.cmd_seq = hp.SequenceCheck()
        self.sent: collections.OrderedDict[int, tuple[int, int]] = collections.OrderedDict()
        self.tau = np.zeros(hp.N_ACTIVE)  # [N m] held command
        self.applied_seq = 0
        self.last_valid_rx_ns: int | None = None
        self.braked_after_seq = 0  # release needs a command answering a newer state
        self.watchdog = False
        self.rtt = hp.DelayStats()
        self.counts = dict.fromkeys(
            ("received", "dropped", "overruns", "resent", "safe_state_entries"), 0
        )
        self.drops = dict.fromkeys(COMMAND_REASONS, 0)
        self._overrun_now = False
        self._last_log: dict[str, float] = {}

    # -- commands ------------------------------------------------------------
    def _drop(self, reason: str, text: str) -> None:
        self.counts["dropped"] += 1
        self.drops[reason] += 1
        now = time.monotonic()
        if now - self._last_log.get(reason, -1e9) >= 1.0:  # at most 1/s per reason
            self._last_log[reason] = now
            self.log("warn", f"command dropped ({reason}): {text}")

    def _take(self, data: bytes, sender: tuple[str, int], rx_ns: int) -> hp.CommandPacket | None:
        """The command in one datagram if it is valid, else ``None`` (counted)."""
        self.counts["received"] += 1
        if sender[:2] != self.cfg.link.peer:
            self._drop("sender", f"from {sender[0]}:{sender[1]}")
            return None
        try:
            cmd = hp.decode_command(data)
        except hp.ProtocolError as exc:
            self._drop(exc.reason, str(exc))
            return None
        if cmd.session != self.session:
            self._drop("session", f"session {cmd.session:#x}, this run is {self.session:#x}")
            return None
        sent = self.sent.get(cmd.state_seq)
        if sent is None or sent[0] != cmd.state_time_ns:
            self._drop("unknown_state", f"answers state {cmd.state_seq}, not sent recently")
            return None
        over = np.abs(cmd.tau) > self.cfg.plant.plant.torque_limit
        if over.any():
            i = int(np.flatnonzero(over)[0])
            self._drop("limit", f"j{i + 4} torque {cmd.tau[i]:.6g} N m beyond its limit")
            return None
        # Order last: an otherwise invalid packet must not advance the sequence.
        order = self.cmd_seq.check(cmd.seq)
        if order is not None:
            self._drop(order, f"sequence {cmd.seq} after {self.cmd_seq.last}")
            return None
        self.rtt.add(rx_ns - sent[1])
        self.last_valid_rx_ns = rx_ns
        return cmd

    def _receive(self, until_ns: int, first: bool = False) -> list[hp.CommandPacket]:
        """Valid commands received until ``until_ns`` (monotonic), waiting on the socket;
        with ``first``, return as soon as a datagram brought a valid one."""
        out: list[hp.CommandPacket] = []
        while True:
            wait_s = max(until_ns - time.monotonic_ns(), 0) * 1e-9
            ready, _, _ = select.select([self.sock], [], [], wait_s)
            if not ready:
                return out
            while True:  # drain what is queued
                try:
                    data, sender = self.sock.recvfrom(2048)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. ICMP port unreachable reported on a send
                    continue
                cmd = self._take(data, sender, time.monotonic_ns())
                if cmd is not None:
                    out.append(cmd)
            if (first and out) or time.monotonic_ns() >= until_ns:
                return out

    # -- brakes ----------------------------------------------------------------
    def _safe_state(self, timeout_ns: int, now_ns: int) -> None:
        """Torque watchdog: brakes on after ``timeout_ns`` without a valid command."""
        if self.arm.braked:
            return
        since = self.last_valid_rx_ns
        if since is None or now_ns - since <= timeout_ns:
            return
        self.arm.engage()
        self.watchdog = True
        self.braked_after_seq = self.seq
        self.tau = np.zeros(hp.N_ACTIVE)
        self.counts["safe_state_entries"] += 1
        self.log(
            "warn",
            f"safe state: no valid command for {timeout_ns * 1e-6:g} ms; "
            "zero torque, brakes on j4-j12",
        )

    def _apply(self, cmd: hp.CommandPacket) -> None:
        if self.arm.braked and cmd.state_seq > self.braked_after_seq:
            self.arm.release()
            self.watchdog = False
            self.log("info", "valid commands: brakes released, torque control resumed")
        if not self.arm.braked:
            self.tau = cmd.tau
            self.applied_seq = cmd.seq

    # -- states ----------------------------------------------------------------
    def send_state(self, end: bool = False) -> None:
        m = self.sensors.measure(self.arm, self.tau)  # type: ignore[arg-type]
        self.seq += 1
        t_ns = self.k * self.cfg.plant.dt_ns  # integer ns: no drift
        flags = (
            (hp.FLAG_BRAKED if self.arm.braked else 0)
            | (hp.FLAG_WATCHDOG if self.watchdog else 0)
            | (hp.FLAG_END if end else 0)
            | (hp.FLAG_STEPPED if self.cfg.mode == "stepped" else 0)
            | (hp.FLAG_OVERRUN if self._overrun_now else 0)
        )
        packet = hp.StatePacket(
            seq=self.seq,
            time_ns=t_ns,
            output_position=m.output_position,
            output_velocity=m.output_velocity,
            motor_position=m.motor_position,
            motor_velocity=m.motor_velocity,
            joint_effort=m.joint_effort,
            flags=flags,
            session=self.session,
            applied_command_seq=self.applied_seq,
            round_trip_ns=self.rtt.last_ns,
            commands_received=self.counts["received"],
            commands_dropped=self.counts["dropped"],
            commands_lost=self.cmd_seq.lost,
            overruns=self.counts["overruns"],
        )
        self.sent[self.seq] = (t_ns, time.monotonic_ns())
        if len(self.sent) > SENT_WINDOW:
            self.sent.popitem(last=False)
        # No bridge listening yet (ICMP unreachable): the watchdog covers it.
        with contextlib.suppress(OSError):
            self.sock.sendto(hp.encode_state(packet), self.cfg.link.peer)

    def _is_end(self) -> bool:
        end_step = self.cfg.plant.end_step
        return bool(end_step) and self.k >= end_step

    # -- loops -----------------------------------------------------------------
    def run(self, keep_going: Callable[[], bool]) -> int:
        self.log(
            "info",
            f"{self.cfg.mode} target, dt {self.cfg.plant.plant.dt:g} s, listening on "
            f"{self.cfg.link.bind[0]}:{self.cfg.link.bind[1]}, states to "
            f"{self.cfg.link.peer[0]}:{self.cfg.link.peer[1]}, session {self.session:#010x}",
        )
        if self.cfg.mode == "stepped":
            return self._run_stepped(keep_going)
        return self._run_realtime(keep_going)

    def _run_realtime(self, keep_going: Callable[[], bool]) -> int:
        period = self.cfg.plant.dt_ns
        self.arm.engage()  # brakes on until the first valid command, as the real arm
        self.braked_after_seq = 0
        deadline = time.monotonic_ns()
        self.send_state(end=self._is_end())
        while keep_going() and not self._is_end():
            deadline += period
            cmds = self._receive(deadline)
            now = time.monotonic_ns()
            self._overrun_now = now - deadline > period
            if self._overrun_now:
                self.counts["overruns"] += 1
                if now - deadline > RESYNC_PERIODS * period:
                    deadline = now  # a stall (e.g. suspended): do not burst to catch up
            if cmds:
                self._apply(cmds[-1])  # the newest valid command (zero-order hold)
            self._safe_state(self.cfg.command_timeout_ns, now)
            self.arm.step(self.tau if not self.arm.braked else np.zeros(hp.N_ACTIVE))
            self.k += 1
            self.send_state(end=self._is_end())
        return EXIT_OK

    def _run_stepped(self, keep_going: Callable[[], bool]) -> int:
        resend = self.cfg.resend_ns
        self.last_valid_rx_ns = time.monotonic_ns()  # the watchdog counts from the start
        while keep_going():
            end = self._is_end()
            self.send_state(end=end)
            t_ns = self.k * self.cfg.plant.dt_ns
            answer: hp.CommandPacket | None = None
            while answer is None and keep_going():
                for cmd in self._receive(time.monotonic_ns() + resend, first=True):
                    if cmd.state_time_ns == t_ns:
                        answer = cmd
                if answer is None:
                    self._safe_state(self.cfg.stepped_timeout_ns, time.monotonic_ns())
                    self.counts["resent"] += 1
                    self.send_state(end=end)  # same k, new sequence number
            if answer is None:
                break
            self._apply(answer)
            if end:
                break
            self.arm.step(self.tau if not self.arm.braked else np.zeros(hp.N_ACTIVE))
            self.k += 1
        return EXIT_OK

    def summary(self) -> str:
        drops = ", ".join(f"{r} {n}" for r, n in self.drops.items() if n) or "none"
        return (
            f"{self.k} steps, {self.seq} states sent ({self.counts['resent']} resent), "
            f"{self.counts['received']} commands received, dropped: {drops}; "
            f"lost {self.cmd_seq.lost}, overruns {self.counts['overruns']}, "
            f"safe-state entries {self.counts['safe_state_entries']}, round trip mean "
            f"{self.rtt.mean_ns * 1e-6:.3f} ms, max {self.rtt.max_ns * 1e-6:.3f} ms"
        )


def run(options: argparse.Namespace | None, argv: list[str]) -> int:
    """Body of ``jem_hil_target`` under :func:`jem_msgs_py.params.node_main`."""
    from rclpy.node import Node

    node = Node(NAME)
    try:
        values = declare_parameters(node, TARGET_SPECS)
        model = load_model_parameter(values["urdf_path"])
        cfg = build_target_config(values, model)
        logger = node.get_logger()

        def log(level: str, text: str) -> None:
            # One call site per severity: rclpy refuses to change it between calls.
            if level == "info":
                logger.info(text)
            elif level == "warn":
                logger.warning(text)
            else:
                logger.error(text)

        target = Target(cfg, model, log)
        try:
            # SIGINT/SIGTERM: the stop flag of node_main's handlers.
            code = target.run(lambda: stop.running(node.context))
        finally:
            target.sock.close()
            logger.info(target.summary())
        return code
    finally:
        node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    """Console script ``jem_hil_target``."""
    return node_main(NAME, TARGET_SPECS, DESCRIPTION, run, argv)


if __name__ == "__main__":
    sys.exit(main())
