"""Bag throughput: offline write, read (raw and decoded), verify, the size on disk, and the
offline runner's bag path old and new.

Writes a lockstep-shaped bag (clock, joint/motor states, ee pose, momentum, status:
6 messages per 1 ms step) with :class:`jem_msgs_py.bag.BagWriter`, then reads it back.
Prints messages per second of each stage; ``run()`` returns the figures as a dict.
A 40 s scenario is 240 k messages: divide by the rates to get its cost.

The runner's bag path (``step_path``): the 8 messages of an offline step (plant:
clock, motor and joint states; controller: effort, two poses, momentum, status) from
the arrays to the file, timed per step, four ways in the same run: rclpy messages +
``serialize_message`` (the old encoder) or :class:`StepMessages` (the new one), into
the ``python`` or the ``foxglove`` backend. Each way runs ``--repeats`` times,
interleaved; the median counts.

    python bench/bench_bag.py [--steps 5000] [--path-steps 10000] [--repeats 5] [--smoke]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

from bag_fixtures import write_run_bag

from jem_msgs_py.bag import BagReader, BagWriter, verify

STEP_MESSAGES = 8
POOL = 64  # distinct steps cycled through (random values: compression sees real entropy)


def _pool(rng: np.random.Generator) -> list[tuple[Any, Any]]:
    """(measurement, controller output) pairs with the fields the runner records."""
    from jem_dynamics_sim.sensors import Measurement
    from jem_msgs_py import status

    out = []
    for _ in range(POOL):
        meas = Measurement(*(rng.normal(size=12) for _ in range(5)))
        ctrl = SimpleNamespace(
            tau=rng.normal(size=9),
            ee_position=rng.normal(size=3),
            ee_quaternion_xyzw=rng.normal(size=4),
            ee_position_desired=rng.normal(size=3),
            ee_quaternion_desired_xyzw=rng.normal(size=4),
            momentum=rng.normal(size=3),
            status=rng.normal(size=status.SIZE),
            diverged=None,
        )
        out.append((meas, ctrl))
    return out


def _old_encoder(table: dict[str, Any]):
    """The runner before: refilled rclpy messages, ``serialize_message`` each."""
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from jem_controller.controller_node import OutputMessages
    from jem_msgs_py import topics
    from jem_msgs_py.convert import fill_joint_state, make_joint_state, ns_to_stamp

    clock = Clock()
    motor = make_joint_state(0, topics.JOINT_NAMES)
    joint = make_joint_state(0, topics.JOINT_NAMES)
    outputs = OutputMessages()
    motor_topic = topics.resolve(topics.MOTOR_STATES)
    joint_topic = topics.resolve(topics.JOINT_STATES)

    def step(writer: BagWriter, ns: int, meas: Any, ctrl: Any) -> None:
        clock.clock = ns_to_stamp(ns)
        writer.write(topics.CLOCK, serialize_message(clock), ns)
        fill_joint_state(motor, ns, meas.motor_position, meas.motor_velocity, meas.joint_effort)
        fill_joint_state(joint, ns, meas.output_position, meas.output_velocity, meas.joint_effort)
        writer.write(motor_topic, serialize_message(motor), ns)
        writer.write(joint_topic, serialize_message(joint), ns)
        for topic, msg in outputs(ns, ctrl):
            writer.write(topics.resolve(topic), serialize_message(msg), ns)

    return step


def _new_encoder(table: dict[str, Any]):
    """The runner now: :class:`StepMessages` (fixed CDR layouts, one batch per node)."""
    from jem_bringup.runner.step_messages import StepMessages

    steps = StepMessages(set(table))

    def step(writer: BagWriter, ns: int, meas: Any, ctrl: Any) -> None:
        writer.write_many(steps.plant(ns, meas), ns)
        writer.write_many(steps.controller(ns, ctrl), ns)

    return step


def step_path(n_steps: int = 10_000, repeats: int = 5) -> dict[str, dict[str, float]]:
    """Median us per step and messages per second of each encoder x backend (module doc)."""
    from jem_bringup.runner.step_messages import step_topics
    from jem_msgs_py import topics
    from jem_msgs_py.recorder_node import contract_topics

    wanted = {topics.DIAGNOSTICS, *step_topics()}
    table = {k: v for k, v in contract_topics().items() if k in wanted}
    pool = _pool(np.random.default_rng(0))
    ways = {
        f"{enc}+{backend}": (make, backend)
        for enc, make in (("rclpy", _old_encoder), ("cdr", _new_encoder))
        for backend in ("python", "foxglove")
    }
    times: dict[str, list[float]] = {name: [] for name in ways}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            for name, (make, backend) in ways.items():
                step = make(table)
                writer = BagWriter(Path(tmp), f"{name.replace('+', '_')}_{r}", backend=backend)
                for topic, (msg_type, profile) in table.items():
                    writer.add_topic(topic, msg_type, profile)
                t0 = time.perf_counter()
                for k in range(n_steps):
                    meas, ctrl = pool[k % POOL]
                    step(writer, k * 1_000_000, meas, ctrl)
                writer.close()  # the summary and fsync are part of the cost
                times[name].append(time.perf_counter() - t0)
                assert writer.message_count == STEP_MESSAGES * n_steps
    out = {}
    for name, samples in times.items():
        median = statistics.median(samples)
        out[name] = {
            "us_per_step": median / n_steps * 1e6,
            "us_per_message": median / (n_steps * STEP_MESSAGES) * 1e6,
            "msgs_per_s": n_steps * STEP_MESSAGES / median,
            "steps_per_s": n_steps / median,
        }
    return out


# ``run()`` arguments of a smoke run (``--smoke``, ``run_all.py --smoke``).
SMOKE = {"steps": 200, "path_steps": 200, "repeats": 1}


def run(steps: int = 5000, path_steps: int = 10_000, repeats: int = 5) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        bag = write_run_bag(Path(tmp), "bench", steps=steps)
        t_write = time.perf_counter() - t0
        with BagReader(bag) as reader:
            n = reader.message_count
            t0 = time.perf_counter()
            raw = sum(1 for _ in reader.messages())
            t_raw = time.perf_counter() - t0
            t0 = time.perf_counter()
            dec = sum(1 for _ in reader.decoded())
            t_dec = time.perf_counter() - t0
        t0 = time.perf_counter()
        assert verify(bag) is None
        t_verify = time.perf_counter() - t0
        size = (bag / "bench_0.mcap").stat().st_size
    assert raw == dec == n
    # The write figure includes building and serialising the messages (as the offline
    # runner does), not only BagWriter.write.
    return {
        "messages": float(n),
        "write_msgs_per_s": n / t_write,
        "read_raw_msgs_per_s": n / t_raw,
        "read_decoded_msgs_per_s": n / t_dec,
        "verify_msgs_per_s": n / t_verify,
        "bytes_per_message": size / n,
        "step_path": step_path(path_steps, repeats),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="1 ms steps to write")
    parser.add_argument("--path-steps", type=int, default=10_000, help="steps per path run")
    parser.add_argument("--repeats", type=int, default=5, help="runs per path, the median counts")
    parser.add_argument(
        "--smoke", action="store_true", help="a short run that only checks the code"
    )
    args = parser.parse_args(argv)
    if args.smoke:
        args.steps, args.path_steps, args.repeats = (
            SMOKE["steps"],
            SMOKE["path_steps"],
            SMOKE["repeats"],
        )
    if min(args.steps, args.path_steps, args.repeats) < 1:
        print("bench_bag: --steps, --path-steps and --repeats must be >= 1", file=sys.stderr)
        return 2
    figures = run(args.steps, args.path_steps, args.repeats)
    paths = figures.pop("step_path")
    for key, value in figures.items():
        print(f"{key:26s} {value:12.1f}")
    print(f"offline bag path, {STEP_MESSAGES} messages per step, median of {args.repeats}:")
    print(f"{'encoder+backend':18s} {'us/step':>9s} {'us/msg':>8s} {'msgs/s':>10s} {'steps/s':>9s}")
    for name, f in paths.items():
        print(
            f"{name:18s} {f['us_per_step']:9.1f} {f['us_per_message']:8.2f} "
            f"{f['msgs_per_s']:10.0f} {f['steps_per_s']:9.0f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
