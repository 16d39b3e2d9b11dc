"""Plant node throughput over ROS: lockstep steps per second, realtime cycle health.

Run: ``python bench/bench_plant_node.py [--seconds 5] [--smoke]`` (prints the figures),
or import and call ``run()`` (returns them as a dict). Starts ``jem_plant`` as a process in a
private ROS domain and answers its states from an in-process fake controller
that sends zero torque, so the figure is the plant node plus one minimal peer
(the real controller's own step time comes on top). Lockstep gives the states
per second; realtime reports the diagnostics counters of a short run
(``late``, ``missing`` and ``overruns`` show whether the host keeps 1 kHz).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from jem_msgs_py import qos
from jem_msgs_py.convert import make_joint_state
from jem_msgs_py.diagnostics import status_values
from jem_msgs_py.topics import ACTIVE_JOINT_NAMES

PLANT = str(Path(sys.executable).parent / "jem_plant")
ZERO = [0.0] * 9
# ``run()`` arguments of a smoke run (``--smoke``, ``run_all.py --smoke``).
SMOKE = {"seconds": 1.0}


def _session(domain: int, params: list[str], seconds: float) -> dict:
    """Run the plant with ``-p`` overrides ``params`` for ``seconds`` of answering."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    args = [PLANT, "--ros-args", "-p", "diagnostics_period_s:=0.25"]
    for p in params:
        args += ["-p", p]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_peer", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    pub = node.create_publisher(JointState, "/jem/effort_command", qos.COMMAND_QOS)
    count = [0]
    status: dict = {}

    def on_state(msg: JointState) -> None:
        count[0] += 1
        pub.publish(make_joint_state(msg.header.stamp, ACTIVE_JOINT_NAMES, effort=ZERO))

    def on_diag(msg: DiagnosticArray) -> None:
        values = status_values(msg, "jem_plant: plant")
        if values:
            status.update(values)

    node.create_subscription(JointState, "/jem/joint_states", on_state, qos.STATE_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos.DIAGNOSTICS_QOS)
    try:
        while count[0] == 0:
            executor.spin_once(timeout_sec=0.1)
        t0, n0 = time.perf_counter(), count[0]
        while time.perf_counter() - t0 < seconds:
            executor.spin_once(timeout_sec=0.1)
        rate = (count[0] - n0) / (time.perf_counter() - t0)
        executor.spin_once(timeout_sec=0.3)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=5)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return {"states_per_s": rate, **status}


def run(seconds: float = 5.0) -> dict:
    """Figures of lockstep and realtime."""
    domain = random.SystemRandom().randrange(1, 200)
    out = {}
    s = _session(domain, ["mode:=lockstep"], seconds)
    out["lockstep_steps_per_s"] = s["states_per_s"]
    s = _session(domain, ["mode:=realtime", "effort_timeout_ms:=1000.0"], seconds)
    out["realtime_states_per_s"] = s["states_per_s"]
    for key in ("steps", "late", "missing", "overruns", "safe_state_entries"):
        out[f"realtime_{key}"] = int(s.get(key, -1))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="answering time per mode [s]")
    ap.add_argument("--smoke", action="store_true", help="a short run that only checks the code")
    args = ap.parse_args(argv)
    seconds = SMOKE["seconds"] if args.smoke else args.seconds
    if not seconds > 0.0:
        print("bench_plant_node: --seconds must be > 0", file=sys.stderr)
        return 2
    print(f"plant node over ROS ({os.cpu_count()} CPUs; load {os.getloadavg()[0]:.1f}):")
    for key, value in run(seconds).items():
        print(
            f"  {key:32s} {value:10.1f}" if isinstance(value, float) else f"  {key:32s} {value:10d}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
