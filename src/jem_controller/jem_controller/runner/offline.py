"""The scenario in one process, without ROS: the plant node's loop and the controller node's step.

The loop is the lockstep protocol with the wire cut out: for k = 0, 1, ...

1. measure the plant (``Sensors.measure``), stamp t_k = k dt_ns;
2. record ``/clock``, ``/jem/motor_states``, ``/jem/joint_states`` as the plant
   node publishes them;
3. ``Controller.step(t_k, q, v, q_motor)`` with the arrays those messages carry
   (float64 survives CDR exactly), record the controller's messages
   (:class:`jem_controller.controller_node.OutputMessages`, the node's own code);
4. stop at a divergence (the controller node would exit 3) or after the end
   time; otherwise ``plant.step(tau)`` and go on.

So the joint trajectory of an offline run is bitwise the one of a lockstep ROS
run of the same scenario. Messages are serialised with ``rclpy.serialization``
into the same rosbag2 layout, log time = sim time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from jem_controller.config import ControllerConfig
from jem_controller.controller_node import (
    OutputMessages,
    diagnostic,
    mode_name,
    step_time_s,
)
from jem_controller.runner.plant_setup import PlantSetup
from jem_controller.runner.recording import declare_topics, recorded_topics
from jem_controller.runner.scenario import Scenario
from jem_msgs_py import topics
from jem_msgs_py.bag import BagWriter
from jem_msgs_py.convert import ConversionError, fill_joint_state, make_joint_state, ns_to_stamp

PROGRESS_EVERY = 500  # steps between progress calls


@dataclass
class OfflineResult:
    outcome: str  # "completed" | "diverged" | "failed"
    steps: int  # plant states published
    diverged_at: float | None = None
    message: str = ""  # why it failed


def run_offline(
    scenario: Scenario,
    bag_dir: Path,
    *,
    setup: PlantSetup,
    config: ControllerConfig,
    progress: Callable[[float, float], None] | None = None,
) -> OfflineResult:
    """Run ``scenario`` in this process and write the bag to ``bag_dir``."""
    from jem_controller.controller import Controller

    plant, sensors = setup.build()
    model = setup.controller_model(scenario.controller)
    table = recorded_topics(scenario.recorder)
    recorded = set(table)
    writer = BagWriter(bag_dir, bag_dir.name, overwrite=True)
    declare_topics(writer, table)

    def record(topic: str, msg: Any, stamp_ns: int) -> None:
        if topic in recorded:
            writer.write_message(topic, msg, stamp_ns)

    joint_states = topics.resolve(topics.JOINT_STATES)
    motor_states = topics.resolve(topics.MOTOR_STATES)
    controller: Any = None
    first_ns = 0
    mode = None
    result = OfflineResult(outcome="completed", steps=0)
    tau = setup.initial_tau()
    # One message of each plant topic, refilled per step as the plant node does (each is
    # serialised inside ``record`` before the next refill).
    clock_msg = Clock()
    motor_msg = make_joint_state(0, topics.JOINT_NAMES)
    joint_msg = make_joint_state(0, topics.JOINT_NAMES)
    outputs = OutputMessages()
    try:
        for k in range(setup.n_states):
            stamp_ns = k * setup.dt_ns
            meas = sensors.measure(plant, tau)
            clock_msg.clock = ns_to_stamp(stamp_ns)
            record(topics.CLOCK, clock_msg, stamp_ns)
            fill_joint_state(
                motor_msg,
                stamp_ns,
                meas.motor_position,
                meas.motor_velocity,
                meas.joint_effort,
            )
            fill_joint_state(
                joint_msg,
                stamp_ns,
                meas.output_position,
                meas.output_velocity,
                meas.joint_effort,
            )
            record(motor_states, motor_msg, stamp_ns)
            record(joint_states, joint_msg, stamp_ns)
            result.steps += 1
            if controller is None:
                first_ns = stamp_ns
                controller = Controller(model, config, meas.output_position)
            t = step_time_s(stamp_ns, first_ns)
            out = controller.step(
                t, meas.output_position, meas.output_velocity, meas.motor_position
            )
            effort_msg = None
            for topic, msg in outputs(stamp_ns, out):
                record(topics.resolve(topic), msg, stamp_ns)
                if topic == topics.EFFORT_COMMAND:
                    effort_msg = msg
            if out.mode != mode:
                mode = out.mode
                record(topics.resolve(topics.MODE), String(data=mode_name(mode)), stamp_ns)
            if out.diverged is not None:
                diag = diagnostic(stamp_ns, 2, out.diverged, {"t_s": f"{t:.3f}"})
                record(topics.DIAGNOSTICS, diag, stamp_ns)
                result.outcome, result.diverged_at = "diverged", t
                break
            if k + 1 == setup.n_states:
                break  # the last state is answered, the plant stops (as the node does)
            try:
                tau = setup.applied_tau(effort_msg)
            except ConversionError as exc:  # the plant node would refuse it and time out
                result.outcome = "failed"
                result.message = f"jem_plant would reject the effort at t = {t:.3f} s: {exc}"
                break
            plant.step(tau)
            if progress is not None and k % PROGRESS_EVERY == 0:
                progress(stamp_ns * 1e-9, setup.end_time_s)
    finally:
        writer.close()
    return result
