"""Sim 2 through jem_hil_target and jem_hil_bridge, the controller unchanged (--plant hil).

The runner's target is stepped, so the trajectory is the offline plant's bit
for bit; the stated tolerance is 1e-9 relative on the summary figures (EE
error, deflections) and 1e-12 rad on every recorded joint angle. The second
test puts a loss/delay proxy on the link (5 % of the datagrams each way
dropped, 2 ms added each way): the run must still complete with the same
result, and the losses and the delay must show in the bridge's diagnostics.
"""

from __future__ import annotations

import contextlib
import heapq
import json
import random
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from jem_bringup.runner.hil import free_udp_port
from jem_msgs_py.bag import BagReader

REPO = Path(__file__).resolve().parents[1]
SIM2 = REPO / "params" / "scenarios" / "sim2.yaml"
END_TIME_S = "0.5"
pytestmark = pytest.mark.timeout(120)


def _jem_sim(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(Path(sys.executable).parent / "jem_sim"), "run", *args, "--quiet"],
        capture_output=True,
        text=True,
        timeout=110,
    )


def _joint_positions(bag: Path) -> dict[int, np.ndarray]:
    out: dict[int, np.ndarray] = {}
    with BagReader(bag) as reader:
        for m in reader.decoded(["/jem/joint_states"]):
            s = m.message.header.stamp
            out[s.sec * 10**9 + s.nanosec] = np.array(m.message.position)
    return out


def _bridge_diagnostics(bag: Path) -> dict[str, str]:
    last: dict[str, str] = {}
    with BagReader(bag) as reader:
        for m in reader.decoded(["/diagnostics"]):
            for status in m.message.status:
                if status.name.endswith(": hil link"):
                    last = {kv.key: kv.value for kv in status.values}
    return last


@pytest.fixture(scope="module")
def offline(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("offline") / "sim2_offline"
    r = _jem_sim(str(SIM2), "--out", str(out), "--offline", "--end-time", END_TIME_S)
    assert r.returncode == 0, r.stderr
    return out, json.loads((out / "summary.json").read_text())


def _compare(bag: Path, summary: dict, offline: tuple[Path, dict]) -> None:
    ref_bag, ref = offline
    assert summary["completed"] and summary["diverged_at"] is None
    assert summary["steps"] == ref["steps"] == 501
    for key in ("max_ee_pos_error_m", "max_ee_ori_error_rad", "path_progress"):
        assert summary[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-15), key
    np.testing.assert_allclose(summary["max_deflection_rad"], ref["max_deflection_rad"], rtol=1e-9)
    got, want = _joint_positions(bag), _joint_positions(ref_bag)
    assert sorted(got) == sorted(want)
    worst = max(float(np.max(np.abs(got[k] - want[k]))) for k in want)
    assert worst <= 1e-12


def test_sim2_through_target_and_bridge_matches_the_plant(
    ros_domain: int, tmp_path: Path, offline: tuple[Path, dict]
) -> None:
    out = tmp_path / "sim2_hil"
    r = _jem_sim(str(SIM2), "--out", str(out), "--plant", "hil", "--end-time", END_TIME_S)
    assert r.returncode == 0, r.stderr + (out / "logs" / "jem_hil_bridge.log").read_text()
    summary = json.loads((out / "summary.json").read_text())
    _compare(out, summary, offline)
    diag = _bridge_diagnostics(out)
    assert diag["link"] == "up" and diag["target_mode"] == "stepped"
    assert int(diag["commands_sent"]) >= 501
    assert all(int(v) == 0 for k, v in diag.items() if k.startswith(("dropped_", "rejected_")))


class LossyProxy:
    """A UDP proxy between target and bridge: drops a fraction, delays the rest.

    ``bridge_side`` is the address the target sends its states to (and the
    bridge's target address, as the bridge sees the proxy); ``target_side``
    the address the bridge's commands reach the target from.
    """

    def __init__(
        self, target: tuple[str, int], bridge: tuple[str, int], loss: float, delay_s: float
    ):
        self.target, self.bridge = target, bridge
        self.loss, self.delay_s = loss, delay_s
        self.rng = random.Random(7)
        # States arrive on state_sock and leave through command_sock; commands the other way.
        self.state_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.command_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.state_sock.bind(("127.0.0.1", 0))
        self.command_sock.bind(("127.0.0.1", 0))
        self.dropped = {"state": 0, "command": 0}
        self.passed = {"state": 0, "command": 0}
        self._queue: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._n = 0
        self._cv = threading.Condition()
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._pump, args=(self.state_sock, "state"), daemon=True),
            threading.Thread(target=self._pump, args=(self.command_sock, "command"), daemon=True),
            threading.Thread(target=self._sender, daemon=True),
        ]
        for t in self._threads:
            t.start()

    @property
    def state_port(self) -> int:  # where the target sends its states
        return self.state_sock.getsockname()[1]

    @property
    def command_port(self) -> int:  # where the bridge sends its commands
        return self.command_sock.getsockname()[1]

    def _pump(self, sock: socket.socket, kind: str) -> None:
        out_sock, dest = (
            (self.command_sock, self.bridge) if kind == "state" else (self.state_sock, self.target)
        )
        sock.settimeout(0.1)
        while not self._stop.is_set():
            try:
                data, _ = sock.recvfrom(2048)
            except OSError:
                continue
            if self.rng.random() < self.loss:
                self.dropped[kind] += 1
                continue
            self.passed[kind] += 1
            with self._cv:
                self._n += 1
                heapq.heappush(
                    self._queue, (time.monotonic() + self.delay_s, self._n, out_sock, data, dest)
                )
                self._cv.notify()

    def _sender(self) -> None:
        while not self._stop.is_set():
            with self._cv:
                while not self._queue and not self._stop.is_set():
                    self._cv.wait(0.1)
                if not self._queue:
                    continue
                due = self._queue[0][0] - time.monotonic()
                if due > 0:
                    self._cv.wait(due)
                    continue
                _, _, sock, data, dest = heapq.heappop(self._queue)
            with contextlib.suppress(OSError):
                sock.sendto(data, dest)

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1.0)
        self.state_sock.close()
        self.command_sock.close()


def test_sim2_survives_loss_and_delay(
    ros_domain: int, tmp_path: Path, offline: tuple[Path, dict]
) -> None:
    target_port, bridge_port = free_udp_port(), free_udp_port()
    # The target sends states to the proxy's state socket, which forwards them to the
    # bridge from its command socket: so the bridge's "target" is the command socket,
    # and the target's "bridge" is the state socket.
    proxy = LossyProxy(("127.0.0.1", target_port), ("127.0.0.1", bridge_port), 0.05, 0.002)
    try:
        scenario = yaml.safe_load(SIM2.read_text())
        scenario["jem_hil_target"] = {
            "ros__parameters": {"port": target_port, "bridge_port": proxy.state_port}
        }
        scenario["jem_hil_bridge"] = {
            "ros__parameters": {"port": bridge_port, "target_port": proxy.command_port}
        }
        path = tmp_path / "sim2_lossy.yaml"
        path.write_text(yaml.safe_dump(scenario))
        out = tmp_path / "sim2_lossy"
        r = _jem_sim(str(path), "--out", str(out), "--plant", "hil", "--end-time", END_TIME_S)
    finally:
        proxy.close()
    assert r.returncode == 0, r.stderr
    assert proxy.dropped["state"] > 0 and proxy.dropped["command"] > 0
    _compare(out, json.loads((out / "summary.json").read_text()), offline)
    diag = _bridge_diagnostics(out)
    # Every lost state is seen as a gap, every lost command by the target.
    assert int(diag["states_lost"]) > 0
    assert int(diag["target_commands_lost"]) > 0
    assert int(diag["states_resent"]) > 0
    # Added delay: the target's round trip cannot be shorter than 2 x 2 ms.
    assert float(diag["latency_target_mean_ms"]) >= 4.0
    assert float(diag["latency_target_max_ms"]) >= 4.0
