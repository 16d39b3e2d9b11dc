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
run of the same scenario. The per-step messages are encoded straight from the arrays
(:class:`jem_bringup.runner.step_messages.StepMessages`: the bytes rclpy gives for
the nodes' messages, padding aside), the rare ones (mode, diagnostics) by
:func:`jem_msgs_py.cdr.serialize`, and written with the compiled MCAP backend into the
same rosbag2 layout, log time = sim time, so the file is in log-time order. As the
recorder does (its parameters from the scenario's ``jem_recorder`` section), the bag
starts with ``/robot_description`` and ``/tf_static`` and gets a ``/tf`` from the joint
states at ``tf_rate_hz`` (:class:`jem_msgs_py.transforms.BagTransforms`), written after
the step's controller messages.

When the measurement is the plant state itself (no sensor noise or quantisation, brakes
released, both steps compiled: :func:`fused_loop_possible`), steps 1-4 run in C++ in chunks
of :data:`CHUNK_STEPS` (``jem_core.run_closed_loop``, which also applies the plant node's
effort check) and each chunk's messages are encoded at once
(:class:`jem_bringup.runner.chunk_messages.ChunkMessages`) and written in the per-step
order with the same log times: the same bag, message for message and byte for byte, as the
per-step loop, which stays the path of every other scenario.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from std_msgs.msg import String

from jem_bringup.runner.chunk_messages import ChunkMessages
from jem_bringup.runner.plant_setup import PlantSetup
from jem_bringup.runner.recording import declare_topics, recorded_topics, recorded_transforms
from jem_bringup.runner.scenario import Scenario
from jem_bringup.runner.step_messages import StepMessages
from jem_controller.config import ControllerConfig
from jem_controller.controller_node import diagnostic, mode_name, step_time_s
from jem_controller.controller_params import resolve_values
from jem_controller.divergence import Divergence
from jem_msgs_py import cdr, topics
from jem_msgs_py.bag import BagWriter
from jem_msgs_py.convert import ConversionError
from jem_msgs_py.status import Mode
from jem_msgs_py.transforms import BagTransforms

PROGRESS_EVERY = 500  # steps between progress calls (per-step loop)
CHUNK_STEPS = 1000  # steps of one fused closed-loop call (its record: ~0.8 MB)

# Why jem_core.run_closed_loop stopped (its ``stop``).
_COUNT, _END, _DIVERGED, _REFUSED, _NONFINITE = range(5)


@dataclass
class OfflineResult:
    outcome: str  # "completed" | "diverged" | "failed"
    steps: int  # plant states published
    diverged_at: float | None = None
    message: str = ""  # why it failed


def fused_loop_possible(plant: Any, sensors: Any, config: ControllerConfig) -> bool:
    """Whether the fused C++ loop reproduces the per-step loop for this plant and sensors.

    It measures the plant state as it is: no sensor noise or quantisation, brakes released,
    the compiled plant of 12 joints and the compiled controller. Otherwise the per-step
    Python loop runs (noise draws, quantisation and the braked arm live in Python only).
    """
    p = sensors.params
    if p.output_resolution_rad or p.motor_resolution_rad:
        return False
    if p.output_noise_rad or p.motor_noise_rad:
        return False
    inner = getattr(plant, "_plant", None)
    return (
        config.backend == "compiled"
        and not plant.braked
        and inner is not None
        and inner._core is not None
        and inner.model.nv == 12
    )


def run_offline(
    scenario: Scenario,
    bag_dir: Path | None,
    *,
    setup: PlantSetup,
    config: ControllerConfig,
    progress: Callable[[float, float], None] | None = None,
    fused: bool | None = None,
    controller_model: Any | None = None,
    sink: Any | None = None,
) -> OfflineResult:
    """Run ``scenario`` in this process and write the bag to ``bag_dir``.

    ``fused``: None (default) takes the fused C++ loop when :func:`fused_loop_possible`,
    False forces the per-step loop, True requires the fused loop (ValueError if impossible).
    ``progress(t_s, end_s)`` is called every :data:`PROGRESS_EVERY` steps of the per-step
    loop, after every chunk of the fused one.

    ``controller_model``: the controller's own pin.Model (model error: a controller that
    believes other inertias than the plant has); default the scenario's (its ``urdf_path``,
    else the plant's model). ``sink``: instead of a bag, an object with the writer's
    ``add_topic``, ``write``, ``write_many``, ``write_batch`` and ``close`` that receives
    only the topics a summary reads (:class:`jem_bringup.runner.summary.SummarySink`);
    ``bag_dir`` is then ignored.
    """
    plant, sensors = setup.build()
    possible = fused_loop_possible(plant, sensors, config)
    if fused and not possible:
        raise ValueError(
            "the fused loop needs noise-free, unquantised sensors, brakes released "
            "and the compiled plant and controller"
        )
    table = recorded_topics(scenario.recorder)
    transforms = recorded_transforms(scenario.recorder)
    if sink is not None:  # what the summary reads: the other messages are not even encoded
        from jem_bringup.runner.summary import SUMMARY_TOPICS

        table = {t: spec for t, spec in table.items() if t in SUMMARY_TOPICS}
        transforms = None  # the summary reads no transforms
        writer = sink
    else:
        if bag_dir is None:
            raise ValueError("run_offline needs a bag_dir or a sink")
        writer = BagWriter(bag_dir, bag_dir.name, overwrite=True)
    declare_topics(writer, table)
    if transforms is not None:  # as the recorder logs them: at the first stamp, first
        for topic, data in transforms.start_messages(0):
            writer.write(topic, data, 0)
    loop = _Loop(scenario, setup, config, plant, sensors, writer, set(table), progress)
    loop.transforms = transforms
    if controller_model is not None:
        loop.model = controller_model
    try:
        if possible and fused is not False:
            loop.fused_steps()
        else:
            loop.python_steps(0)
    finally:
        writer.close()
    return loop.result


class _Loop:
    """The state of one offline run, shared by the per-step and the fused paths."""

    def __init__(
        self,
        scenario: Scenario,
        setup: PlantSetup,
        config: ControllerConfig,
        plant: Any,
        sensors: Any,
        writer: BagWriter,
        recorded: set[str],
        progress: Callable[[float, float], None] | None,
    ) -> None:
        self.setup, self.config, self.plant, self.sensors = setup, config, plant, sensors
        self.model = setup.controller_model(scenario.controller)
        self.writer, self.recorded, self.progress = writer, recorded, progress
        # The node's pose rate from the scenario, so the bag holds what the node publishes.
        pose_rate_hz = resolve_values(scenario.controller)["pose_rate_hz"]
        self.step_messages = StepMessages(recorded, pose_rate_hz=pose_rate_hz)
        self.controller: Any = None
        self.first_ns = 0
        self.mode: Mode | None = None
        self.tau = setup.initial_tau()
        self.result = OfflineResult(outcome="completed", steps=0)
        self.transforms: BagTransforms | None = None  # /tf from the joint states

    def tf_of(self, stamps_ns: np.ndarray, positions: np.ndarray) -> dict[int, bytes]:
        """Row -> ``/tf`` of the states (stamps, output positions) the schedule picks."""
        if self.transforms is None:
            return {}
        rows = self.transforms.due_rows(stamps_ns)
        if rows.size == 0:
            return {}
        data = self.transforms.tf(stamps_ns[rows], positions[rows])
        return dict(zip(rows.tolist(), data, strict=True))

    def record(self, topic: str, msg: Any, stamp_ns: int) -> None:
        if topic in self.recorded:
            self.writer.write(topic, cdr.serialize(msg), stamp_ns)

    def python_steps(self, k_start: int) -> None:
        """The per-step loop from state ``k_start`` to the end of the run."""
        from jem_controller.controller import Controller

        setup, sensors, plant, result = self.setup, self.sensors, self.plant, self.result
        write_many = self.writer.write_many
        step_messages = self.step_messages
        progress = self.progress
        for k in range(k_start, setup.n_states):
            stamp_ns = k * setup.dt_ns
            meas = sensors.measure(plant, self.tau)
            write_many(step_messages.plant(stamp_ns, meas), stamp_ns)  # as the plant publishes
            result.steps += 1
            if self.controller is None:
                self.first_ns = stamp_ns
                self.controller = Controller(self.model, self.config, meas.output_position)
            t = step_time_s(stamp_ns, self.first_ns)
            out = self.controller.step(
                t, meas.output_position, meas.output_velocity, meas.motor_position
            )
            write_many(step_messages.controller(stamp_ns, out), stamp_ns)
            tf = self.transforms
            if tf is not None and tf.schedule.due(stamp_ns):  # as the recorder: from the state
                data = tf.tf(np.array([stamp_ns]), meas.output_position[None])[0]
                self.writer.write(topics.TF, data, stamp_ns)
            if out.mode != self.mode:
                self.mode = out.mode
                self.record(topics.resolve(topics.MODE), String(data=mode_name(out.mode)), stamp_ns)
            if out.diverged is not None:
                diag = diagnostic(stamp_ns, 2, out.diverged, {"t_s": f"{t:.3f}"})
                self.record(topics.DIAGNOSTICS, diag, stamp_ns)
                result.outcome, result.diverged_at = "diverged", t
                return
            if k + 1 == setup.n_states:
                return  # the last state is answered, the plant stops (as the node does)
            try:
                self.tau = setup.applied_tau(out.tau)  # what the effort message carries
            except ConversionError as exc:  # the plant node would refuse it and time out
                self._refused(t, exc)
                return
            plant.step(self.tau)
            if progress is not None and k % PROGRESS_EVERY == 0:
                progress(stamp_ns * 1e-9, setup.end_time_s)

    def _refused(self, t: float, exc: ConversionError) -> None:
        self.result.outcome = "failed"
        self.result.message = f"jem_plant would reject the effort at t = {t:.3f} s: {exc}"

    def fused_steps(self) -> None:
        """The run in chunks of the fused C++ loop (see :func:`fused_loop_possible`).

        Two record buffers: while this thread encodes and writes chunk i, a worker thread
        runs chunk i + 1 (``run_closed_loop`` releases the GIL), so with a second core the
        bag costs little more than the loop. The plant and the controller are used by one
        thread at a time: chunk i + 1 starts once chunk i's torque, step count and switch
        events have been read.
        """
        import jem_core
        from jem_controller.controller import Controller

        setup, result = self.setup, self.result
        n_states = setup.n_states
        inner = self.plant._plant  # the FlexibleJointPlant of the released BrakedArm
        plant_core = inner._core
        # The controller starts at the first measured state: the plant state (no noise).
        self.first_ns = 0
        self.controller = Controller(self.model, self.config, self.plant.q)
        core = self.controller._core
        chunk = ChunkMessages(self.step_messages)
        self.q_columns = chunk.columns["q"]
        buffers = [
            (np.empty((CHUNK_STEPS, jem_core.RECORD_SIZE)), np.empty(CHUNK_STEPS, dtype=np.int32))
            for _ in range(2)
        ]
        tau = np.array(self.tau, dtype=np.float64)  # applied torque, updated in place
        limit = np.asarray(setup.config.plant.torque_limit, dtype=np.float64)
        tau_cols, q_cols, v_cols = (chunk.columns[c] for c in ("tau", "q", "v"))

        def launch(k: int, buffer: int) -> Future:
            record, flags = buffers[buffer]
            n = min(CHUNK_STEPS, n_states - k)
            return pool.submit(
                jem_core.run_closed_loop,
                plant_core,
                core,
                tau,
                limit,
                k,
                n_states,
                setup.dt_ns,
                self.first_ns,
                record,
                flags,
                n,
            )

        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="jem_closed_loop") as pool:
            k, buffer, seen = 0, 0, plant_core.steps
            pending = launch(k, buffer)
            while True:
                n, stop = pending.result()
                inner.steps += plant_core.steps - seen  # the wrapper's step count stays true
                seen = plant_core.steps
                self.tau = tau.copy()
                self._sync_events()
                record, flags = buffers[buffer]
                if n:  # the state of the last step, for Controller.last_quantities on demand
                    last = record[n - 1]
                    self.controller._last_state = (last[q_cols].copy(), last[v_cols].copy())
                k0, k = k, k + n
                result.steps += n
                if stop == _COUNT and k < n_states:
                    buffer ^= 1
                    pending = launch(k, buffer)
                self._write_chunk(chunk, k0, record[:n], flags[:n], stop == _DIVERGED)
                if stop == _COUNT:
                    if self.progress is not None:
                        self.progress((k - 1) * setup.dt_ns * 1e-9, setup.end_time_s)
                    if k < n_states:
                        continue
                    return
                t = step_time_s((k - 1) * setup.dt_ns, self.first_ns)
                if stop == _DIVERGED:
                    result.outcome, result.diverged_at = "diverged", t
                elif stop == _REFUSED:  # the plant node's own check gives the message
                    try:
                        setup.applied_tau(record[n - 1, tau_cols].copy())
                    except ConversionError as exc:
                        self._refused(t, exc)
                    else:
                        raise RuntimeError("closed loop: refused an effort applied_tau takes")
                elif stop == _NONFINITE:  # the per-step path raises what the controller raises
                    self.python_steps(k)
                return

    def _write_chunk(
        self, chunk: ChunkMessages, k0: int, record: np.ndarray, flags: np.ndarray, diverged: bool
    ) -> None:
        """The messages of steps k0 .. k0 + len(record) - 1 as the per-step loop writes them."""
        n = len(record)
        if n == 0:
            return
        stamps = (k0 + np.arange(n, dtype=np.int64)) * self.setup.dt_ns
        modes = flags & 3
        previous = np.empty(n, dtype=modes.dtype)
        previous[0] = -1 if self.mode is None else int(self.mode)
        previous[1:] = modes[:-1]
        extras: dict[int, list[tuple[str, bytes]]] = {
            i: [(topics.TF, data)]
            for i, data in self.tf_of(stamps, record[:, self.q_columns]).items()
        }
        mode_topic = topics.resolve(topics.MODE)
        for i in np.flatnonzero(modes != previous):
            if mode_topic in self.recorded:
                msg = String(data=mode_name(Mode(int(modes[i]))))
                extras.setdefault(int(i), []).append((mode_topic, cdr.serialize(msg)))
        self.mode = Mode(int(modes[-1]))
        if diverged:
            stamp_ns = int(stamps[-1])
            t = step_time_s(stamp_ns, self.first_ns)
            t_d, reason = self.controller._core.divergence()
            text = str(Divergence(t=t_d, reason=reason))
            if topics.DIAGNOSTICS in self.recorded:
                diag = diagnostic(stamp_ns, 2, text, {"t_s": f"{t:.3f}"})
                extras.setdefault(n - 1, []).append((topics.DIAGNOSTICS, cdr.serialize(diag)))
        self.writer.write_batch(
            *chunk.encode(stamps, record, diverged_last=diverged, extras=extras)
        )

    def _sync_events(self) -> None:
        """The wrapper's switch list, as ``Controller.step`` keeps it."""
        from jem_controller.supervisor import SwitchEvent

        ctrl = self.controller
        while len(ctrl._events) < ctrl._core.event_count:
            t_e, frm, to, measure, reason, hold = ctrl._core.event(len(ctrl._events))
            ctrl._events.append(
                SwitchEvent(t_e, Mode(frm), Mode(to), measure, reason, momentum_hold=hold)
            )
