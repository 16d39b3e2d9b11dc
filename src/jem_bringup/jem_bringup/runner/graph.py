"""The scenario as a ROS 2 graph: plant, controller and recorder as separate processes.

What ``ros2 launch jem_bringup jem_sim.launch.py`` does on a full install,
done here with plain processes so it runs from the virtual environment too:
every node gets the scenario file with ``--ros-args --params-file``, plus a few
``-p`` overrides that belong to the run rather than to the scenario (lockstep,
the bag folder, an ``--end-time``).

Run order and the end of a run:

1. start the recorder, then the controller, then the plant; the plant waits in
   lockstep until the controller and the recorder subscribe, so nothing is lost;
2. the plant exits 0 at ``end_time`` -> completed; the controller exits
   :data:`~jem_controller.controller_node.EXIT_DIVERGED` at a detected divergence
   -> diverged; any other exit of a node -> failed;
3. stop what still runs in the order plant, controller, recorder (each with
   SIGINT, SIGTERM, SIGKILL after timeouts, to its whole process group); before
   the controller a short drain (``drain_s``), because reliable samples that the
   recorder has not acknowledged yet die with their publisher. The recorder,
   stopped last, writes its queue and closes the bag.

Ctrl-C (or SIGTERM) of ``jem_sim`` stops the nodes the same way.

With ``plant="hil"`` the target and the bridge (:mod:`.hil`) take the plant's
place: started recorder, controller, bridge, target; the bridge's exit 0 at
``end_time`` completes the run (the stepped target ends on its own at the same
time, with exit 0); stopped bridge, target, controller, recorder.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from jem_bringup.runner import hil
from jem_bringup.runner.procs import ManagedProcess, console_command, wait_any
from jem_bringup.runner.scenario import Scenario
from jem_msgs_py.topics import CONTROLLER_NODE, PLANT_NODE, RECORDER_NODE

# The controller's exit code at a detected divergence (kept in sync with the node).
EXIT_DIVERGED = 3

# Parameters the runner sets on the command line (they belong to the run). The two
# counts are minimums: a scenario may ask the plant to wait for more readers (a
# jem_view started beforehand, so that a short run is seen from its first state).
PLANT_OVERRIDES = {
    "mode": "lockstep",
    "lockstep_min_subscribers": 2,  # the controller and the recorder
    "lockstep_min_clock_subscribers": 1,  # the recorder
}
PLANT_MINIMUMS = ("lockstep_min_subscribers", "lockstep_min_clock_subscribers")
# The recorder must match the controller's outputs before the first state is answered.
CONTROLLER_OVERRIDES = {"wait_for_subscribers": 1}
PLANT_END_TIME = "end_time"
RECORDER_OUTPUT = "output"  # the bag folder; the file inside is <folder name>_0.mcap

NODE_MODULES = {
    PLANT_NODE: "jem_dynamics_sim.plant_node",
    CONTROLLER_NODE: "jem_controller.controller_node",
    RECORDER_NODE: "jem_msgs_py.recorder_node",
    hil.TARGET_NODE: hil.TARGET_MODULE,
    hil.BRIDGE_NODE: hil.BRIDGE_MODULE,
}
START_ORDER = (RECORDER_NODE, CONTROLLER_NODE, PLANT_NODE)
STOP_ORDER = (PLANT_NODE, CONTROLLER_NODE, RECORDER_NODE)
HIL_START_ORDER = (RECORDER_NODE, CONTROLLER_NODE, hil.BRIDGE_NODE, hil.TARGET_NODE)
HIL_STOP_ORDER = (hil.BRIDGE_NODE, hil.TARGET_NODE, CONTROLLER_NODE, RECORDER_NODE)


class RunInterruptedError(Exception):
    """Ctrl-C or SIGTERM reached the runner."""


@dataclass
class GraphResult:
    outcome: str  # "completed" | "diverged" | "failed" | "interrupted"
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    message: str = ""  # for "failed": which node, its code and the tail of its log
    wall_s: float = 0.0  # from the start of the plant to the end of the run [s]
    # node -> one line: a node that failed when it was stopped (after the outcome was
    # decided), with its exit code, the signal that stopped it and its last log line.
    stop_failures: dict[str, str] = field(default_factory=dict)


def exit_text(code: int) -> str:
    """``code 1`` or ``killed by SIGKILL`` for a Popen return code."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"code {code}"


def stop_failure(node: str, code: int | None, stopped_by: object, log: Path) -> str | None:
    """The summary line of a node that did not end cleanly when stopped (None if it did)."""
    if code in (0, None) or (node == CONTROLLER_NODE and code == EXIT_DIVERGED):
        return None
    how = f" after {stopped_by.name}" if isinstance(stopped_by, signal.Signals) else ""
    last = tail(log, lines=1)
    return f"{node} exited with {exit_text(code)}{how}" + (f": {last}" if last else "")


def _param_arg(name: str, value: object) -> str:
    text = ("true" if value else "false") if isinstance(value, bool) else str(value)
    return f"{name}:={text}"


def node_argv(
    node: str,
    scenario: Scenario,
    bag_dir: Path,
    end_time: float | None,
    params_files: dict[str, Path] | None = None,
) -> list[str]:
    """Command line of one node: its console script, the scenario file (or the node's
    generated params file, ``params_files``), the run's overrides."""
    argv = console_command(node, NODE_MODULES[node])
    path = (params_files or {}).get(node, scenario.path)
    argv += ["--ros-args", "--params-file", str(path)]
    overrides: dict[str, object] = {}
    if node == hil.BRIDGE_NODE:
        overrides.update(hil.BRIDGE_OVERRIDES)
    if node in (hil.TARGET_NODE, hil.BRIDGE_NODE) and end_time is not None:
        overrides[PLANT_END_TIME] = end_time
    if node == PLANT_NODE:
        overrides.update(PLANT_OVERRIDES)
        for name in PLANT_MINIMUMS:
            asked = scenario.plant.get(name)
            if isinstance(asked, int) and not isinstance(asked, bool):
                overrides[name] = max(int(overrides[name]), asked)  # type: ignore[call-overload]
        if end_time is not None:
            overrides[PLANT_END_TIME] = end_time
    elif node == CONTROLLER_NODE:
        overrides.update(CONTROLLER_OVERRIDES)
    elif node == RECORDER_NODE:
        overrides[RECORDER_OUTPUT] = str(bag_dir)
        overrides["overwrite"] = True
    for name, value in overrides.items():
        argv += ["-p", _param_arg(name, value)]
    return argv


def tail(path: Path, lines: int = 5) -> str:
    try:
        text = path.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return "\n".join(text[-lines:])


class ClockProgress:
    """Follows ``/clock`` with a best-effort, depth-1 subscription (costs the plant nothing).

    Best effort matches the plant's reliable publisher and never slows it down;
    a missed sample only delays the next progress figure.
    """

    def __init__(self) -> None:
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        from jem_msgs_py.convert import stamp_to_ns
        from jem_msgs_py.topics import CLOCK

        self._rclpy = rclpy
        self._context = rclpy.Context()
        # No rclpy signal handlers: Ctrl-C belongs to the runner (StopRequest).
        rclpy.init(args=[], context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node("jem_sim_progress", context=self._context)
        self.sim_time_s: float | None = None

        def on_clock(msg: Clock) -> None:
            self.sim_time_s = stamp_to_ns(msg.clock) * 1e-9

        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._node.create_subscription(Clock, CLOCK, on_clock, qos)
        self._executor = rclpy.executors.SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)

    def spin(self, timeout_s: float) -> None:
        self._executor.spin_once(timeout_sec=timeout_s)

    def close(self) -> None:
        self._executor.shutdown()
        self._node.destroy_node()
        self._rclpy.shutdown(context=self._context)


def recorder_alive(procs: dict[str, ManagedProcess]) -> bool:
    rec = procs.get(RECORDER_NODE)
    return rec is not None and rec.poll() is None


class StopRequest:
    """Ctrl-C and SIGTERM as a flag that the run loop polls.

    Raising from the signal handler instead lands the exception wherever Python
    happens to be, including inside rclpy's C++ message conversion, which turns it
    into an unrelated ``RuntimeError`` and ends the runner with a traceback.
    """

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: object) -> None:
        self.requested = True


def run_graph(
    scenario: Scenario,
    bag_dir: Path,
    *,
    end_time_s: float,
    end_time_override: float | None = None,
    progress: Callable[[float, float], None] | None = None,
    drain_s: float = 1.0,
    stop_timeouts_s: tuple[float, float] = (5.0, 2.0),
    plant: str = "sim",
) -> GraphResult:
    """Run ``scenario`` as three node processes (four with ``plant="hil"``: target and
    bridge for the plant); node logs go to ``bag_dir/logs/``.

    ``progress(sim_time_s, end_time_s)`` is called a few times a second while the
    plant runs (``None``: no progress, and the runner itself stays off the graph).
    """
    log_dir = bag_dir / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    is_hil = plant == "hil"
    params_files = hil.write_hil_params(scenario, log_dir) if is_hil else None
    primary = hil.BRIDGE_NODE if is_hil else PLANT_NODE  # its exit 0 completes the run
    env = dict(os.environ)
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    env["PYTHONUNBUFFERED"] = "1"  # a node's last words reach its log
    procs: dict[str, ManagedProcess] = {}
    logs: dict[str, object] = {}
    clock: ClockProgress | None = None
    stop = StopRequest()
    old_int = signal.signal(signal.SIGINT, stop)
    old_term = signal.signal(signal.SIGTERM, stop)
    result = GraphResult(outcome="failed")
    t0 = time.monotonic()
    try:
        if progress is not None:
            clock = ClockProgress()
        for node in HIL_START_ORDER if is_hil else START_ORDER:
            log = open(log_dir / f"{node}.log", "wb")  # noqa: SIM115 (closed in finally)
            logs[node] = log
            proc = ManagedProcess(
                node,
                node_argv(node, scenario, bag_dir, end_time_override, params_files),
                env=env,
                stdout=log.fileno(),
                stderr=subprocess.STDOUT,
            )
            proc.start()
            procs[node] = proc
            if stop.requested:
                raise RunInterruptedError()
        t0 = time.monotonic()
        last_report = 0.0
        while True:
            if stop.requested:
                raise RunInterruptedError()
            if clock is not None:
                clock.spin(0.05)
                now = time.monotonic()
                if clock.sim_time_s is not None and now - last_report > 0.25:
                    progress(clock.sim_time_s, end_time_s)
                    last_report = now
            else:
                wait_any(list(procs.values()), 0.1)
            exited = {n: p.poll() for n, p in procs.items() if p.poll() is not None}
            if is_hil and exited.get(hil.TARGET_NODE) == 0:
                del exited[hil.TARGET_NODE]  # a stepped target ends after its last answer
            if not exited:
                continue
            if exited.get(primary) == 0 and len(exited) == 1:
                result.outcome = "completed"
            elif exited.get(CONTROLLER_NODE) == EXIT_DIVERGED:
                result.outcome = "diverged"
            else:
                node, code = next(iter(exited.items()))
                result.outcome = "failed"
                result.message = f"{node} exited with {exit_text(code)}"
                detail = tail(log_dir / f"{node}.log")
                if detail:
                    result.message += ":\n" + detail
            break
        result.wall_s = time.monotonic() - t0
    except (KeyboardInterrupt, RunInterruptedError):
        result.outcome = "interrupted"
        result.wall_s = time.monotonic() - t0
    finally:
        # Ignore a second Ctrl-C while stopping: the nodes must still be stopped.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            if clock is not None:
                clock.close()
            for node in HIL_STOP_ORDER if is_hil else STOP_ORDER:
                proc = procs.get(node)
                if proc is None:
                    continue
                if node == CONTROLLER_NODE and recorder_alive(procs):
                    # Reliable samples not yet acknowledged die with their publisher:
                    # give the recorder time to take what the nodes sent last.
                    time.sleep(drain_s)
                proc.stop(stop_timeouts_s)
                result.exit_codes[node] = proc.returncode
                note = stop_failure(node, proc.returncode, proc.stopped_by, log_dir / f"{node}.log")
                if note is not None and result.outcome in ("completed", "diverged"):
                    result.stop_failures[node] = note
        finally:
            for log in logs.values():
                log.close()  # type: ignore[attr-defined]
            signal.signal(signal.SIGINT, old_int)
            signal.signal(signal.SIGTERM, old_term)
    return result
