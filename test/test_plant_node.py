"""The plant node ``jem_plant`` against a fake controller (an in-process peer).

Lockstep: stamps exactly 1 ms apart in sim time, no step without the answering
effort, junk efforts rejected and counted while the plant keeps running, exit 0
at end_time. Realtime: the safe state engages after the effort timeout and
releases on fresh efforts.
"""

from __future__ import annotations

import itertools
import math
import signal

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from jem_msgs_py import qos
from jem_msgs_py.convert import make_joint_state, stamp_to_ns
from jem_msgs_py.diagnostics import ERROR, level_of, status_values
from jem_msgs_py.topics import ACTIVE_JOINT_NAMES, JOINT_NAMES

pytestmark = pytest.mark.ros

DT_NS = 1_000_000
STATUS = "jem_plant: plant"


class FakeController:
    """Subscribes the plant's outputs; answers each state when ``answering`` is set."""

    def __init__(self, peer, tau: np.ndarray | None = None) -> None:
        self.peer = peer
        self.tau = np.zeros(9) if tau is None else tau
        self.answering = False
        self.states: list[JointState] = []
        self.motor = peer.subscribe(JointState, "/jem/motor_states", qos.STATE_QOS)
        self.clock = peer.subscribe(Clock, "/clock", qos.CLOCK_QOS)
        self.diagnostics = peer.subscribe(DiagnosticArray, "/diagnostics", qos.DIAGNOSTICS_QOS)
        self.pub = peer.publisher(JointState, "/jem/effort_command", qos.COMMAND_QOS)
        peer.node.create_subscription(
            JointState, "/jem/joint_states", self._on_state, qos.STATE_QOS
        )

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        if self.answering:
            self.answer(msg.header.stamp)

    def answer(self, stamp, effort=None, names=ACTIVE_JOINT_NAMES) -> None:
        msg = make_joint_state(stamp, names)
        msg.effort = [float(x) for x in (self.tau if effort is None else effort)]
        self.pub.publish(msg)

    def latest_status(self) -> dict[str, str] | None:
        for msg in reversed(self.diagnostics):
            values = status_values(msg, STATUS)
            if values is not None:
                return values
        return None

    def wait_status(self, predicate, timeout: float = 10.0) -> dict[str, str]:
        ok = self.peer.spin_until(
            lambda: (s := self.latest_status()) is not None and predicate(s), timeout
        )
        assert ok, f"diagnostics never satisfied the condition; last: {self.latest_status()}"
        return self.latest_status()


def _start(run_node, params_file, **params):
    path = params_file("jem_plant", {"diagnostics_period_s": 0.2, **params})
    return run_node("jem_plant", "--ros-args", "--params-file", str(path))


def test_lockstep_waits_for_each_effort_and_stamps_1ms_apart(run_node, params_file, ros_peer):
    ctl = FakeController(ros_peer, tau=np.full(9, 0.5))
    plant = _start(run_node, params_file, mode="lockstep", lockstep_timeout_s=30.0)
    assert ros_peer.spin_until(lambda: len(ctl.states) >= 1, 20), plant.stderr()
    # Without an answer the plant does not advance: state 0 stays the only one.
    ros_peer.spin_for(1.0)
    assert len(ctl.states) == 1
    assert stamp_to_ns(ctl.states[0].header.stamp) == 0
    ctl.answering = True
    ctl.answer(ctl.states[0].header.stamp)
    assert ros_peer.spin_until(lambda: len(ctl.states) >= 200, 20), plant.stderr()
    ctl.answering = False
    ros_peer.spin_for(0.3)  # the last answer's state arrives, then nothing more
    n = len(ctl.states)
    stamps = [stamp_to_ns(m.header.stamp) for m in ctl.states]
    assert stamps == [k * DT_NS for k in range(n)]  # sim time, exactly 1 ms apart
    assert [stamp_to_ns(c.clock) for c in ctl.clock] == stamps
    assert [stamp_to_ns(m.header.stamp) for m in ctl.motor] == stamps
    # Wire content: names j1..j12, the held torque of the previous step on j4..j12.
    last = ctl.states[-1]
    assert list(last.name) == list(JOINT_NAMES)
    assert list(last.effort)[3:] == [0.5] * 9
    assert list(ctl.states[0].effort)[3:] == [0.0] * 9
    motor = ctl.motor[-1]
    assert list(motor.velocity)[:3] == [0.0] * 3  # motor side of j1-j3 is held
    assert list(motor.position)[3:] == list(last.position)[3:]  # rigid j4-j12
    assert plant.alive()
    rc, _ = plant.stop(signal.SIGINT, timeout=1.0)
    assert rc == 0, plant.stderr()


def test_lockstep_rejects_and_counts_junk_while_running(run_node, params_file, ros_peer):
    ctl = FakeController(ros_peer, tau=np.full(9, 1.0))
    plant = _start(run_node, params_file, mode="lockstep", end_time=0.1, log_throttle_s=0.0)
    assert ros_peer.spin_until(lambda: len(ctl.states) >= 1, 20), plant.stderr()
    s0 = ctl.states[0].header.stamp
    nine = np.zeros(9)
    ctl.answer(s0, effort=[math.nan, *nine[1:]])
    ctl.answer(s0, effort=[*nine[:8], math.inf])
    ctl.answer(s0, effort=nine, names=("j3", *ACTIVE_JOINT_NAMES[1:]))
    ctl.answer(s0, effort=nine[:8], names=ACTIVE_JOINT_NAMES[:8])
    ctl.answer(s0, effort=[*nine[:8], 1e6])
    ctl.answer(s0, effort=[])
    ctl.answer(type(s0)(sec=0, nanosec=DT_NS), effort=nine)  # answers no published state
    ctl.answer(s0)  # the valid one, last
    ctl.answering = True
    # The last diagnostics (sent at exit): states 0..100 each answered once, 100 steps.
    status = ctl.wait_status(lambda s: int(s["efforts_applied"]) >= 101, timeout=30)
    for reason in ("nan", "inf", "names", "count", "limit", "missing", "stamp"):
        assert int(status[f"rejected_{reason}"]) >= 1, (reason, status)
    assert int(status["efforts_applied"]) == 101 and int(status["steps"]) == 100
    # Junk was never applied: state 1 reports the valid torque held over step 0.
    assert list(ctl.states[1].effort)[3:] == [1.0] * 9
    assert plant.wait(timeout=10) == 0  # end_time 0.1 s reached
    assert len(ctl.states) == 101
    assert "effort rejected (nan)" in plant.stderr() and "Traceback" not in plant.stderr()


def test_lockstep_timeout_exits_1(run_node, params_file, ros_peer):
    ctl = FakeController(ros_peer)
    plant = _start(run_node, params_file, mode="lockstep", lockstep_timeout_s=0.5)
    assert ros_peer.spin_until(lambda: len(ctl.states) >= 1, 20), plant.stderr()
    assert plant.wait(timeout=10) == 1
    assert "no effort answered the state at t = 0.000 s" in plant.stderr()


def test_realtime_safe_state_engages_and_releases(run_node, params_file, ros_peer):
    ctl = FakeController(ros_peer, tau=np.full(9, 1.0))  # moves the mini arm when released
    plant = _start(run_node, params_file, mode="realtime", effort_timeout_ms=200.0)
    # Starts braked (no command yet), then fresh efforts release the brakes.
    assert ros_peer.spin_until(lambda: len(ctl.states) >= 10, 20), plant.stderr()
    ctl.answering = True
    status = ctl.wait_status(
        lambda s: s["safe_state"] == "false" and int(s["efforts_applied"]) > 50
    )
    assert "brakes released" in plant.stderr()
    entries = int(status["safe_state_entries"])  # 0 unless the host stalled > 200 ms
    # Silence: after 200 ms the plant brakes and says so.
    ctl.answering = False
    status = ctl.wait_status(lambda s: s["safe_state"] == "true")
    assert int(status["safe_state_entries"]) == entries + 1 and int(status["missing"]) > 0
    diag = [d for d in ctl.diagnostics if status_values(d, STATUS)][-1]
    assert level_of(diag.status[0]) == ERROR
    assert "safe state: no valid effort for 200 ms" in plant.stderr()
    # States stamped after that report (same plant clock) are braked states.
    since = stamp_to_ns(diag.header.stamp)
    braked = lambda: [m for m in ctl.states if stamp_to_ns(m.header.stamp) > since]  # noqa: E731
    assert ros_peer.spin_until(lambda: len(braked()) >= 20, 10), "no states in the safe state"
    held = braked()
    for msg in held:  # brakes hold j4..j12: zero velocity, constant angle
        assert list(msg.velocity)[3:] == [0.0] * 9
        assert list(msg.position)[3:] == list(held[0].position)[3:]
    # Fresh efforts release it, and the torque moves the mini arm again.
    ctl.answering = True
    status = ctl.wait_status(lambda s: s["safe_state"] == "false")
    assert int(status["safe_state_entries"]) >= entries + 1
    n = len(ctl.states)
    assert ros_peer.spin_until(
        lambda: any(any(v != 0.0 for v in list(m.velocity)[3:]) for m in ctl.states[n:]), 10
    )
    stamps = [stamp_to_ns(m.header.stamp) for m in ctl.states]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    rc, _ = plant.stop(signal.SIGINT, timeout=1.0)
    assert rc == 0, plant.stderr()


def test_flood_of_junk_efforts_does_not_stall_the_plant(run_node, params_file, ros_peer):
    """A flood of junk on effort_command (plus a best-effort depth-1 publisher, whose
    QoS does not match: the event side of rmw_fastrtps#890): the plant keeps
    stepping, counts the junk and still stops on SIGINT within a second."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    ctl = FakeController(ros_peer)
    lossy = ros_peer.publisher(
        JointState,
        "/jem/effort_command",
        QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
    )
    plant = _start(
        run_node,
        params_file,
        mode="realtime",
        effort_timeout_ms=200.0,
    )
    assert ros_peer.spin_until(lambda: len(ctl.states) >= 10, 20), plant.stderr()
    ctl.answering = True
    junk = make_joint_state(0, ACTIVE_JOINT_NAMES)
    junk.effort = [math.nan] * 9
    n0 = len(ctl.states)
    for i in range(3000):
        ctl.pub.publish(junk)
        lossy.publish(junk)
        if i % 10 == 0:
            ros_peer.executor.spin_once(timeout_sec=0.0)
    status = ctl.wait_status(lambda s: int(s["rejected_nan"]) >= 100, timeout=15)
    ros_peer.spin_for(0.5)
    assert len(ctl.states) > n0 + 100, "the plant stopped publishing under the flood"
    assert plant.alive() and int(status["steps"]) > 0
    rc, _ = plant.stop(signal.SIGINT, timeout=1.0)
    assert rc == 0, plant.stderr()


def test_realtime_counts_answers_in_their_own_cycle_and_late_ones(run_node, params_file, ros_peer):
    """An effort answering the newest state counts ``on_time``, one answering an older
    state ``late`` (never both). A 10 Hz plant leaves the peer 100 ms to answer."""
    ctl = FakeController(ros_peer)
    plant = _start(run_node, params_file, mode="realtime", dt=0.1, effort_timeout_ms=5000.0)
    assert ros_peer.spin_until(lambda: len(ctl.states) >= 2, 20), plant.stderr()
    ctl.answer(ctl.states[0].header.stamp)  # an older state than the newest by now
    status = ctl.wait_status(lambda s: int(s["late"]) >= 1)
    assert int(status["on_time"]) == 0 and int(status["late"]) == 1
    ctl.answering = True
    status = ctl.wait_status(lambda s: int(s["on_time"]) >= 3, timeout=20)
    assert int(status["on_time"]) + int(status["late"]) <= int(status["efforts_received"])
    rc, _ = plant.stop(signal.SIGINT, timeout=1.0)
    assert rc == 0, plant.stderr()


def test_realtime_end_time_exits_0(run_node, params_file, ros_peer):
    ctl = FakeController(ros_peer)
    ctl.answering = True
    plant = _start(run_node, params_file, mode="realtime", end_time=0.3)
    assert plant.wait(timeout=30) == 0, plant.stderr()
    assert "end time 0.3 s reached" in plant.stderr()


# -- the parameter schema -> physics objects (no ROS) ----------------------------------


def test_build_config_defaults_are_the_papers() -> None:
    from jem_description.model import Q0, load_model
    from jem_dynamics_sim.dynamics import PlantParams
    from jem_dynamics_sim.plant_config import build_config, default_values

    model = load_model()
    cfg = build_config(default_values(), model)
    assert cfg.plant == PlantParams.from_model(model)  # section 5.1 values, URDF limits
    np.testing.assert_allclose(cfg.q0, Q0, rtol=0, atol=1e-15)
    assert cfg.dt_ns == 1_000_000 and cfg.end_step == 0 and cfg.mode == "lockstep"
    assert cfg.effort_timeout_ns == 50_000_000


def test_build_config_limits_end_step_and_bad_dt() -> None:
    from jem_description.model import load_model
    from jem_dynamics_sim.plant_config import build_config, default_values
    from jem_msgs_py.params import ParamError

    model = load_model()
    values = default_values()
    values.update(torque_limit=[0.0, 5.0, *[0.0] * 7], end_time=40.0)
    cfg = build_config(values, model)
    assert cfg.plant.torque_limit[1] == 5.0
    assert cfg.plant.torque_limit[0] == model.effortLimit[3]
    assert cfg.end_step == 40_000  # states 0..40000, t = 0..40 s
    values.update(dt=1.0000005e-3)  # 1 000 000.5 ns
    with pytest.raises(ParamError, match="whole number of nanoseconds"):
        build_config(values, model)


def test_lockstep_waits_for_the_clock_subscribers_it_is_told_of(run_node, params_file, ros_peer):
    """A recorder's /clock reader may show up after its joint_states reader: with
    lockstep_min_clock_subscribers the plant holds state 0 until it is matched."""
    ctl = FakeController(ros_peer)  # one /clock reader
    ctl.answering = True
    plant = _start(
        run_node, params_file, mode="lockstep", lockstep_min_clock_subscribers=2, end_time=0.05
    )
    assert plant.wait_for_output("lockstep: waiting", timeout=20), plant.stderr()
    ros_peer.spin_for(1.0)
    assert ctl.states == [] and ctl.clock == [], "state 0 went out before /clock was matched"
    late_clock = ros_peer.subscribe(Clock, "/clock", qos.CLOCK_QOS)  # the second reader
    assert ros_peer.spin_until(lambda: len(ctl.states) >= 51, 20), plant.stderr()
    assert plant.wait(timeout=20) == 0, plant.stderr()
    ros_peer.spin_for(0.5)
    assert stamp_to_ns(late_clock[0].clock) == 0  # the late reader got state 0's clock too


def test_realtime_waits_for_its_state_subscribers(run_node, params_file, ros_peer):
    """realtime_min_subscribers: no cycle runs (no state is published) until both state
    topics have that many matched readers, so a recorder started with the controller
    gets the run from its first state."""
    ctl = FakeController(ros_peer)  # one reader of each state topic
    plant = _start(run_node, params_file, mode="realtime", realtime_min_subscribers=2)
    assert plant.wait_for_output("realtime: waiting for 2 subscriber(s)", timeout=20)
    ros_peer.spin_for(1.0)
    assert ctl.states == [] and ctl.motor == [], plant.stderr()
    second = ros_peer.subscribe(JointState, "/jem/joint_states", qos.STATE_QOS)
    assert not ros_peer.spin_until(lambda: bool(ctl.states), 1.0)  # motor_states still 1
    ros_peer.subscribe(JointState, "/jem/motor_states", qos.STATE_QOS)
    assert ros_peer.spin_until(lambda: len(ctl.states) >= 10 and len(second) >= 10, 20)
    first = min(stamp_to_ns(m.header.stamp) for m in ctl.states + second)
    assert stamp_to_ns(ctl.states[0].header.stamp) == stamp_to_ns(second[0].header.stamp) == first
    rc, _ = plant.stop(signal.SIGINT, timeout=1.0)
    assert rc == 0, plant.stderr()


@pytest.mark.ros
def test_a_lockstep_plant_stops_when_its_context_is_shut_down(ros_domain: int) -> None:
    """Ctrl-C while the lockstep plant waits for its peers ends the run (exit 0), even
    when ``spin_once`` returns at once on the shut-down context instead of raising:
    the plant once outlived its stopped peers at 100 % CPU."""
    import rclpy

    from jem_dynamics_sim import plant_node
    from jem_msgs_py.params import node_main

    class ReturnsAtOnce:
        calls = 0

        def spin_once(self, timeout_sec: float | None = None) -> None:
            ReturnsAtOnce.calls += 1
            if ReturnsAtOnce.calls > 1000:
                raise AssertionError("the plant kept spinning on a shut-down context")

    def run(_options, _argv) -> int:
        node = plant_node.PlantNode()
        try:
            rclpy.shutdown()  # what rclpy's SIGINT handler does
            return node.run_lockstep(ReturnsAtOnce())
        finally:
            node.destroy_node()

    argv = ["jem_plant", "--ros-args", "-p", "mode:=lockstep"]
    assert node_main("jem_plant", plant_node.PLANT_SPECS, "test", run, argv=argv) == 0
    assert ReturnsAtOnce.calls == 0
