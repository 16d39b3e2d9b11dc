"""Every node starts from its shipped params file and stops cleanly on SIGINT within 1 s.

jem_plant's own start-up case is in test_params.py and the HIL nodes' in test_hil_*.py;
these are the controller, the bag nodes, and the nodes that log after the signal. A
clean stop includes the node's last log lines: nothing like rcl's "Failed to publish
log message to rosout: publisher's context is invalid" (what a node printed when
rclpy's handler shut its context down before the node's summary was logged).
"""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from bag_fixtures import write_run_bag
from helpers import PARAMS_DIR

from jem_bringup.runner.hil import free_udp_port

pytestmark = pytest.mark.ros


def _stops_on_sigint(node) -> None:
    rc, _ = node.stop(signal.SIGINT, timeout=1.0)  # raises if not gone within 1 s
    assert rc == 0, node.stderr()
    assert "Traceback" not in node.stderr()
    assert "Failed to publish log message" not in node.stderr(), node.stderr()


def test_controller_starts_from_its_params_and_stops_on_sigint(run_node) -> None:
    node = run_node(
        "jem_controller", "--ros-args", "--params-file", str(PARAMS_DIR / "controller.yaml")
    )
    assert node.wait_for_output("waiting for /jem/joint_states", timeout=20), node.stderr()
    _stops_on_sigint(node)


def test_recorder_starts_from_its_params_and_stops_on_sigint(run_node, tmp_path: Path) -> None:
    out = tmp_path / "rec"
    node = run_node(
        "jem_recorder",
        "--ros-args",
        "--params-file",
        str(PARAMS_DIR / "recorder.yaml"),
        "-p",
        f"output:={out}",
    )
    assert node.wait_for_output("recording to", timeout=20), node.stderr()
    _stops_on_sigint(node)
    assert (out / "metadata.yaml").is_file()  # the bag was finished, not left half written


def test_replay_starts_from_its_params_and_stops_on_sigint(run_node, tmp_path: Path) -> None:
    bag = write_run_bag(tmp_path, "run", steps=400)
    node = run_node(
        "jem_replay",
        str(bag),
        "--ros-args",
        "--params-file",
        str(PARAMS_DIR / "replay.yaml"),
        "-p",
        "loop:=true",
    )
    assert node.wait_for_output("replaying", timeout=20), node.stderr()
    _stops_on_sigint(node)


def test_hil_target_logs_its_summary_after_sigint(run_node) -> None:
    port = free_udp_port()  # clear of the test domain's DDS ports
    node = run_node("jem_hil_target", "--ros-args", "-p", f"port:={port}")
    assert node.wait_for_output("realtime target", timeout=20), node.stderr()
    _stops_on_sigint(node)
    assert "states sent" in node.stderr()  # the summary, logged after the signal


def test_realtime_plant_stops_on_sigint(run_node) -> None:
    node = run_node("jem_plant", "--ros-args", "-p", "mode:=realtime")
    assert node.wait_for_output("mode realtime", timeout=20), node.stderr()
    _stops_on_sigint(node)
