"""``jem_controller``: the ROS 2 adapter around :class:`jem_controller.controller.Controller`.

Inputs: ``/jem/joint_states`` (output-side encoders) and ``/jem/motor_states``
(motor-side resolvers). Each joint state k is paired with the motor state of the
same stamp (``use_motor_states``), then answered with one call of
``Controller.step(t_k, q, v, q_motor)``, t_k = stamp_k - stamp_0 [s] (sim time in
lockstep; stamp_0 is the first answered state), and these messages, all stamped t_k.
With ``answer_states: latest`` (default) a controller that fell behind answers only
the newest complete state and counts the older ones as skipped (a realtime plant gets
no stale answers); ``every`` answers each state in stamp order (open-loop replay).
In lockstep only one state is ever pending, so both give the same answers.

- ``/jem/effort_command`` (JointState j4..j12, effort only [N m]), every answer;
- ``/jem/controller/status`` (Float64MultiArray, layout in ``jem_msgs_py.status``), every
  answer;
- ``/jem/controller/ee_pose``, ``ee_pose_desired`` (PoseStamped, frame ``jem_base``) and
  ``/jem/controller/momentum`` (Vector3Stamped, mini-arm linear momentum [kg m/s]) at
  ``pose_rate_hz`` of sim time (:class:`jem_controller.answer_wire.PoseSchedule`), and
  with the divergent answer;
- ``/jem/controller/mode`` (String, latched) when the law changes; every switch is logged.

The answers are encoded straight to CDR (:mod:`jem_controller.answer_wire`) and published
as bytes. One thread does everything and no executor runs: it takes the samples waiting
on the state subscriptions, answers, and blocks in one reused wait set until the next
sample (:meth:`ControllerNode.spin`), running the stale-state check and the health
diagnostics from the same loop.

Failure handling:

- **Start of a recorded run**: with ``wait_for_subscribers`` = N > 0 the first
  state is held until every answer topic has N matched subscribers (the
  recorder) and ``effort_command`` N + 1 (and the plant): a volatile topic
  delivers nothing to a subscriber not matched yet, and the lockstep plant
  only checks its own topics. The lockstep plant waits meanwhile.
- An invalid state message (wrong names, NaN, ...) is rejected, counted and
  never used; a WARN names the reason (first one, then every 100th).
- **Stale state**: no joint state for ``state_timeout_ms`` of wall time after the
  first one -> the node stops commanding, i.e. it publishes *no* effort (a
  made-up zero effort would claim to answer a state it never saw, and an
  actuated arm under zero torque is not a safe state either: the plant's or
  the hardware bridge's own safe state governs). It logs a WARN and publishes a
  WARN on ``/diagnostics``; commanding resumes with the next valid state.
- **Divergence** (``ControlOutput.diverged``): the last status (DIVERGED = 1) and
  an ERROR on ``/diagnostics`` with the sim time and the reason are published,
  no effort; the node logs the ERROR and exits with :data:`EXIT_DIVERGED` (3),
  so a runner or launch file knows the run ended by divergence.

Exit codes: 0 stopped by SIGINT/SIGTERM, 2 bad parameters, 3 divergence.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from jem_controller.answer_wire import AnswerEncoder
from jem_controller.controller import Controller
from jem_controller.controller_params import SPECS, build_config
from jem_msgs_py import qos, status, stop, topics
from jem_msgs_py.convert import (
    ConversionError,
    fill_joint_state,
    joint_state_arrays,
    make_joint_state,
    make_pose_stamped,
    make_status,
    make_vector3_stamped,
    ns_to_stamp,
    stamp_to_ns,
)
from jem_msgs_py.params import declare_parameters, node_main
from jem_msgs_py.rt_sched import apply as apply_rt_sched
from jem_msgs_py.rt_sched import settings_from as rt_settings_from
from jem_msgs_py.state_cdr import JointStateBytes
from jem_msgs_py.take import SubscriptionWaiter, take_pending

EXIT_DIVERGED = 3
DESCRIPTION = (
    "JEM-RMS/SFA path-tracking controller: rmc (25), vsc (28) and mcc (18) with vsc <-> mcc "
    "switching; answers each /jem/joint_states with /jem/effort_command (exit 3 on divergence)."
)
PENDING_LIMIT = 64  # unpaired states kept while waiting for their partner
HEALTH_PERIOD_S = 1.0  # [s] the health diagnostics
HOLD_RECHECK_S = 0.01  # [s] subscriber check while a first state is held


def step_time_s(stamp_ns: int, first_ns: int) -> float:
    """t_k [s] of the state stamped ``stamp_ns`` (the offline runner uses the same expression)."""
    return (stamp_ns - first_ns) * 1e-9


def output_messages(stamp_ns: int, out: Any) -> list[tuple[str, Any]]:
    """Messages that answer the state stamped ``stamp_ns`` (relative topic names, in order).

    Each message built anew: the reference construction, every topic. The node and the
    offline runner publish :class:`jem_controller.answer_wire.AnswerEncoder`'s bytes,
    which tests check against :class:`OutputMessages`, and that against these messages
    field for field (``test/test_output_messages.py``).
    The effort is left out when the step diverged: a divergent torque is never commanded.
    """
    stamp = ns_to_stamp(stamp_ns)
    msgs: list[tuple[str, Any]] = []
    if out.diverged is None:
        msgs.append(
            (
                topics.EFFORT_COMMAND,
                make_joint_state(stamp, topics.ACTIVE_JOINT_NAMES, effort=out.tau),
            )
        )
    msgs += [
        (
            topics.EE_POSE,
            make_pose_stamped(stamp, topics.BASE_FRAME, out.ee_position, out.ee_quaternion_xyzw),
        ),
        (
            topics.EE_POSE_DESIRED,
            make_pose_stamped(
                stamp, topics.BASE_FRAME, out.ee_position_desired, out.ee_quaternion_desired_xyzw
            ),
        ),
        (topics.MOMENTUM, make_vector3_stamped(stamp, topics.BASE_FRAME, out.momentum)),
    ]
    values = np.array(out.status, dtype=np.float64)
    if out.diverged is not None:
        values[status.DIVERGED] = 1.0
    msgs.append((topics.STATUS, make_status(values)))
    return msgs


def _set_stamp(header: Any, stamp_ns: int) -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)


class OutputMessages:
    """:func:`output_messages` without building five messages per step (a reference for
    the CDR encoder; the node publishes that one's bytes).

    Holds one message per output topic, made once by the same constructors, and refills
    the fields that change (stamp, values) at each call; the messages equal, field for
    field, the ones :func:`output_messages` builds. The returned messages are reused by the next
    call: publish or serialise them before it (rclpy serialises inside ``publish``).
    """

    def __init__(self) -> None:
        zero3, quat = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
        self._effort = make_joint_state(0, topics.ACTIVE_JOINT_NAMES, effort=np.zeros(9))
        self._pose = make_pose_stamped(0, topics.BASE_FRAME, zero3, quat)
        self._pose_desired = make_pose_stamped(0, topics.BASE_FRAME, zero3, quat)
        self._momentum = make_vector3_stamped(0, topics.BASE_FRAME, zero3)
        self._status = make_status(np.zeros(status.SIZE))
        self._empty = np.zeros(0)

    @staticmethod
    def _fill_pose(msg: PoseStamped, stamp_ns: int, p: np.ndarray, q: np.ndarray) -> None:
        _set_stamp(msg.header, stamp_ns)
        pos, o = msg.pose.position, msg.pose.orientation
        pos.x, pos.y, pos.z = float(p[0]), float(p[1]), float(p[2])
        o.x, o.y, o.z, o.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])

    def __call__(self, stamp_ns: int, out: Any) -> list[tuple[str, Any]]:
        """Messages answering the state stamped ``stamp_ns``, as :func:`output_messages`."""
        msgs: list[tuple[str, Any]] = []
        if out.diverged is None:
            fill_joint_state(self._effort, stamp_ns, self._empty, self._empty, out.tau)
            msgs.append((topics.EFFORT_COMMAND, self._effort))
        self._fill_pose(self._pose, stamp_ns, out.ee_position, out.ee_quaternion_xyzw)
        self._fill_pose(
            self._pose_desired, stamp_ns, out.ee_position_desired, out.ee_quaternion_desired_xyzw
        )
        m = self._momentum
        _set_stamp(m.header, stamp_ns)
        m.vector.x, m.vector.y, m.vector.z = (float(x) for x in out.momentum)
        values = np.array(out.status, dtype=np.float64)
        if out.diverged is not None:
            values[status.DIVERGED] = 1.0
        self._status.data = values.tolist()
        msgs += [
            (topics.EE_POSE, self._pose),
            (topics.EE_POSE_DESIRED, self._pose_desired),
            (topics.MOMENTUM, self._momentum),
            (topics.STATUS, self._status),
        ]
        return msgs


def diagnostic(stamp_ns: int, level: int, message: str, values: dict[str, str]) -> DiagnosticArray:
    """One ``DiagnosticStatus`` of the controller (name ``jem_controller``)."""
    arr = DiagnosticArray()
    arr.header.stamp = ns_to_stamp(stamp_ns)
    arr.status = [
        DiagnosticStatus(
            level=bytes([level]),
            name=topics.CONTROLLER_NODE,
            message=message,
            hardware_id="",
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
    ]
    return arr


def mode_name(mode: status.Mode) -> str:
    return status.MODE_NAMES[status.Mode(int(mode))]


class ControllerNode:
    """Node ``jem_controller`` (composition: the rclpy node is ``self.node``)."""

    def __init__(self) -> None:
        from rclpy.node import Node

        from jem_msgs_py.params import load_model_parameter

        self.node = Node(topics.CONTROLLER_NODE, namespace=topics.DEFAULT_NAMESPACE)
        self.values = declare_parameters(self.node, SPECS)
        self.config = build_config(self.values)
        self.rt = rt_settings_from(self.values)
        self.model = load_model_parameter(self.values["urdf_path"])
        self.log = self.node.get_logger()
        n = self.node
        out_qos = qos.CONTROLLER_OUTPUT_QOS
        self.pub = {
            topics.EFFORT_COMMAND: n.create_publisher(
                JointState, topics.EFFORT_COMMAND, qos.COMMAND_QOS
            ),
            topics.EE_POSE: n.create_publisher(PoseStamped, topics.EE_POSE, out_qos),
            topics.EE_POSE_DESIRED: n.create_publisher(
                PoseStamped, topics.EE_POSE_DESIRED, out_qos
            ),
            topics.MOMENTUM: n.create_publisher(Vector3Stamped, topics.MOMENTUM, out_qos),
            topics.STATUS: n.create_publisher(Float64MultiArray, topics.STATUS, out_qos),
        }
        self.mode_pub = n.create_publisher(String, topics.MODE, qos.MODE_QOS)
        self.diag_pub = n.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        self.latest_only = self.values["answer_states"] == "latest"
        # No executor calls these subscriptions back: the loop takes their samples, as
        # CDR bytes (read in place when they have the plant's layout, JointStateBytes).
        self._joint_sub = n.create_subscription(
            JointState, topics.JOINT_STATES, _not_called, qos.STATE_QOS, raw=True
        )
        self.use_motor = bool(self.values["use_motor_states"])
        self._motor_sub = None
        if self.use_motor:
            self._motor_sub = n.create_subscription(
                JointState, topics.MOTOR_STATES, _not_called, qos.STATE_QOS, raw=True
            )
        self._state_bytes = JointStateBytes(topics.JOINT_NAMES)
        self.timeout_s = self.values["state_timeout_ms"] * 1e-3
        self.stale_period_s = min(self.timeout_s / 4.0, 0.25)
        self.wait_for = int(self.values["wait_for_subscribers"])
        self.outputs_ready = self.wait_for == 0

        self.controller: Any = None
        self._encoder = AnswerEncoder(self.values["pose_rate_hz"])  # CDR, published as bytes
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.mode: status.Mode | None = None
        self.states: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self.motors: OrderedDict[int, np.ndarray] = OrderedDict()
        self.rejected = 0
        self.answered = 0
        self.skipped = 0  # superseded by a newer complete state (answer_states: latest)
        self.last_state_wall: float | None = None
        self.stale = False
        self.exit_code: int | None = None
        self.log.info(
            f"law {self.config.law}, path {self.config.path.length_m:g} m in "
            f"{self.config.path.duration_s:g} s, switching {self.config.switching.mode}; "
            f"waiting for {self.node.resolve_topic_name(topics.JOINT_STATES)}"
        )

    # -- inputs ---------------------------------------------------------------------------

    def _reject(self, topic: str, exc: ConversionError) -> None:
        self.rejected += 1
        if self.rejected == 1 or self.rejected % 100 == 0:
            self.log.warn(f"rejected {topic} message ({exc.reason}: {exc}); {self.rejected} so far")

    def poll(self) -> None:
        """Take what waits on the state subscriptions, then answer (:meth:`_drain`).

        Motor states first: the plant publishes state k's motor state before its joint
        state, so a joint state taken here mostly finds its partner already taken. With
        ``answer_states: latest`` the whole queue is taken (a controller that fell behind
        sees its backlog at once and answers only the newest state); with ``every`` at most
        ``PENDING_LIMIT`` per topic and pass, answered in stamp order.
        """
        if self.exit_code is not None:
            return
        limit = None if self.latest_only else PENDING_LIMIT
        if self._motor_sub is not None:
            for data, _ in take_pending(self._motor_sub, limit):
                self._take_motor_state(data)
        for data, _ in take_pending(self._joint_sub, limit):
            self._take_joint_state(data)
        self._drain()

    def _take_joint_state(self, data: bytes) -> None:
        fast = self._state_bytes.read(data)
        if fast is not None:
            stamp, q, v, _ = fast
        else:  # another layout or a bad value: the message and the contract's checks
            msg = deserialize_message(data, JointState)
            try:
                q, v, _ = joint_state_arrays(msg, topics.JOINT_NAMES, allow_missing_effort=True)
            except ConversionError as exc:
                self._reject(topics.JOINT_STATES, exc)
                return
            if v is None:
                self._reject(topics.JOINT_STATES, ConversionError("missing", "no velocity"))
                return
            stamp = stamp_to_ns(msg.header.stamp)
        self.last_state_wall = time.monotonic()
        if self.stale:
            self.stale = False
            self.log.info("joint states resumed; commanding again")
        self.states[stamp] = (q, v)

    def _take_motor_state(self, data: bytes) -> None:
        fast = self._state_bytes.read(data)
        if fast is not None:
            self.motors[fast[0]] = fast[1]
            return
        msg = deserialize_message(data, JointState)
        try:
            qm, _, _ = joint_state_arrays(
                msg, topics.JOINT_NAMES, allow_missing_velocity=True, allow_missing_effort=True
            )
        except ConversionError as exc:
            self._reject(topics.MOTOR_STATES, exc)
            return
        self.motors[stamp_to_ns(msg.header.stamp)] = qm

    def _outputs_matched(self) -> bool:
        """Every answer topic has ``wait_for`` subscribers (the effort one more)."""
        if not self.outputs_ready:
            need = {t: self.wait_for for t in self.pub}
            need[topics.EFFORT_COMMAND] += 1
            self.outputs_ready = all(
                self.pub[t].get_subscription_count() >= n for t, n in need.items()
            )
            if self.outputs_ready:
                self.log.info(f"outputs matched ({self.wait_for} subscriber(s) each)")
                self.last_state_wall = time.monotonic()  # the hold was not a stale state
        return self.outputs_ready

    def _drain(self) -> None:
        """Answer the states in stamp order once each has its motor state (when used);
        with ``answer_states: latest`` only the newest complete one, older ones skipped."""
        if self.states and not self._outputs_matched():
            return
        if self.latest_only:
            self._skip_superseded()
        while self.states and self.exit_code is None:
            stamp = next(iter(self.states))
            if self.use_motor:
                if stamp not in self.motors:
                    if len(self.states) > PENDING_LIMIT:  # the partner is not coming
                        self.states.popitem(last=False)
                        self._reject(
                            topics.MOTOR_STATES,
                            ConversionError("missing", f"no motor state for stamp {stamp} ns"),
                        )
                        continue
                    break
                q_motor = self.motors.pop(stamp)
                for old in [k for k in self.motors if k < stamp]:
                    del self.motors[old]
            else:
                q_motor = None
            q, v = self.states.pop(stamp)
            self._answer(stamp, q, v, q_motor)
        while len(self.motors) > PENDING_LIMIT:
            self.motors.popitem(last=False)

    def _skip_superseded(self) -> None:
        """Drop every pending state older than the newest complete one (counted)."""
        complete = [s for s in self.states if not self.use_motor or s in self.motors]
        if not complete:
            return
        newest = max(complete)
        for stamp in [s for s in self.states if s < newest]:
            del self.states[stamp]
            self.skipped += 1
        for stamp in [s for s in self.motors if s < newest]:
            del self.motors[stamp]

    # -- control --------------------------------------------------------------------------

    def _answer(self, stamp: int, q: np.ndarray, v: np.ndarray, q_motor: np.ndarray | None) -> None:
        if self.last_ns is not None and stamp <= self.last_ns:
            self._reject(
                topics.JOINT_STATES,
                ConversionError("stamp", f"stamp {stamp} ns not after {self.last_ns} ns"),
            )
            return
        if self.controller is None:
            self.first_ns = stamp
            self.controller = Controller(self.model, self.config, q)
        self.last_ns = stamp
        t = step_time_s(stamp, self.first_ns)  # type: ignore[arg-type]
        out = self.controller.step(t, q, v, q_motor)
        for topic, data in self._encoder.encode(stamp, out):
            self.pub[topic].publish(data)  # bytes: rclpy publishes them as they are
        self.answered += 1
        if out.mode != self.mode:
            self._announce_mode(out, t)
        if out.diverged is not None:
            self._diverged(stamp, t, out.diverged)

    def _announce_mode(self, out: Any, t: float) -> None:
        name = mode_name(out.mode)
        if self.mode is None:
            self.log.info(f"t = {t:.3f} s: mode {name}")
        else:
            measure = float(out.status[status.MEASURE])
            self.log.info(
                f"t = {t:.3f} s: switch {mode_name(self.mode)} -> {name} (measure {measure:.4g})"
            )
        self.mode = out.mode
        self.mode_pub.publish(String(data=name))

    def _diverged(self, stamp: int, t: float, reason: str) -> None:
        self.log.error(f"divergence at t = {t:.3f} s: {reason}; commanding stopped")
        self.diag_pub.publish(diagnostic(stamp, 2, reason, {"t_s": f"{t:.3f}"}))
        self.exit_code = EXIT_DIVERGED

    # -- the loop -------------------------------------------------------------------------

    def spin(self) -> None:
        """Take and answer states until the context shuts down (SIGINT) or a divergence.

        No executor: between passes the thread blocks in one reused wait set on the state
        subscriptions (:class:`jem_msgs_py.take.SubscriptionWaiter`, at most 0.1 s, so a
        SIGINT ends the loop within that), so an idle node burns no CPU and a state wakes
        it at once; the stale-state check and the health
        diagnostics run from here on their periods, and a held first state
        (``wait_for_subscribers``) is re-checked every ``HOLD_RECHECK_S``.
        """
        # Wait on the joint states alone while no state waits for its motor state: the
        # plant sends a state's motor sample first, so one wake-up per state, not two.
        waiter = SubscriptionWaiter(self.node.context, [self._joint_sub])
        both = [s for s in (self._joint_sub, self._motor_sub) if s is not None]
        waiter_both = SubscriptionWaiter(self.node.context, both)
        now = time.monotonic()
        next_stale, next_health = now + self.stale_period_s, now + HEALTH_PERIOD_S
        try:
            while stop.running(self.node.context) and self.exit_code is None:
                self.poll()
                now = time.monotonic()
                if now >= next_stale:
                    self._check_stale()
                    next_stale = now + self.stale_period_s
                if now >= next_health:
                    self._publish_health()
                    next_health = now + HEALTH_PERIOD_S
                if self.exit_code is not None:
                    break
                timeout = min(next_stale, next_health) - now
                if self.states and not self.outputs_ready:
                    timeout = min(timeout, HOLD_RECHECK_S)
                (waiter_both if self.states else waiter).wait(timeout)
        finally:
            waiter.destroy()
            waiter_both.destroy()

    # -- periodic -------------------------------------------------------------------------

    def _check_stale(self) -> None:
        if self.last_state_wall is None or self.stale or self.exit_code is not None:
            return
        if not self.outputs_ready:  # the first state is held on purpose, the plant waits
            return
        age = time.monotonic() - self.last_state_wall
        if age > self.timeout_s:
            self.stale = True
            msg = f"no joint state for {age * 1e3:.0f} ms (> state_timeout_ms); commanding stopped"
            self.log.warn(msg)
            self.diag_pub.publish(diagnostic(self.last_ns or 0, 1, msg, self._health_values()))

    def _health_values(self) -> dict[str, str]:
        return {
            "answered": str(self.answered),
            "rejected": str(self.rejected),
            "skipped": str(self.skipped),
            "mode": "" if self.mode is None else mode_name(self.mode),
            "stale": str(self.stale).lower(),
        }

    def _publish_health(self) -> None:
        if self.stale or self.exit_code is not None or self.last_ns is None:
            return
        self.diag_pub.publish(diagnostic(self.last_ns, 0, "ok", self._health_values()))

    def flush(self, timeout_s: float = 2.0) -> None:
        """Wait until the reliable subscribers acknowledged what was published (before exit)."""
        from rclpy.duration import Duration

        for pub in [*self.pub.values(), self.diag_pub, self.mode_pub]:
            pub.wait_for_all_acked(Duration(seconds=timeout_s))


def _not_called(_msg: JointState) -> None:  # pragma: no cover (no executor spins)
    raise AssertionError("the controller's loop takes its messages itself")


def run(options: argparse.Namespace | None, argv: list[str]) -> int:
    node = ControllerNode()
    apply_rt_sched(node.rt, node.log)  # this thread takes and steps; DDS threads stay normal
    try:
        node.spin()
        if node.exit_code is not None:
            node.flush()
        return node.exit_code or 0
    finally:
        node.node.destroy_node()


def main(argv: Sequence[str] | None = None) -> int:
    return node_main(topics.CONTROLLER_NODE, SPECS, DESCRIPTION, run, argv)


if __name__ == "__main__":
    sys.exit(main())
