"""``jem_hil_bridge``: the plant's ROS interface, relayed to a target over UDP.

The controller cannot tell it from ``jem_plant``: same node namespace, same
topics and QoS (``joint_states``, ``motor_states``, ``/clock`` when
``publish_clock``, ``/diagnostics``; subscribes ``effort_command``), same
stamps (a state is stamped with the target time, an effort answers the stamp
of its state), same effort validation (:func:`jem_msgs_py.convert.effort_array`
with the plant's torque limit). The link is :mod:`jem_dynamics_sim.hil_protocol`
(``docs/hil-protocol.md``).

The target's clock drives the loop:

- every valid state packet with a newer target time -> ``motor_states``,
  ``joint_states`` (and ``/clock``) stamped with that time; a resend of the
  last state (same time, new sequence number, a stepped target's repeat)
  is not published again, but the command that answered it, if any, is sent
  again under a new sequence number (the first one may have been lost);
- every valid effort -> one command packet answering the state whose stamp the
  effort carries (an unknown stamp is rejected as ``rejected_stamp``); no
  command before the first valid state, none while the target is lost.

Dropped datagrams (counted as ``dropped_<reason>``): wrong size, magic or
version, bad CRC, non-finite values (decoder), a foreign sender (not
``target_address:target_port``), a stale or duplicate sequence number, a
foreign session (a restarted target is adopted only after the old one fell
silent). Gaps in the state sequence count as ``states_lost``.

Watchdog: no valid state for ``state_timeout_ms`` -> the target is lost: an
ERROR log and diagnostics level, and no command until states resume. The
target's own watchdog (its safe state) shows as ``target_braked`` /
``target_watchdog`` from its status flags.

Link figures on ``/diagnostics``: the bridge's latency (state received ->
its command sent, i.e. ROS and controller), the round trip measured by the
target (state sent -> its command received), the interarrival jitter of the
state stream (RFC 3550), and the target's command counters.

End: ``end_time`` > 0 or a state flagged END -> exit 0 once the command
answering that state is sent (or ``end_grace_s`` after it was published).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import socket
import sys
import threading
import time
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from jem_msgs_py import diagnostics, qos, stop, topics
from jem_msgs_py.convert import (
    ConversionError,
    effort_array,
    fill_joint_state,
    make_joint_state,
    ns_to_stamp,
    stamp_to_ns,
)
from jem_msgs_py.params import (
    EXIT_OK,
    ParamError,
    declare_parameters,
    load_model_parameter,
    node_main,
)

from . import hil_protocol as hp
from .hil_config import BRIDGE_SPECS, BridgeConfig, build_bridge_config

DESCRIPTION = (
    "Hardware-in-the-loop bridge: jem_plant's topics (joint_states, motor_states, "
    "effort_command, /diagnostics) relayed to and from a target over the HIL UDP protocol."
)
HARDWARE_ID = "jem_hil_link"
EFFORT_REASONS = ("nan", "inf", "names", "count", "missing", "limit", "stamp")
COUNTERS = (
    "states_received",
    "states_published",
    "states_resent",
    "states_before_ready",
    "states_lost",
    *(f"dropped_{r}" for r in hp.REASONS),
    "efforts_received",
    *(f"rejected_{r}" for r in EFFORT_REASONS),
    "efforts_before_state",
    "efforts_unsent",
    "commands_sent",
    "commands_resent",
    "late",
    "target_lost",
    "target_restarts",
    "resyncs",
)
WINDOW = 4096  # published states remembered for matching efforts [states]
POLL_S = 0.02  # receive-thread wake-up for the watchdog [s]


class BridgeNode(Node):
    """The bridge; ``run()`` spins until the end (or a signal) and returns the exit code."""

    def __init__(self) -> None:
        super().__init__(topics.HIL_BRIDGE_NODE, namespace=topics.DEFAULT_NAMESPACE)
        values = declare_parameters(self, BRIDGE_SPECS)
        model = load_model_parameter(values["urdf_path"])
        self.cfg: BridgeConfig = build_bridge_config(values, model)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(self.cfg.link.bind)
        except OSError as exc:
            self.sock.close()
            host, port = self.cfg.link.bind
            raise ParamError(
                f"parameters 'bind_address'/'port': cannot bind {host}:{port} ({exc.strerror})"
            ) from None
        self.sock.settimeout(POLL_S)
        self._lock = threading.Lock()
        self.counters = diagnostics.Counters(COUNTERS)
        self._last_log: dict[str, float] = {}
        self._seq = hp.SequenceCheck()
        self._time_behind = 0  # consecutive states older than the newest taken
        self._session: int | None = None
        self._last_valid_rx_ns: int | None = None
        self._lost = False
        self._ready = False
        self._published: collections.OrderedDict[int, tuple[int, int]] = (
            collections.OrderedDict()
        )  # target time [ns] -> (state seq, monotonic receive time [ns])
        self._last_time_ns = -1
        self._last_state: hp.StatePacket | None = None
        self._last_answer: tuple[int, np.ndarray] | None = None  # (time [ns], tau)
        self._cmd_seq = 0
        self._latency = hp.DelayStats()  # bridge: state received -> command sent
        self._target_rtt = hp.DelayStats()  # reported by the target
        self._jitter = hp.InterarrivalJitter()
        self._end_ns: int | None = None  # target time of the last state of the run
        self._end_published_at: float | None = None
        self._done = threading.Event()
        self._joint_msg = make_joint_state(0, topics.JOINT_NAMES)
        self._motor_msg = make_joint_state(0, topics.JOINT_NAMES)

        depth = self.cfg.qos_depth
        self._joint_pub = self.create_publisher(
            JointState, topics.JOINT_STATES, qos.stream_qos(depth=depth)
        )
        self._motor_pub = self.create_publisher(
            JointState, topics.MOTOR_STATES, qos.stream_qos(depth=depth)
        )
        self._clock_pub = (
            self.create_publisher(Clock, topics.CLOCK, qos.stream_qos(depth=depth))
            if self.cfg.publish_clock
            else None
        )
        self._diag_pub = self.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS
        )
        self._effort_sub = self.create_subscription(
            JointState, topics.EFFORT_COMMAND, self._on_effort, qos.stream_qos(depth=depth)
        )
        self.create_timer(self.cfg.diagnostics_period_s, self.publish_diagnostics)
        (bh, bp), (th, tp) = self.cfg.link.bind, self.cfg.link.peer
        self.get_logger().info(f"listening on {bh}:{bp}, target {th}:{tp}")

    # -- helpers ---------------------------------------------------------------
    def _count(self, name: str, n: int = 1) -> None:
        with self._lock:
            self.counters.add(name, n)

    def _warn_throttled(self, kind: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_log.get(kind, -np.inf) >= self.cfg.log_throttle_s:
            self._last_log[kind] = now
            self.get_logger().warning(text)

    def _send(self, state_seq: int, time_ns: int, tau: np.ndarray) -> None:
        """One command packet (caller holds the lock)."""
        assert self._session is not None
        self._cmd_seq += 1
        packet = hp.CommandPacket(
            seq=self._cmd_seq,
            state_seq=state_seq,
            state_time_ns=time_ns,
            tau=tau,
            session=self._session,
        )
        try:
            self.sock.sendto(hp.encode_command(packet), self.cfg.link.peer)
        except OSError as exc:  # e.g. the target's port is closed (ICMP)
            self._warn_throttled("send", f"command not sent: {exc.strerror or exc}")

    # -- efforts (executor thread) -------------------------------------------
    def _on_effort(self, msg: JointState) -> None:
        self._count("efforts_received")
        try:
            tau = effort_array(msg, topics.ACTIVE_JOINT_NAMES, self.cfg.torque_limit)
        except ConversionError as exc:
            self._count(f"rejected_{exc.reason}")
            self._warn_throttled(exc.reason, f"effort rejected ({exc.reason}): {exc}")
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        with self._lock:
            if self._last_state is None:
                self.counters.add("efforts_before_state")
                return
            if self._lost:
                self.counters.add("efforts_unsent")
                return
            entry = self._published.get(stamp_ns)
            if entry is None:
                self.counters.add("rejected_stamp")
                self._warn_throttled(
                    "stamp", f"effort rejected (stamp): {stamp_ns} ns is no published state"
                )
                return
            state_seq, rx_ns = entry
            if stamp_ns < self._last_time_ns:
                self.counters.add("late")
            # Answer the newest packet of that state (a stepped target's resend has a new seq).
            if stamp_ns == self._last_time_ns and self._last_state is not None:
                state_seq = self._last_state.seq
            self._send(state_seq, stamp_ns, tau)
            self.counters.add("commands_sent")
            self._latency.add(time.monotonic_ns() - rx_ns)
            self._last_answer = (stamp_ns, tau)
            if self._end_ns is not None and stamp_ns >= self._end_ns:
                self._done.set()

    # -- states (receive thread) -----------------------------------------------
    def _drop(self, reason: str, text: str) -> None:
        self._count(f"dropped_{reason}")
        self._warn_throttled(reason, f"state dropped ({reason}): {text}")

    def _on_datagram(self, data: bytes, sender: tuple[str, int], rx_ns: int) -> None:
        self._count("states_received")
        if sender[:2] != self.cfg.link.peer:
            self._drop("sender", f"from {sender[0]}:{sender[1]}")
            return
        try:
            state = hp.decode_state(data)
        except hp.ProtocolError as exc:
            self._drop(exc.reason, str(exc))
            return
        with self._lock:
            if self._session is None:
                self._session = state.session
            elif state.session != self._session:
                if not self._lost:
                    self.counters.add("dropped_session")
                    return
                # The old target fell silent and a new one speaks: adopt it.
                self.get_logger().warning(
                    f"target restarted (session {self._session:#x} -> {state.session:#x})"
                )
                self.counters.add("target_restarts")
                self._session = state.session
                self._seq.reset()
                self._jitter.reset()
                self._published.clear()
                self._last_time_ns = -1
                self._last_answer = None
            resyncs = self._seq.resyncs
            order = self._seq.check(state.seq)
            if order is not None:
                self.counters.add(f"dropped_{order}")
                return
            if self._seq.resyncs != resyncs:
                self.counters.add("resyncs")
                self.get_logger().warning(
                    f"state sequence resynchronised at {state.seq} after a run of rejected states"
                )
            self.counters.add("states_lost", self._seq.lost - self.counters["states_lost"])
            self._last_valid_rx_ns = rx_ns
            if self._lost:
                self._lost = False
                self.get_logger().info("target states resumed: commanding again")
            if not self._ready:
                self.counters.add("states_before_ready")
                return
            self._jitter.add(state.time_ns, rx_ns)
            new_command = state.applied_command_seq and (
                self._last_state is None
                or state.applied_command_seq != self._last_state.applied_command_seq
            )
            if new_command and state.round_trip_ns >= 0:
                self._target_rtt.add(state.round_trip_ns)
            if state.time_ns == self._last_time_ns:
                self._last_state = state
                self.counters.add("states_resent")
                if self._last_answer is not None and self._last_answer[0] == state.time_ns:
                    self._send(state.seq, state.time_ns, self._last_answer[1])
                    self.counters.add("commands_resent")
                return
            if state.time_ns < self._last_time_ns:
                # A run of states older than the newest taken: that one (its time) was
                # bad, or the target's clock restarted; follow the target, as for seq.
                self._time_behind += 1
                if self._time_behind < hp.SEQ_RESYNC_AFTER:
                    self.counters.add("dropped_stale")
                    return
                self.counters.add("resyncs")
                self.get_logger().warning(
                    f"state time resynchronised at {state.time_ns} ns after a run of older states"
                )
                self._published.clear()
            self._time_behind = 0
            self._last_state = state
            self._last_time_ns = state.time_ns
            self._published[state.time_ns] = (state.seq, rx_ns)
            if len(self._published) > WINDOW:
                self._published.popitem(last=False)
            end = state.flags & hp.FLAG_END or (
                self.cfg.end_time_ns and state.time_ns >= self.cfg.end_time_ns
            )
            if end and self._end_ns is None:
                self._end_ns = state.time_ns
                self._end_published_at = time.monotonic()
        self._publish(state)

    def _publish(self, s: hp.StatePacket) -> None:
        if self._clock_pub is not None:
            self._clock_pub.publish(Clock(clock=ns_to_stamp(s.time_ns)))
        # Messages are reused: publish() serialises them at once (one thread publishes).
        self._motor_pub.publish(
            fill_joint_state(
                self._motor_msg, s.time_ns, s.motor_position, s.motor_velocity, s.joint_effort
            )
        )
        self._joint_pub.publish(
            fill_joint_state(
                self._joint_msg, s.time_ns, s.output_position, s.output_velocity, s.joint_effort
            )
        )
        self._count("states_published")

    def _watchdog(self, now_ns: int) -> None:
        with self._lock:
            since = self._last_valid_rx_ns
            if self._lost or since is None or now_ns - since <= self.cfg.state_timeout_ns:
                return
            self._lost = True
            self.counters.add("target_lost")
        self.get_logger().error(
            f"target lost: no valid state for {self.cfg.state_timeout_ns * 1e-6:g} ms; "
            "commands stopped"
        )

    def receive_loop(self, rx_stop: threading.Event) -> None:
        while not rx_stop.is_set():
            try:
                data, sender = self.sock.recvfrom(2048)
            except TimeoutError:
                data = None
            except OSError:  # ICMP port unreachable from an earlier send
                data = None
            if data is not None:
                self._on_datagram(data, sender, time.monotonic_ns())
            self._watchdog(time.monotonic_ns())
            if self._end_published_at is not None and (
                time.monotonic() - self._end_published_at > self.cfg.end_grace_s
            ):
                self._done.set()

    # -- diagnostics -----------------------------------------------------------
    def publish_diagnostics(self) -> None:
        with self._lock:
            counts = self.counters.as_dict()
            state, lost = self._last_state, self._lost
            figures = {
                **self._latency.as_ms("latency_bridge"),
                **self._target_rtt.as_ms("latency_target"),
                "jitter_ms": self._jitter.jitter_ns * 1e-6,
                "jitter_max_ms": self._jitter.max_abs_ns * 1e-6,
            }
        flags = state.flags if state is not None else 0
        braked = bool(flags & hp.FLAG_BRAKED)
        drops = any(counts[f"dropped_{r}"] for r in hp.REASONS)
        rejects = any(counts[f"rejected_{r}"] for r in EFFORT_REASONS)
        if lost:
            level, message = diagnostics.ERROR, "target lost: no valid state, commands stopped"
        elif flags & hp.FLAG_WATCHDOG:
            level, message = diagnostics.ERROR, "target in safe state (its command watchdog)"
        elif state is None:
            level, message = diagnostics.WARN, "waiting for the first valid state"
        elif braked:
            level, message = diagnostics.WARN, "target braked, waiting for commands"
        elif drops or rejects or counts["states_lost"]:
            level, message = diagnostics.WARN, "running; some packets lost or dropped"
        else:
            level, message = diagnostics.OK, "running"
        values: dict[str, Any] = {
            "link": "lost" if lost else ("up" if state is not None else "waiting"),
            "target_mode": "stepped" if flags & hp.FLAG_STEPPED else "realtime",
            "target_time_s": state.time_ns * 1e-9 if state is not None else 0.0,
            "target_braked": braked,
            "target_watchdog": bool(flags & hp.FLAG_WATCHDOG),
            "safe_state": braked,
            **counts,
            **figures,
            "target_commands_received": state.commands_received if state else 0,
            "target_commands_dropped": state.commands_dropped if state else 0,
            "target_commands_lost": state.commands_lost if state else 0,
            "target_overruns": state.overruns if state else 0,
        }
        status = diagnostics.diagnostic_status(
            f"{self.get_name()}: hil link", level, message, values, HARDWARE_ID
        )
        self._diag_pub.publish(
            # The suite's clock: the target time of the newest state (as its stamps).
            diagnostics.diagnostic_array(ns_to_stamp(max(self._last_time_ns, 0)), [status])
        )

    # -- run -------------------------------------------------------------------
    def _peers_ready(self) -> bool:
        if self._effort_sub.get_publisher_count() < 1:
            return False
        if self._joint_pub.get_subscription_count() < self.cfg.min_subscribers:
            return False
        # Every reader the graph shows must be matched, or it misses the first state.
        for pub in (self._joint_pub, self._motor_pub, self._clock_pub):
            if pub is not None and pub.get_subscription_count() < self.count_subscribers(
                pub.topic_name
            ):
                return False
        return True

    def run(self, executor: Any) -> int:
        rx_stop = threading.Event()
        failure: list[BaseException] = []

        def loop() -> None:
            try:
                self.receive_loop(rx_stop)
            except BaseException as exc:  # reported by the main thread
                failure.append(exc)
                self._done.set()

        thread = threading.Thread(target=loop, name="jem_hil_rx", daemon=True)
        thread.start()
        try:
            while not self._peers_ready() and not self._done.is_set():
                stop.raise_if_stopped(self.context)
                executor.spin_once(timeout_sec=0.05)
            with self._lock:
                self._ready = True
            self.get_logger().info("peers matched: relaying target states")
            while not self._done.is_set():
                stop.raise_if_stopped(self.context)
                executor.spin_once(timeout_sec=0.05)
        finally:
            rx_stop.set()
            thread.join(timeout=1.0)
        if failure:
            raise failure[0]
        self.get_logger().info("end of the run reached")
        self.finish()
        return EXIT_OK

    def finish(self) -> None:
        """Last diagnostics; wait (up to 1 s) until reliable readers acknowledged the states."""
        self.publish_diagnostics()
        limit = Duration(seconds=1.0)
        for pub in (self._joint_pub, self._motor_pub, self._clock_pub, self._diag_pub):
            if pub is not None:
                pub.wait_for_all_acked(limit)


def run(options: argparse.Namespace | None, argv: list[str]) -> int:
    """Body of ``jem_hil_bridge`` under :func:`jem_msgs_py.params.node_main`."""
    node = BridgeNode()
    executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        return node.run(executor)
    finally:
        # Final figures also when stopped by a signal (the context may be gone already).
        with contextlib.suppress(Exception):
            node.publish_diagnostics()
        executor.shutdown(timeout_sec=0.5)
        node.sock.close()
        node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    """Console script ``jem_hil_bridge``."""
    return node_main(topics.HIL_BRIDGE_NODE, BRIDGE_SPECS, DESCRIPTION, run, argv)


if __name__ == "__main__":
    sys.exit(main())
