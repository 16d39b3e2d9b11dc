"""StepMessages (the offline runner's CDR) gives the bytes rclpy gives for the plant node's
refilled states and for OutputMessages, step after step, divergent step included."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

from jem_bringup.runner.step_messages import StepMessages, step_topics
from jem_controller.config import ControllerConfig
from jem_controller.controller import Controller
from jem_controller.controller_node import OutputMessages
from jem_controller.quantities import default_model, initial_configuration
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams
from jem_dynamics_sim.sensors import Measurement
from jem_msgs_py import cdr, topics
from jem_msgs_py import status as st
from jem_msgs_py.convert import fill_joint_state, make_joint_state, ns_to_stamp

ALL = step_topics()


def _same_bytes(got: list[tuple[str, bytes]], reference: list[tuple[str, object]]) -> None:
    """Same topics in the same order; rclpy's length and bytes, padding aside."""
    assert [t for t, _ in got] == [t for t, _ in reference]
    for (topic, data), (_, msg) in zip(got, reference, strict=True):
        theirs = serialize_message(msg)
        keep = ~cdr.padding_mask(msg)
        assert len(data) == len(theirs), topic
        ours_b, theirs_b = np.frombuffer(data, np.uint8), np.frombuffer(theirs, np.uint8)
        assert np.array_equal(ours_b[keep], theirs_b[keep]), topic
        assert deserialize_message(data, type(msg)) == msg, topic


def _plant_reference(stamp_ns: int, m: Measurement) -> list[tuple[str, object]]:
    """The plant node's messages: /clock and the two refilled JointStates."""
    motor = make_joint_state(0, topics.JOINT_NAMES)
    joint = make_joint_state(0, topics.JOINT_NAMES)
    fill_joint_state(motor, stamp_ns, m.motor_position, m.motor_velocity, m.joint_effort)
    fill_joint_state(joint, stamp_ns, m.output_position, m.output_velocity, m.joint_effort)
    return [
        (topics.CLOCK, Clock(clock=ns_to_stamp(stamp_ns))),
        (topics.resolve(topics.MOTOR_STATES), motor),
        (topics.resolve(topics.JOINT_STATES), joint),
    ]


def test_step_messages_are_the_nodes_messages() -> None:
    model = default_model()
    plant = FlexibleJointPlant(model, PlantParams.from_model(model), initial_configuration())
    ctrl = Controller(model, ControllerConfig(law="vsc"), plant.q)
    outputs = OutputMessages()
    steps = StepMessages(ALL)
    rng = np.random.default_rng(3)
    for k in range(5):
        stamp_ns = 7_000_000_000 + k * 1_000_000  # seconds and nanoseconds both set
        meas = Measurement(*(rng.normal(size=12) for _ in range(5)))
        _same_bytes(steps.plant(stamp_ns, meas), _plant_reference(stamp_ns, meas))
        out = ctrl.step(k * 1e-3, plant.q, plant.v)
        reference = [(topics.resolve(t), m) for t, m in outputs(stamp_ns, out)]
        _same_bytes(steps.controller(stamp_ns, out), reference)
        plant.step(out.tau)
    bad = dataclasses.replace(out, diverged="t=0.004 s: test", tau=np.full(9, np.nan))
    reference = [(topics.resolve(t), m) for t, m in outputs(9_000_000, bad)]
    got = steps.controller(9_000_000, bad)
    assert steps.effort_topic not in [t for t, _ in got]
    _same_bytes(got, reference)  # DIVERGED set in the status, as OutputMessages does
    assert np.asarray(bad.status)[st.DIVERGED] == 0.0  # the controller's row is not touched


def test_only_recorded_topics() -> None:
    steps = StepMessages({topics.CLOCK, topics.resolve(topics.STATUS)})
    meas = Measurement(*(np.zeros(12) for _ in range(5)))
    assert [t for t, _ in steps.plant(0, meas)] == [topics.CLOCK]
    empty = StepMessages(set())
    assert empty.plant(0, meas) == []


def test_offline_bag_is_in_log_time_order(tmp_path) -> None:
    """Raw records in file order never go back in log time (mcap doctor
    --strict-message-order), and every recorded topic is in the file, /diagnostics too."""
    from helpers import PARAMS_DIR

    from jem_bringup.runner.offline import run_offline
    from jem_bringup.runner.plant_setup import plant_setup
    from jem_bringup.runner.recording import recorded_topics
    from jem_bringup.runner.scenario import load_scenario
    from jem_controller.controller_params import build_config, resolve_values
    from jem_msgs_py.bag import BagReader, scan

    scenario = load_scenario(PARAMS_DIR / "scenarios" / "sim2.yaml")
    setup = plant_setup(scenario.plant, 0.2)
    config = build_config(resolve_values(scenario.controller))
    result = run_offline(scenario, tmp_path / "run", setup=setup, config=config)
    assert result.outcome == "completed" and result.steps == 201
    log_times: list[int] = []
    found = scan(tmp_path / "run", on_message=lambda m: log_times.append(m.log_time))
    assert found.complete and found.error is None
    # Per state: clock, two states, effort, status; poses and momentum at 100 Hz (21 of each).
    assert len(log_times) == found.message_count >= 5 * 201 + 3 * 21
    assert all(a <= b for a, b in itertools.pairwise(log_times))
    with BagReader(tmp_path / "run") as reader:
        counts = {t: i.message_count for t, i in reader.topics().items()}
    assert set(counts) == set(recorded_topics(scenario.recorder))
    assert counts[topics.DIAGNOSTICS] == 0 and counts[topics.resolve(topics.STATUS)] == 201
    assert counts[topics.resolve(topics.EE_POSE)] == counts[topics.resolve(topics.MOMENTUM)] == 21
