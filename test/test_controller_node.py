"""jem_controller: its parameter schema, and the node against a fake plant (a RosPeer).

The fake plant publishes joint and motor states as the plant node does (stamped
k * 1 ms) and collects what the node publishes. Efforts are compared bit for
bit with :class:`Controller` fed the same states in this process: the node is a
thin adapter and must not change a number.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from helpers import PARAMS_DIR, run_cli
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from jem_controller.controller import Controller
from jem_controller.controller_node import EXIT_DIVERGED, step_time_s
from jem_controller.controller_params import SPECS, build_config, resolve_values
from jem_description.model import Q0, load_model
from jem_msgs_py import qos, status, topics
from jem_msgs_py.convert import make_joint_state, stamp_to_ns
from jem_msgs_py.params import ParamError

DT_NS = 1_000_000  # [ns] 1 ms steps
NODE = topics.CONTROLLER_NODE


def _t(name: str) -> str:
    return topics.resolve(name)


# -- the schema (no ROS) ------------------------------------------------------------------


def test_controller_yaml_holds_exactly_the_defaults() -> None:
    doc = yaml.safe_load((PARAMS_DIR / "controller.yaml").read_text())
    values = resolve_values(doc[NODE]["ros__parameters"])
    defaults = resolve_values({})
    assert set(values) == {s.name for s in SPECS}
    for name, value in defaults.items():
        assert np.array_equal(np.asarray(values[name]), np.asarray(value)), name
    cfg = build_config(values)
    assert cfg.law == "vsc" and cfg.path.length_m == 1.0
    assert np.array_equal(cfg.gains.D_mc, [1, 1, 1000, 1, 1, 1, 1, 1, 1])


def test_nested_and_dotted_names_are_the_same_parameter() -> None:
    nested = resolve_values({"path": {"length_m": 3.0}, "law": "rmc"})
    dotted = resolve_values({"path.length_m": 3.0, "law": "rmc"})
    assert nested["path.length_m"] == dotted["path.length_m"] == 3.0
    assert build_config(nested).path.length_m == 3.0


@pytest.mark.parametrize(
    ("section", "names"),
    [
        ({"law": "mcc"}, "switching.mode"),  # mcc needs a switching mode
        ({"law": "vsc", "switching": {"mode": "auto"}}, "switching.mode"),
        ({"gains": {"K_p": [1.0, 2.0]}}, "gains.K_p"),
        ({"path": {"length_m": -1.0}}, "path.length_m"),
        ({"executor": "events"}, "executor"),  # the EventsExecutor is not offered
        ({"no_such_thing": 1}, "no_such_thing"),
    ],
)
def test_bad_values_name_the_parameter(section: dict, names: str) -> None:
    with pytest.raises(ParamError, match=names.replace(".", r"\.")) as err:
        build_config(resolve_values(section))
    assert "\n" not in str(err.value)


def test_help_lists_every_parameter() -> None:
    res = run_cli("jem_controller", "--help")
    assert res.returncode == 0, res.stderr
    for spec in SPECS:
        assert spec.name in res.stdout
    assert "exit" in res.stdout


@pytest.mark.parametrize(
    ("params", "named"),
    [
        ({"law": "pid"}, "law"),
        ({"gains.K_p": [1.0, 2.0, 3.0]}, "gains.K_p"),
        ({"state_timeout_ms": 0.0}, "state_timeout_ms"),
        ({"switching.enter_below": "low"}, "switching.enter_below"),
        ({"law": "mcc"}, "switching.mode"),  # valid values, refused combination
    ],
)
def test_bad_params_file_exits_2_with_one_line(params_file, params: dict, named: str) -> None:
    path = params_file(NODE, params)
    res = run_cli("jem_controller", "--ros-args", "--params-file", str(path), timeout=60)
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and named in lines[0], res.stderr
    assert "Traceback" not in res.stderr


# -- the node against a fake plant ---------------------------------------------------------


def _health(diagnostics: list) -> dict[str, str] | None:
    """The controller's last health values (``answered``, ``rejected``, ``skipped``)."""
    for arr in reversed(diagnostics):
        for s in arr.status:
            values = {kv.key: kv.value for kv in s.values}
            if s.name == NODE and "answered" in values:
                return values
    return None


class FakePlant:
    """Publishes states like jem_plant and collects the controller's outputs."""

    def __init__(self, peer, recorder: bool = True) -> None:
        self.peer = peer
        self.joint = peer.publisher(JointState, _t(topics.JOINT_STATES), qos.STATE_QOS)
        self.motor = peer.publisher(JointState, _t(topics.MOTOR_STATES), qos.STATE_QOS)
        self.efforts = peer.subscribe(JointState, _t(topics.EFFORT_COMMAND), qos.COMMAND_QOS)
        # A second effort subscriber stands for the recorder: with wait_for_subscribers = 1
        # the node holds the first state until the plant and the recorder are matched.
        if recorder:
            self.add_recorder()
        out = qos.CONTROLLER_OUTPUT_QOS
        self.poses = peer.subscribe(PoseStamped, _t(topics.EE_POSE), out)
        self.desired = peer.subscribe(PoseStamped, _t(topics.EE_POSE_DESIRED), out)
        self.momentum = peer.subscribe(Vector3Stamped, _t(topics.MOMENTUM), out)
        self.status = peer.subscribe(Float64MultiArray, _t(topics.STATUS), out)
        self.diagnostics = peer.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)

    def add_recorder(self) -> None:
        self.recorded_efforts = self.peer.subscribe(
            JointState, _t(topics.EFFORT_COMMAND), qos.COMMAND_QOS
        )

    def connected(self, timeout: float = 20.0) -> bool:
        return self.peer.spin_until(
            lambda: (
                self.joint.get_subscription_count() >= 1
                and self.motor.get_subscription_count() >= 1
                and len(self.peer.node.get_publishers_info_by_topic(_t(topics.STATUS))) >= 1
            ),
            timeout,
        )

    def send(self, k: int, q: np.ndarray, v: np.ndarray, motor_first: bool = False) -> None:
        q_motor = q.copy()
        q_motor[:3] = Q0[:3]  # held motor side of j1-j3
        stamp = k * DT_NS
        joint = make_joint_state(stamp, topics.JOINT_NAMES, q, v, np.zeros(12))
        motor = make_joint_state(stamp, topics.JOINT_NAMES, q_motor, np.zeros(12), np.zeros(12))
        for msg in (motor, joint) if motor_first else (joint, motor):
            (self.motor if msg is motor else self.joint).publish(msg)

    def effort_stamps(self) -> list[int]:
        return [stamp_to_ns(m.header.stamp) for m in self.efforts]

    def diag_messages(self, level: int) -> list[str]:
        return [
            s.message
            for arr in self.diagnostics
            for s in arr.status
            if s.name == NODE and s.level == bytes([level])
        ]


def _states(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """A smooth little motion from Q0 (well inside the divergence limits)."""
    rng = np.random.default_rng(7)
    v = rng.normal(0.0, 1e-3, 12)  # [rad/s]
    return [(Q0 + v * k * 1e-3, v.copy()) for k in range(n)]


def _start(run_node, params_file, **params) -> object:
    # wait_for_subscribers: nothing is published before this peer is matched (no flakes).
    # answer_states every: these tests check the verdict on each state they send.
    base = {"state_timeout_ms": 300.0, "wait_for_subscribers": 1, "answer_states": "every"}
    path = params_file(NODE, {**base, **params})
    return run_node("jem_controller", "--ros-args", "--params-file", str(path))


@pytest.mark.ros
def test_answers_each_state_exactly_as_the_library(run_node, ros_peer, params_file) -> None:
    node = _start(run_node, params_file)
    plant = FakePlant(ros_peer)
    assert plant.connected(), node.stderr()
    states = _states(30)
    for k, (q, v) in enumerate(states):
        plant.send(k, q, v, motor_first=bool(k % 2))  # either arrival order pairs up
    assert ros_peer.spin_until(lambda: len(plant.status) >= len(states), 20), node.stderr()
    assert ros_peer.spin_until(lambda: len(plant.efforts) >= len(states), 5)

    cfg = build_config(resolve_values({}))
    ctrl = Controller(load_model(), cfg, states[0][0])
    expected = [ctrl.step(step_time_s(k * DT_NS, 0), q, v) for k, (q, v) in enumerate(states)]
    assert plant.effort_stamps() == [k * DT_NS for k in range(len(states))]
    for msg, out in zip(plant.efforts, expected, strict=True):
        assert list(msg.name) == list(topics.ACTIVE_JOINT_NAMES)
        assert not msg.position and not msg.velocity
        assert np.array_equal(np.array(msg.effort), out.tau)  # bit for bit
    for k, st in enumerate(plant.status):  # status: every answer
        assert len(st.data) == status.SIZE
        assert st.data[status.SIM_TIME] == pytest.approx(k * 1e-3, abs=1e-12)
        assert st.data[status.MODE] == float(status.Mode.VSC)
        assert st.data[status.DIVERGED] == 0.0
    assert np.array_equal(np.array(plant.status[-1].data), expected[-1].status)
    # Poses and momentum at pose_rate_hz (100 Hz by default): every 10th state of 1 ms.
    pose_ks = [0, 10, 20]
    assert ros_peer.spin_until(lambda: len(plant.momentum) >= len(pose_ks), 5)
    ros_peer.spin_for(0.2)
    for pose, k in zip(plant.poses, pose_ks, strict=True):
        assert pose.header.frame_id == topics.BASE_FRAME
        assert stamp_to_ns(pose.header.stamp) == k * DT_NS
        assert pose.pose.position.z == expected[k].ee_position[2]
    assert [stamp_to_ns(m.header.stamp) for m in plant.desired] == [k * DT_NS for k in pose_ks]
    assert [m.vector.z for m in plant.momentum] == [expected[k].momentum[2] for k in pose_ks]

    # The mode topic is latched: a subscriber that comes late still learns the law.
    modes = ros_peer.subscribe(String, _t(topics.MODE), qos.MODE_QOS)
    assert ros_peer.spin_until(lambda: len(modes) >= 1, 10)
    assert modes[0].data == "vsc"
    assert "mode vsc" in node.stderr()
    rc, elapsed = node.stop()
    assert rc == 0 and elapsed < 1.0, node.stderr()


@pytest.mark.ros
def test_first_state_is_held_until_the_outputs_are_matched(run_node, ros_peer, params_file) -> None:
    node = _start(run_node, params_file)  # wait_for_subscribers: 1 (+1 on the effort)
    plant = FakePlant(ros_peer, recorder=False)  # the plant alone: one effort subscriber
    assert plant.connected(), node.stderr()
    (q0, v0), (q1, v1) = _states(2)
    plant.send(0, q0, v0)
    plant.send(1, q1, v1)
    ros_peer.spin_for(1.5)
    assert plant.efforts == [] and plant.status == []  # held, the "recorder" is missing
    assert "commanding stopped" not in node.stderr()  # holding is not a stale state
    plant.add_recorder()
    assert ros_peer.spin_until(
        lambda: len(plant.efforts) >= 2 and len(plant.recorded_efforts) >= 2, 20
    ), node.stderr()
    assert plant.effort_stamps() == [0, DT_NS]  # the late subscriber got every answer too
    assert "outputs matched" in node.stderr()
    node.stop()


@pytest.mark.ros
def test_rejects_invalid_states_and_never_uses_them(run_node, ros_peer, params_file) -> None:
    node = _start(run_node, params_file)
    plant = FakePlant(ros_peer)
    assert plant.connected(), node.stderr()
    (q0, v0), (q1, v1), (q2, v2) = _states(3)
    plant.send(0, q0, v0)
    bad = q1.copy()
    bad[5] = math.nan
    plant.send(1, bad, v1)
    wrong_names = make_joint_state(2 * DT_NS, topics.JOINT_NAMES[::-1], q2, v2, np.zeros(12))
    plant.joint.publish(wrong_names)
    plant.send(3, q2, v2)
    assert ros_peer.spin_until(lambda: len(plant.efforts) >= 2, 20), node.stderr()
    ros_peer.spin_for(0.3)
    assert plant.effort_stamps() == [0, 3 * DT_NS]
    assert node.wait_for_output("rejected", timeout=5), node.stderr()
    node.stop()


@pytest.mark.ros
def test_stale_state_stops_commanding_and_says_so(run_node, ros_peer, params_file) -> None:
    node = _start(run_node, params_file, state_timeout_ms=200.0)
    plant = FakePlant(ros_peer)
    assert plant.connected(), node.stderr()
    states = _states(4)
    for k in range(2):
        plant.send(k, *states[k])
    assert ros_peer.spin_until(lambda: len(plant.efforts) >= 2, 20), node.stderr()
    # No state for > 200 ms: a WARN in the log and on /diagnostics, and no effort.
    assert ros_peer.spin_until(lambda: bool(plant.diag_messages(1)), 5), node.stderr()
    assert "commanding stopped" in plant.diag_messages(1)[0]
    assert "commanding stopped" in node.stderr()
    assert len(plant.efforts) == 2
    # The next state is answered again.
    plant.send(2, *states[2])
    assert ros_peer.spin_until(lambda: len(plant.efforts) >= 3, 10), node.stderr()
    assert node.wait_for_output("resumed", timeout=5)
    node.stop()


@pytest.mark.ros
def test_divergence_publishes_last_status_and_exits_3(run_node, ros_peer, params_file) -> None:
    node = _start(run_node, params_file)
    plant = FakePlant(ros_peer)
    assert plant.connected(), node.stderr()
    (q0, v0), (q1, v1) = _states(2)
    plant.send(0, q0, v0)
    jumped = q1.copy()
    jumped[3] += 0.2  # [rad] main wrist pitch: far off the path, a huge torque
    plant.send(1, jumped, v1)
    deadline = time.monotonic() + 20
    while node.alive() and time.monotonic() < deadline:
        ros_peer.spin_for(0.05)
    ros_peer.spin_for(0.3)
    assert node.returncode == EXIT_DIVERGED, node.stderr()
    assert plant.effort_stamps() == [0]  # the divergent torque is never commanded
    last = plant.status[-1]
    assert last.data[status.DIVERGED] == 1.0 and last.data[status.SIM_TIME] == 1e-3
    errors = plant.diag_messages(2)
    assert errors and "beyond" in errors[0], plant.diagnostics  # the detector's reason
    assert "divergence at t = 0.001 s" in node.stderr()


@pytest.mark.ros
def test_latest_answers_only_the_newest_state_of_a_backlog(run_node, ros_peer, params_file) -> None:
    """``answer_states: latest`` (the default): a backlog is not worked off, the newest
    complete state is answered and the older ones are skipped and counted. The backlog
    is made by holding the node (wait_for_subscribers: the second effort subscriber
    comes only after every state was delivered)."""
    from rclpy.duration import Duration

    node = _start(run_node, params_file, answer_states="latest")
    plant = FakePlant(ros_peer, recorder=False)
    assert plant.connected(), node.stderr()
    states = _states(30)
    for k, (q, v) in enumerate(states):
        plant.send(k, q, v)
    for pub in (plant.joint, plant.motor):  # in the node's reader history
        assert pub.wait_for_all_acked(Duration(seconds=20))
    ros_peer.spin_for(1.0)  # and taken by its loop (it takes them while holding)
    assert not plant.efforts
    plant.add_recorder()  # releases the hold
    assert ros_peer.spin_until(lambda: len(plant.efforts) >= 1, 20), node.stderr()
    ros_peer.spin_for(0.5)
    assert plant.effort_stamps() == [29 * DT_NS]
    # The path starts at the first answered state, so the answer is the library's first step
    # from state 29.
    q, v = states[29]
    ctrl = Controller(load_model(), build_config(resolve_values({})), q)
    expected = ctrl.step(0.0, q, v)
    assert np.array_equal(np.array(plant.efforts[0].effort), expected.tau)
    assert ros_peer.spin_until(lambda: _health(plant.diagnostics) is not None, 10)
    health = _health(plant.diagnostics)
    assert (health["answered"], health["skipped"], health["rejected"]) == ("1", "29", "0")
    rc, _ = node.stop()
    assert rc == 0, node.stderr()


@pytest.mark.ros
def test_starts_from_the_shipped_params_file(run_node, ros_peer) -> None:
    node = run_node(
        "jem_controller", "--ros-args", "--params-file", str(PARAMS_DIR / "controller.yaml")
    )
    assert node.wait_for_output("waiting for /jem/joint_states", timeout=20), node.stderr()
    rc, elapsed = node.stop()
    assert rc == 0 and elapsed < 1.0
