"""The scenario in one process, without ROS: the plant node's loop and the controller node's step.

The loop is the lockstep protocol with the wire cut out: for k = 0, 1, ...

1. measure the plant (``Sensors.measure``), stamp t_k = k dt_ns;
2. record ``/clock``, ``/jem/motor_states``, ``/jem/joint_states`` as the plant
   node publishes them;
3. ``Controller.step(t_k, q, v, q_motor)`` with the arrays those messages carry
   (float64 survives CDR exactly), record the controller's messages
   (:class:`jem_controller.answer_wire.AnswerEncoder`, the node's own encoder: the
   poses and the momentum at the scenario's ``pose_rate_hz``);
4. stop at a divergence (the controller node would exit 3) or after the end
   time; otherwise ``plant.step(tau)`` and go on.

So the joint trajectory of an offline run is bitwise the one of a lockstep ROS
run of the same scenario, and its bag holds the same messages. The per-step messages are
encoded straight from the arrays
(:class:`jem_controller.runner.step_messages.StepMessages`: the bytes rclpy gives for
the nodes' messages, padding aside), the rare ones (mode, diagnostics) by
:func:`jem_msgs_py.cdr.serialize`, and written with the compiled MCAP backend into the
same rosbag2 layout, log time = sim time, so the file is in log-time order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from std_msgs.msg import String

from jem_controller.config import ControllerConfig
from jem_controller.controller_node import diagnostic, mode_name, step_time_s
from jem_controller.controller_params import resolve_values
from jem_controller.runner.plant_setup import PlantSetup
from jem_controller.runner.recording import declare_topics, recorded_topics
from jem_controller.runner.scenario import Scenario
from jem_controller.runner.step_messages import StepMessages
from jem_msgs_py import cdr, topics
from jem_msgs_py.bag import BagWriter
from jem_msgs_py.convert import ConversionError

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
            writer.write(topic, cdr.serialize(msg), stamp_ns)

    write_many = writer.write_many
    # The node's pose rate from the scenario, so the bag holds what the node would publish.
    pose_rate_hz = resolve_values(scenario.controller)["pose_rate_hz"]
    step_messages = StepMessages(recorded, pose_rate_hz=pose_rate_hz)
    controller: Any = None
    first_ns = 0
    mode = None
    result = OfflineResult(outcome="completed", steps=0)
    tau = setup.initial_tau()
    try:
        for k in range(setup.n_states):
            stamp_ns = k * setup.dt_ns
            meas = sensors.measure(plant, tau)
            write_many(step_messages.plant(stamp_ns, meas), stamp_ns)  # as the plant publishes
            result.steps += 1
            if controller is None:
                first_ns = stamp_ns
                controller = Controller(model, config, meas.output_position)
            t = step_time_s(stamp_ns, first_ns)
            out = controller.step(
                t, meas.output_position, meas.output_velocity, meas.motor_position
            )
            write_many(step_messages.controller(stamp_ns, out), stamp_ns)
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
                tau = setup.applied_tau(out.tau)  # what the effort message carries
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
