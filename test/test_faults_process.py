"""Process faults in the realtime graph (plant, controller, recorder), each SIGKILLed.

- controller killed mid-run: the plant brakes within its effort timeout and says
  so (diagnostics ``safe_state`` true, ERROR level, a log line); a restarted
  controller plans its path from the first state it sees (the braked pose: its
  first desired pose is its first measured pose), the plant releases the brakes
  and the run goes on;
- recorder killed: the bag up to that point is readable after ``jem_bag reindex``
  and holds the states of the run before the kill;
- plant killed: the controller stops commanding and reports stale state.

Realtime 1 kHz does not hold on a loaded host: only states and counters are
asserted, with generous timeouts, never rates.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from helpers import run_cli
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from jem_msgs_py import qos, topics
from jem_msgs_py import status as ctl_status
from jem_msgs_py.convert import pose_arrays, stamp_to_ns
from jem_msgs_py.diagnostics import ERROR, level_of, status_values

pytestmark = pytest.mark.ros

PLANT_STATUS = "jem_plant: plant"
IN_FLIGHT_NS = 100_000_000  # states a killed plant may have sent to one reader only
CONTROLLER = "jem_controller"


def _t(name: str) -> str:
    return f"{topics.DEFAULT_NAMESPACE}/{name}"


class Watcher:
    """The test's view of the graph: diagnostics, and on request the 1 kHz streams.

    A Python peer that takes every 1 kHz topic falls behind on a loaded host, so
    each test subscribes only what it asserts on.
    """

    def __init__(self, peer, *, streams: bool = False, outputs: bool = False) -> None:
        self.peer = peer
        self.diagnostics = peer.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        if streams:
            self.subscribe_streams()
        if outputs:
            self.subscribe_outputs()

    def subscribe_streams(self) -> None:
        self.states = self.peer.subscribe(JointState, _t(topics.JOINT_STATES), qos.STATE_QOS)
        self.efforts = self.peer.subscribe(JointState, _t(topics.EFFORT_COMMAND), qos.COMMAND_QOS)

    def subscribe_outputs(self) -> None:
        """The controller's outputs: a controller started with ``wait_for_subscribers``
        counting this peer holds its first state until this peer is matched on each
        of them (efforts included), so its first answer is seen here."""
        out = qos.CONTROLLER_OUTPUT_QOS
        self.efforts = self.peer.subscribe(JointState, _t(topics.EFFORT_COMMAND), qos.COMMAND_QOS)
        self.poses = self.peer.subscribe(PoseStamped, _t(topics.EE_POSE), out)
        self.desired = self.peer.subscribe(PoseStamped, _t(topics.EE_POSE_DESIRED), out)
        self.momentum = self.peer.subscribe(Vector3Stamped, _t(topics.MOMENTUM), out)
        self.status = self.peer.subscribe(Float64MultiArray, _t(topics.STATUS), out)

    def drain(self, *lists: list, quiet_s: float = 0.3, timeout: float = 15.0) -> None:
        """Spin until none of ``lists`` grew for ``quiet_s``: this peer runs behind the
        graph on a loaded host, and messages of a killed node may still be queued here."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            n = [len(x) for x in lists]
            self.peer.spin_for(quiet_s)
            if [len(x) for x in lists] == n:
                return
        raise AssertionError("messages kept arriving")

    def plant_status(self) -> dict[str, str] | None:
        for msg in reversed(self.diagnostics):
            values = status_values(msg, PLANT_STATUS)
            if values is not None:
                return values
        return None

    def wait_plant(self, predicate, timeout: float, detail=lambda: "") -> dict[str, str]:
        ok = self.peer.spin_until(
            lambda: (s := self.plant_status()) is not None and predicate(s), timeout
        )
        assert ok, (
            f"plant diagnostics never satisfied the condition; last: {self.plant_status()}"
            f"\n{detail()}"
        )
        return self.plant_status()

    def controller_messages(self, level: int) -> list[str]:
        return [
            s.message
            for arr in self.diagnostics
            for s in arr.status
            if s.name.startswith(CONTROLLER) and s.level == bytes([level])
        ]


def _plant(run_node, params_file):
    path = params_file(
        "jem_plant",
        {"mode": "realtime", "effort_timeout_ms": 200.0, "diagnostics_period_s": 0.2},
    )
    return run_node("jem_plant", "--ros-args", "--params-file", str(path))


def _controller(run_node, params_file, wait_for_subscribers: int = 0):
    # A slow path (2 cm in 20 s) and a soft tuning: on a loaded host the controller's
    # answers lag the realtime plant by tens of ms, and the shipped gains (D_mc 1000
    # N m s/rad on j6) are unstable with >= 20 ms of loop delay (the divergence
    # detector then ends the run, exit 3). These gains tolerate 300 ms of delay
    # (checked offline), so the test sees the fault handling, not the tuning.
    soft = {
        "K_p": [10.0] * 6,  # [1/s^2]
        "K_d": [5.0] * 6,  # [1/s]
        "G_M": [50.0] * 3,  # [1/s]
        "D_mc": [1.0] * 9,  # [N m s/rad]
    }
    path = params_file(
        CONTROLLER,
        {
            "state_timeout_ms": 300.0,
            "wait_for_subscribers": wait_for_subscribers,
            "path": {"length_m": 0.02, "duration_s": 20.0},
            "gains": soft,
        },
    )
    return run_node("jem_controller", "--ros-args", "--params-file", str(path))


def _recorder(run_node, bag: Path):
    return run_node("jem_recorder", "--ros-args", "-p", f"output:={bag}")


def test_killed_controller_brakes_the_plant_and_a_restart_resumes_the_run(
    run_node, params_file, ros_peer, tmp_path: Path
) -> None:
    watch = Watcher(ros_peer)
    bag = tmp_path / "bag"
    recorder = _recorder(run_node, bag)
    plant = _plant(run_node, params_file)
    ctl = _controller(run_node, params_file)
    assert recorder.wait_for_output("recording to", timeout=20), recorder.stderr()
    # Running: efforts applied, brakes released.
    status = watch.wait_plant(
        lambda s: s["safe_state"] == "false" and int(s["efforts_applied"]) > 100, timeout=30
    )
    assert "brakes released" in plant.stderr()
    entries = int(status["safe_state_entries"])  # > 0 only if the host stalled > 200 ms

    # SIGKILL the controller: the plant brakes within its timeout and says so.
    ctl.stop(signal.SIGKILL)
    status = watch.wait_plant(
        lambda s: s["safe_state"] == "true" and int(s["safe_state_entries"]) > entries,
        timeout=5,
    )
    diag = next(d for d in reversed(watch.diagnostics) if status_values(d, PLANT_STATUS))
    assert level_of(diag.status[0]) == ERROR
    assert plant.wait_for_output("safe state: no valid effort for 200 ms", timeout=5)
    assert plant.alive()
    applied_at_kill = int(status["efforts_applied"])

    # Restart: the new controller plans from the first state it sees (the braked pose).
    # Its outputs are subscribed only now, so all this peer gets on them is the new
    # controller's; it waits for two subscribers on each (the recorder and this peer).
    watch.subscribe_outputs()
    ctl2 = _controller(run_node, params_file, wait_for_subscribers=2)
    # Generous: a new process loads the model and is discovered by three readers
    # while the host is saturated.
    status = watch.wait_plant(
        lambda s: s["safe_state"] == "false" and int(s["efforts_applied"]) > applied_at_kill + 100,
        timeout=90,
        detail=ctl2.stderr,
    )
    assert ctl2.alive() and plant.alive(), ctl2.stderr()
    assert "fresh efforts: brakes released" in plant.stderr().split("safe state:")[-1]
    assert ros_peer.spin_until(lambda: watch.status and watch.desired and watch.poses, 10)
    assert watch.status[0].data[ctl_status.SIM_TIME] == 0.0  # the new run's time starts again
    first_desired, measured = watch.desired[0], watch.poses[0]  # the new controller's first answer
    assert stamp_to_ns(first_desired.header.stamp) == stamp_to_ns(measured.header.stamp)
    p_des, q_des = pose_arrays(first_desired)
    p_meas, q_meas = pose_arrays(measured)
    np.testing.assert_allclose(p_des, p_meas, rtol=0, atol=1e-9)  # [m] path starts here
    assert abs(abs(float(np.dot(q_des, q_meas))) - 1.0) < 1e-9
    assert "Traceback" not in ctl2.stderr() + plant.stderr()

    # SIGKILL the recorder: the bag so far is readable after reindex.
    recorder.stop(signal.SIGKILL)
    mcap_files = sorted(bag.glob("*.mcap"))
    assert mcap_files, list(bag.iterdir())
    info = run_cli("jem_bag", "info", str(bag), timeout=60)
    assert info.returncode == 1 and "reindex" in info.stderr, info.stderr
    assert len(info.stderr.strip().splitlines()) == 1 and "Traceback" not in info.stderr
    fixed = run_cli("jem_bag", "reindex", str(bag), timeout=120)
    assert fixed.returncode == 0, fixed.stderr
    info = run_cli("jem_bag", "info", str(bag), timeout=60)
    assert info.returncode == 0, info.stderr
    assert _t(topics.JOINT_STATES) in info.stdout and _t(topics.EFFORT_COMMAND) in info.stdout
    # The run goes on without the recorder.
    assert plant.alive() and ctl2.alive()
    for proc in (ctl2, plant):
        rc, _ = proc.stop(signal.SIGINT, timeout=5)
        assert rc == 0, proc.stderr()


def test_killed_plant_stops_the_controller_commanding(run_node, params_file, ros_peer) -> None:
    watch = Watcher(ros_peer, streams=True)
    plant = _plant(run_node, params_file)
    ctl = _controller(run_node, params_file)
    watch.wait_plant(
        lambda s: s["safe_state"] == "false" and int(s["efforts_applied"]) > 100, timeout=30
    )
    # The controller's /diagnostics writer matched with this peer (its health, once a
    # second): else its one stale-state WARN could go out before the match and be lost.
    assert ros_peer.spin_until(lambda: bool(watch.controller_messages(0)), 20), ctl.stderr()
    # This peer's own subscriptions matched and took a state and an effort: on a loaded
    # host they can match after the plant's diagnostics, and the bounds below need both.
    assert ros_peer.spin_until(lambda: bool(watch.states and watch.efforts), 20), ctl.stderr()
    plant.stop(signal.SIGKILL)
    assert ros_peer.spin_until(
        lambda: any("commanding stopped" in m for m in watch.controller_messages(1)), 10
    ), ctl.stderr()
    assert "commanding stopped" in ctl.stderr()
    # Drain what is still queued in this peer: then nothing more arrives.
    watch.drain(watch.states, watch.efforts)
    n_states, n_efforts = len(watch.states), len(watch.efforts)
    ros_peer.spin_for(0.5)
    assert (len(watch.states), len(watch.efforts)) == (n_states, n_efforts)
    # No effort answers a state the plant did not publish. The states a SIGKILLed
    # writer had sent to the controller but not yet to this peer never reach it, so
    # the bound is the last state seen here plus that in-flight window.
    last_state = stamp_to_ns(watch.states[-1].header.stamp)
    last_effort = max(stamp_to_ns(m.header.stamp) for m in watch.efforts)
    assert last_effort <= last_state + IN_FLIGHT_NS, (last_effort - last_state) * 1e-9
    assert ctl.alive(), ctl.stderr()  # it waits for a plant, it does not crash
    rc, _ = ctl.stop(signal.SIGINT, timeout=5)
    assert rc == 0, ctl.stderr()
