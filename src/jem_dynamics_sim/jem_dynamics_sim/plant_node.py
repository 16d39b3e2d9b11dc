"""``jem_plant``: the simulated JEM-RMS/SFA as a ROS 2 node (a thin adapter).

The physics is :mod:`jem_dynamics_sim.dynamics` (RK4 of eq. 17),
:mod:`jem_dynamics_sim.sensors` and :mod:`jem_dynamics_sim.brakes`; this module
only moves their arrays on and off the wire (``docs/interfaces.md``):

- publishes ``joint_states`` (output-side encoders: position, velocity,
  effort = measured joint torque) and ``motor_states`` (motor-side
  resolvers), names ``j1``..``j12``, one sample per step;
- subscribes ``effort_command`` (names ``j4``..``j12``, ``effort`` [N m]);
  an effort with NaN/Inf, wrong names or count, or beyond the torque limit
  is rejected, counted and logged (rate-limited), never applied;
- publishes ``/diagnostics`` with its counters at ``diagnostics_period_s``.

The states and ``/clock`` are encoded straight to CDR (:class:`jem_msgs_py.cdr.FixedLayout`)
and published as bytes, the bytes rclpy would send for the same messages (padding zero).

Two timing modes (``mode``):

lockstep
    Waits until ``effort_command`` has a publisher and ``joint_states`` has
    ``lockstep_min_subscribers`` matched subscribers, then for k = 0, 1, ...:
    publishes ``/clock`` = t_k = k * dt and the states stamped t_k, waits for
    the effort stamped exactly t_k (others are counted as ``rejected_stamp``),
    integrates one step with it. The answer to state N = end_time / dt ends
    the run (exit 0); no answer within ``lockstep_timeout_s`` ends it with
    exit 1. Deterministic: the trajectory is the offline runner's, bit for bit.

realtime
    The node's thread runs a 1 kHz loop on absolute deadlines
    (``time.monotonic_ns``): each cycle takes the efforts waiting on the
    subscription, integrates one step with the latest valid effort (zero-order
    hold) and publishes the states stamped by the ROS clock (and, every
    ``diagnostics_period_s``, the diagnostics). With ``realtime_min_subscribers``
    the first cycle waits for that many readers of both state topics. Counts
    ``missing`` (a cycle without a new effort), ``on_time`` (an effort answering the
    newest state published, i.e. in that state's own cycle), ``late`` (an
    effort answering an older state than the newest one published) and
    ``overruns`` (a cycle started more than one period late), and the wake-up
    lateness of every cycle (``cycle_late_p99_us``, ``cycle_late_max_us`` in the
    diagnostics: the loop's jitter, :mod:`jem_dynamics_sim.cycle_stats`). No valid effort
    for ``effort_timeout_ms`` -> safe state: zero torque and the brakes on
    j4..j12 (:mod:`jem_dynamics_sim.brakes`), a WARN log and an ERROR
    diagnostics level; an effort answering a state published after the brakes
    went on releases them. The plant starts braked, waiting for its first
    effort, as the real arm would.

The effort reported for j4..j12 with state k is the torque held over the step
that ended at t_k (zero at k = 0), or the brake torque while braked.

One thread does everything. In lockstep it spins rclpy's
``SingleThreadedExecutor`` (the experimental EventsExecutor is not offered: it
crashes at shutdown, see ``docs/running.md``); in realtime it spins nothing and
takes the efforts itself at the start of each cycle.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from jem_msgs_py import diagnostics, qos, stop, topics
from jem_msgs_py.cdr import FixedLayout, pack_stamp
from jem_msgs_py.convert import (
    ConversionError,
    effort_array,
    make_joint_state,
    ns_to_stamp,
    stamp_to_ns,
)
from jem_msgs_py.params import (
    EXIT_FAILURE,
    EXIT_OK,
    declare_parameters,
    load_model_parameter,
    node_main,
)
from jem_msgs_py.rt_sched import apply as apply_rt_sched
from jem_msgs_py.take import SubscriptionWaiter, take_pending

from .brakes import BrakedArm
from .cycle_stats import LatenessHistogram
from .plant_config import PLANT_SPECS, PlantConfig, build_config
from .sensors import Sensors

DESCRIPTION = (
    "Simulated JEM-RMS/SFA plant: 12-joint flexible-joint dynamics (RK4, Pinocchio); "
    "publishes joint_states, motor_states and /clock, applies effort_command "
    "(lockstep or realtime)."
)
HARDWARE_ID = "jem_rms_sfa_sim"
REJECT_REASONS = ("nan", "inf", "names", "count", "missing", "limit", "stamp")
COUNTERS = (
    "steps",
    "states_published",
    "efforts_received",
    "efforts_applied",
    *(f"rejected_{r}" for r in REJECT_REASONS),
    "on_time",
    "late",
    "missing",
    "overruns",
    "safe_state_entries",
)
RESYNC_PERIODS = 50  # realtime: further behind than this, drop the backlog of deadlines
# Realtime: efforts taken per cycle at most. Draining "until empty" never ended while a
# flood of junk efforts outran a loaded machine, and no state went out meanwhile; the
# rest waits for the next cycle (the subscription's depth bounds the backlog).
MAX_EFFORTS_PER_CYCLE = 64


@dataclass(frozen=True)
class _Effort:
    tau: np.ndarray  # [N m] (9,)
    stamp_ns: int  # header stamp: the state it answers
    rx_ns: int  # monotonic receive time


# [s] Wait for reliable readers' acknowledgements at the end of a run / after Ctrl-C.
ACK_WAIT_S = 5.0
ACK_WAIT_STOPPED_S = 0.5


class PlantNode(Node):
    """The plant node; ``run()`` runs the mode's loop and returns the exit code."""

    def __init__(self) -> None:
        super().__init__(topics.PLANT_NODE, namespace=topics.DEFAULT_NAMESPACE)
        values = declare_parameters(self, PLANT_SPECS)
        model = load_model_parameter(values["urdf_path"])
        self.cfg: PlantConfig = build_config(values, model)
        self.arm = BrakedArm(model, self.cfg.plant, self.cfg.q0)
        self.sensors = Sensors(self.cfg.sensors)
        self._limit = self.cfg.plant.torque_limit
        self.counters = diagnostics.Counters(COUNTERS)
        self.lateness = LatenessHistogram()  # realtime loop wake-up lateness
        self._last_log: dict[str, float] = {}
        self._tau = np.zeros(len(topics.ACTIVE_JOINT_NAMES))  # [N m] held torque
        self._k = 0
        self._last_stamp_ns = -1  # stamp of the newest state published
        # lockstep
        self._awaiting_ns: int | None = None
        self._answer: np.ndarray | None = None
        # realtime
        self._latest: _Effort | None = None
        self._fresh = 0
        self._braked_since_ns: int | None = None  # stamp of the last state before braking
        self._status_note = ""
        # The states (and /clock) go out as CDR bytes from fixed layouts: filling a
        # JointState and letting publish() convert it costs tens of us per message.
        zeros = np.zeros(len(topics.JOINT_NAMES))
        self._state_cdr = FixedLayout(
            make_joint_state(0, topics.JOINT_NAMES, zeros, zeros, zeros),
            ["header.stamp", "position", "velocity", "effort"],
        )
        self._clock_cdr = FixedLayout(Clock(), ["clock"])

        depth = self.cfg.qos_depth

        def publisher(msg_type: Any, topic: str, profile: Any) -> Any:
            return self.create_publisher(msg_type, topic, profile)

        self._joint_pub = publisher(JointState, topics.JOINT_STATES, qos.stream_qos(depth=depth))
        self._motor_pub = publisher(JointState, topics.MOTOR_STATES, qos.stream_qos(depth=depth))
        self._clock_pub = (
            publisher(Clock, topics.CLOCK, qos.stream_qos(depth=depth))
            if self.cfg.mode == "lockstep"
            else None
        )
        self._diag_pub = publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        self._effort_sub = self.create_subscription(
            JointState,
            topics.EFFORT_COMMAND,
            self._on_effort,
            qos.stream_qos(depth=depth),
        )
        if self.cfg.mode == "lockstep":  # realtime publishes them from its loop
            self.create_timer(self.cfg.diagnostics_period_s, self.publish_diagnostics)
        end = f"{self.cfg.end_time:g} s" if self.cfg.end_step else "none"
        self.get_logger().info(
            f"mode {self.cfg.mode}, dt {self.cfg.plant.dt:g} s x {self.cfg.plant.substeps} RK4, "
            f"end time {end}"
        )

    # -- efforts -------------------------------------------------------------
    def _count(self, name: str) -> None:
        self.counters.add(name)

    def _warn_throttled(self, kind: str, text: str) -> None:
        """WARN at most once per ``log_throttle_s`` for each kind (the counters keep the rest)."""
        now = time.monotonic()
        if now - self._last_log.get(kind, -np.inf) >= self.cfg.log_throttle_s:
            self._last_log[kind] = now
            self.get_logger().warning(text)

    def _on_effort(self, msg: JointState) -> None:
        rx_ns = time.monotonic_ns()
        self._count("efforts_received")
        try:
            tau = effort_array(msg, topics.ACTIVE_JOINT_NAMES, self._limit)
        except ConversionError as exc:
            self._count(f"rejected_{exc.reason}")
            self._warn_throttled(exc.reason, f"effort rejected ({exc.reason}): {exc}")
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if self.cfg.mode == "lockstep":
            if stamp_ns != self._awaiting_ns or self._answer is not None:
                self._count("rejected_stamp")
                self._warn_throttled(
                    "stamp",
                    f"effort rejected (stamp): stamped {stamp_ns} ns, "
                    f"awaiting the answer to the state at {self._awaiting_ns} ns",
                )
                return
            self._answer = tau
            return
        if stamp_ns < self._last_stamp_ns:
            self.counters.add("late")
        elif stamp_ns == self._last_stamp_ns:  # taken before the next state went out
            self.counters.add("on_time")
        self._latest = _Effort(tau, stamp_ns, rx_ns)
        self._fresh += 1

    # -- states --------------------------------------------------------------
    def _publish_state(self, stamp_ns: int, tau: np.ndarray) -> None:
        m = self.sensors.measure(self.arm, tau)  # type: ignore[arg-type]  (duck-typed plant)
        stamp = pack_stamp(stamp_ns)
        if self._clock_pub is not None:
            self._clock_pub.publish(self._clock_cdr.pack(stamp, ()))
        pack = self._state_cdr.pack
        self._motor_pub.publish(pack(stamp, (m.motor_position, m.motor_velocity, m.joint_effort)))
        self._joint_pub.publish(pack(stamp, (m.output_position, m.output_velocity, m.joint_effort)))
        self._last_stamp_ns = stamp_ns
        self.counters.add("states_published")

    # -- diagnostics -----------------------------------------------------------
    def publish_diagnostics(self) -> None:
        counts = self.counters.as_dict()
        braked = self.cfg.mode == "realtime" and self.arm.braked
        if braked and counts["safe_state_entries"] > 0:
            level, message = diagnostics.ERROR, self._status_note
        elif braked:
            level, message = diagnostics.WARN, "brakes on, waiting for the first effort"
        elif any(counts[f"rejected_{r}"] for r in REJECT_REASONS):
            level, message = diagnostics.WARN, "running; some efforts were rejected"
        else:
            level, message = diagnostics.OK, "running"
        values: dict[str, Any] = {
            "mode": self.cfg.mode,
            "sim_time_s": self._k * self.cfg.dt_ns * 1e-9,
            "safe_state": braked,
            **counts,
        }
        if self.cfg.mode == "realtime":
            values["cycle_late_p99_us"] = round(self.lateness.quantile_us(0.99), 1)
            values["cycle_late_max_us"] = round(self.lateness.max_us, 1)
        status = diagnostics.diagnostic_status(
            f"{self.get_name()}: plant", level, message, values, HARDWARE_ID
        )
        # Stamped on the suite's clock, the newest state's stamp (sim time in lockstep), so
        # /diagnostics sits on the bag's timeline with every other topic.
        stamp = ns_to_stamp(max(self._last_stamp_ns, 0))
        self._diag_pub.publish(diagnostics.diagnostic_array(stamp, [status]))

    def finish(self) -> None:
        """Last diagnostics, then wait until every reliable reader has acknowledged what
        was published, so the recorder gets the final states: up to 5 s at the end of a
        run (a recorder on a busy host can be a second or more behind), 0.5 s in all
        after Ctrl-C (a reader that died unacknowledged must not hold the stop)."""
        self.publish_diagnostics()
        budget_s = ACK_WAIT_STOPPED_S if stop.requested() else ACK_WAIT_S
        deadline = time.monotonic() + budget_s
        for pub in (self._joint_pub, self._motor_pub, self._clock_pub, self._diag_pub):
            left = deadline - time.monotonic()
            if pub is not None and left > 0:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    # -- lockstep --------------------------------------------------------------
    def run_lockstep(self, executor: Any) -> int:
        """Publish a state, wait for the effort stamped with it, step; until the end time.

        The executor serves only the wait for the peers. In the run the loop takes the
        efforts itself and sleeps in one reused wait set on the effort subscription
        (:class:`jem_msgs_py.take.SubscriptionWaiter`): an executor wake-up costs ~190 us,
        as much as the rest of a cycle. The diagnostics go out from the loop on their
        period, as in realtime."""
        self._wait_for_peers(executor)
        waiter = SubscriptionWaiter(self.context, [self._effort_sub])
        try:
            return self._lockstep_loop(waiter)
        finally:
            waiter.destroy()

    def _lockstep_loop(self, waiter: SubscriptionWaiter) -> int:
        timeout = self.cfg.lockstep_timeout_s
        end_step = self.cfg.end_step
        diag_period = self.cfg.diagnostics_period_s
        next_diag = time.monotonic() + diag_period
        while True:
            stamp_ns = self._k * self.cfg.dt_ns  # integer ns: no drift
            self._awaiting_ns, self._answer = stamp_ns, None
            self._publish_state(stamp_ns, self._tau)
            deadline = time.monotonic() + timeout
            while True:
                stop.raise_if_stopped(self.context)
                self._take_efforts()
                now = time.monotonic()
                if now >= next_diag:
                    self.publish_diagnostics()
                    next_diag = now + diag_period
                if self._answer is not None:
                    break
                if now >= deadline:
                    self.get_logger().error(
                        f"lockstep: no effort answered the state at t = {stamp_ns * 1e-9:.3f} s "
                        f"within {timeout:g} s; stopping"
                    )
                    self.finish()
                    return EXIT_FAILURE
                waiter.wait(min(deadline, next_diag) - now)
            self._tau = self._answer
            self._count("efforts_applied")
            if end_step and self._k >= end_step:
                self.get_logger().info(f"end time {self.cfg.end_time:g} s reached")
                self.finish()
                return EXIT_OK
            self.arm.step(self._tau)
            self._k += 1
            self._count("steps")

    def _wait_for_peers(self, executor: Any) -> None:
        """Until the effort publisher and enough state subscribers are matched (DDS level)."""
        need = self.cfg.lockstep_min_subscribers
        # A recorder's /clock reader may be discovered after its joint_states reader; the
        # graph check below cannot wait for a reader it does not know of yet.
        need_clock = self.cfg.lockstep_min_clock_subscribers
        announced = False
        hinted = False
        t0 = time.monotonic()
        while not (
            self._effort_sub.get_publisher_count() >= 1
            and self._joint_pub.get_subscription_count() >= need
            and (self._clock_pub is None or self._clock_pub.get_subscription_count() >= need_clock)
            and self._all_known_readers_matched()
        ):
            if not announced:
                self.get_logger().info(
                    f"lockstep: waiting for an effort_command publisher and {need} "
                    "joint_states subscriber(s)"
                )
                announced = True
            if not hinted and time.monotonic() - t0 > 2.0:
                # Seen in the graph but not matched: almost always incompatible QoS.
                seen = self.count_publishers(self._effort_sub.topic_name)
                if seen > self._effort_sub.get_publisher_count():
                    self.get_logger().warning(
                        f"lockstep: {seen} effort_command publisher(s) in the graph but none "
                        "matched; is its QoS reliable (see docs/interfaces.md)?"
                    )
                    hinted = True
            self._spin_once(executor, 0.05)

    def _spin_once(self, executor: Any, timeout_s: float) -> None:
        """One executor wake-up; a shut-down context (Ctrl-C) ends the run here.

        Checked here, not left to the executor: after a context shutdown ``spin_once``
        may return at once without an exception, and a loop waiting for a peer that had
        also stopped then spun at 100 % CPU (seen once: the plant outlived its peers)."""
        stop.raise_if_stopped(self.context)
        executor.spin_once(timeout_sec=timeout_s)

    def _all_known_readers_matched(self) -> bool:
        """Every subscriber of our state topics that the graph shows is matched by DDS.

        The graph learns of a reader a little before the writer matches it; a
        reliable sample published in between would not reach that reader (e.g.
        a controller that also reads motor_states would miss state 0).
        """
        for pub in (self._joint_pub, self._motor_pub, self._clock_pub):
            if pub is not None and pub.get_subscription_count() < self.count_subscribers(
                pub.topic_name
            ):
                return False
        return True

    # -- realtime --------------------------------------------------------------
    def run_realtime(self) -> int:
        """The 1 kHz loop in this thread; efforts are taken from the subscription at the
        start of each cycle and the diagnostics published from the loop, so no executor
        runs beside it (a second Python thread would contend for the GIL, and rclpy's
        executor spends ~100 us per wake-up rebuilding its wait set)."""
        self.arm.engage()  # brakes on until the first effort
        self._braked_since_ns = -1
        if not self._wait_for_state_readers():
            return EXIT_OK  # stopped while waiting
        self._realtime_loop()
        self.finish()
        return EXIT_OK

    def _wait_for_state_readers(self) -> bool:
        """Realtime: until both state topics have ``realtime_min_subscribers`` matched
        readers (DDS counts; nothing to spin). False when stopped meanwhile."""
        need = self.cfg.realtime_min_subscribers
        if need == 0:
            return True
        self.get_logger().info(f"realtime: waiting for {need} subscriber(s) of the states")
        while stop.running(self.context):
            if (
                self._joint_pub.get_subscription_count() >= need
                and self._motor_pub.get_subscription_count() >= need
                and self._all_known_readers_matched()
            ):
                return True
            time.sleep(0.01)
        return False

    def _take_efforts(self) -> None:
        """The efforts waiting on the subscription (at most :data:`MAX_EFFORTS_PER_CYCLE`),
        oldest first, through ``_on_effort``."""
        for msg, _ in take_pending(self._effort_sub, MAX_EFFORTS_PER_CYCLE):
            self._on_effort(msg)

    def _realtime_loop(self) -> None:
        period = self.cfg.dt_ns
        timeout = self.cfg.effort_timeout_ns
        diag_period = int(self.cfg.diagnostics_period_s * 1e9)
        zero = np.zeros(len(topics.ACTIVE_JOINT_NAMES))
        deadline = time.monotonic_ns()
        next_diag = deadline + diag_period
        clock = self.get_clock()
        while stop.running(self.context):
            now = time.monotonic_ns()
            if now < deadline:
                time.sleep((deadline - now) * 1e-9)
                now = time.monotonic_ns()
            self.lateness.add(now - deadline)  # this cycle's jitter [ns]
            if now - deadline > period:
                self._count("overruns")
                if now - deadline > RESYNC_PERIODS * period:
                    deadline = now  # a stall (e.g. suspended): do not burst to catch up
            self._take_efforts()
            if self._k > 0:
                latest, fresh = self._latest, self._fresh
                self._fresh = 0
                if fresh == 0:
                    self.counters.add("missing")
                self._update_brakes(latest, time.monotonic_ns(), timeout)
                tau = zero if self.arm.braked or latest is None else latest.tau
                self.arm.step(tau)
                self._tau = tau
                self.counters.add("steps")
                if not self.arm.braked and fresh:
                    self.counters.add("efforts_applied")
            self._publish_state(clock.now().nanoseconds, self._tau)
            if self.cfg.end_step and self._k >= self.cfg.end_step:
                self.get_logger().info(f"end time {self.cfg.end_time:g} s reached")
                return
            if now >= next_diag:
                self.publish_diagnostics()
                next_diag = now + diag_period
            self._k += 1
            deadline += period

    def _update_brakes(self, latest: _Effort | None, now_ns: int, timeout_ns: int) -> None:
        """Safe state on a command timeout; release on an effort answering a braked state."""
        silent = latest is None or now_ns - latest.rx_ns > timeout_ns
        if not self.arm.braked:
            if silent:
                self.arm.engage()
                self._braked_since_ns = self._last_stamp_ns
                self._count("safe_state_entries")
                self._status_note = (
                    f"safe state: no valid effort for {timeout_ns * 1e-6:g} ms; "
                    "zero torque, brakes on j4-j12"
                )
                self.get_logger().warning(self._status_note)
            return
        if (
            not silent
            and latest is not None
            and self._braked_since_ns is not None
            and latest.stamp_ns > self._braked_since_ns
        ):
            self.arm.release()
            self.get_logger().info("fresh efforts: brakes released, torque control resumed")


def _make_executor(node: Node) -> Any:
    executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    return executor


def run(options: argparse.Namespace | None, argv: list[str]) -> int:
    """Body of ``jem_plant`` under :func:`jem_msgs_py.params.node_main`."""
    node = PlantNode()
    try:
        # This thread runs the loop in both modes (after the node's DDS threads started).
        apply_rt_sched(node.cfg.rt, node.get_logger())
        if node.cfg.mode == "realtime":
            return node.run_realtime()
        executor = _make_executor(node)
        try:
            return node.run_lockstep(executor)
        finally:
            executor.shutdown(timeout_sec=0.5)
    finally:
        node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    """Console script ``jem_plant``."""
    return node_main(topics.PLANT_NODE, PLANT_SPECS, DESCRIPTION, run, argv)


if __name__ == "__main__":
    sys.exit(main())
