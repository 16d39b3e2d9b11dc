"""Test helpers shared by every node test: run console scripts, talk to nodes.

Use them through the fixtures of ``conftest.py`` (``ros_domain``, ``run_node``,
``ros_peer``), which give each test its own ROS domain so parallel test runs
do not cross-talk, and stop every started process at the end of the test.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

REPO_ROOT = Path(__file__).resolve().parents[1]
PARAMS_DIR = REPO_ROOT / "params"

CONSOLE_SCRIPTS = (
    "jem_plant",
    "jem_controller",
    "jem_recorder",
    "jem_replay",
    "jem_bag",
    "jem_plot",
    "jem_view",
    "jem_sim",
    "jem_hil_bridge",
    "jem_hil_target",
    "jem_sweep",
    "jem_identify",
)


def script(name: str) -> str:
    """Path of console script ``name``: beside the running Python (the venv), else on PATH."""
    candidate = Path(sys.executable).parent / name
    if candidate.exists():
        return str(candidate)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f"console script {name!r} is not installed")
    return found


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of a child process in ROS domain ``domain_id``, discovery on this host only."""
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONUNBUFFERED="1",
        RCUTILS_COLORIZED_OUTPUT="0",
    )
    if extra:
        env.update(extra)
    return env


def run_cli(
    name: str,
    *args: str,
    env: Mapping[str, str] | None = None,
    timeout: float = 60.0,
    cwd: str | os.PathLike | None = None,
) -> subprocess.CompletedProcess[str]:
    """Run console script ``name`` to completion; stdout and stderr captured as text."""
    return subprocess.run(
        [script(name), *args],
        env=dict(env) if env is not None else None,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def write_params(path: Path, node_name: str, params: Mapping[str, Any]) -> Path:
    """Write ``<node_name>: ros__parameters: params`` to ``path``; return it."""
    path.write_text(yaml.safe_dump({node_name: {"ros__parameters": dict(params)}}))
    return path


def load_params(path: Path, node_name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` in a params YAML file."""
    doc = yaml.safe_load(Path(path).read_text())
    return dict(doc[node_name]["ros__parameters"])


class NodeProcess:
    """A console script running as a child process (its own process group).

    stdout and stderr go to files (a pipe could fill up and block the node).
    """

    def __init__(self, argv: Sequence[str], env: Mapping[str, str], log_dir: Path) -> None:
        self.argv = list(argv)
        log_dir.mkdir(parents=True, exist_ok=True)
        stem = Path(self.argv[0]).name
        n = len(list(log_dir.glob(f"{stem}*.stdout")))
        self._out_path = log_dir / f"{stem}{n}.stdout"
        self._err_path = log_dir / f"{stem}{n}.stderr"
        self._out = open(self._out_path, "w")  # noqa: SIM115 (closed in wait/stop)
        self._err = open(self._err_path, "w")  # noqa: SIM115
        self.proc = subprocess.Popen(
            self.argv,
            env=dict(env),
            stdout=self._out,
            stderr=self._err,
            start_new_session=True,
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stdout(self) -> str:
        if not self._out.closed:  # readable after wait()/stop() too
            self._out.flush()
        return self._out_path.read_text()

    def stderr(self) -> str:
        if not self._err.closed:
            self._err.flush()
        return self._err_path.read_text()

    def wait_for_output(self, text: str, timeout: float = 10.0, stream: str = "stderr") -> bool:
        """Wait until ``text`` shows in the node's stderr (ROS logs) or stdout."""
        read = self.stderr if stream == "stderr" else self.stdout
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in read():
                return True
            if not self.alive():
                return text in read()
            time.sleep(0.05)
        return False

    def wait(self, timeout: float = 30.0) -> int:
        """Wait for the process to end by itself; return its exit code."""
        rc = self.proc.wait(timeout=timeout)
        self._close()
        return rc

    def stop(self, sig: int = signal.SIGINT, timeout: float = 5.0) -> tuple[int, float]:
        """Send ``sig`` and wait; return (exit code, seconds from signal to exit)."""
        t0 = time.monotonic()
        if self.alive():
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise
        elapsed = time.monotonic() - t0
        self._close()
        return rc, elapsed

    def kill(self) -> None:
        """SIGKILL the process group (the test failed or forgot to stop it)."""
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=5)
        self._close()

    def _close(self) -> None:
        for fh in (self._out, self._err):
            if not fh.closed:
                fh.close()


class RosPeer:
    """An in-process ROS node in its own context: the fake peer a node test talks to.

    ``subscribe`` collects messages into a list; ``spin_until`` spins the
    executor until a predicate holds (or a timeout, returning False).
    """

    def __init__(self, domain_id: int, name: str = "test_peer") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def subscribe(self, msg_type: Any, topic: str, qos: Any, keep: list | None = None) -> list:
        """Subscribe ``topic``; return the list the received messages are appended to."""
        received: list = [] if keep is None else keep
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def publisher(self, msg_type: Any, topic: str, qos: Any) -> Any:
        return self.node.create_publisher(msg_type, topic, qos)

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def start_bridge_to_socket(
    run_node: Callable[..., NodeProcess], params_file: Callable[..., Path], **params: Any
) -> tuple[NodeProcess, Any, int]:
    """``jem_hil_bridge`` on a free UDP port whose target is a socket of the test.

    Fast diagnostics (0.1 s) and one state subscriber required; ``params`` add to or
    override the bridge parameters. Returns the bridge, the target socket (bound on
    loopback, for the test to read commands from and send states with) and the
    bridge's port.
    """
    import socket

    from jem_bringup.runner.hil import free_udp_port

    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    port = free_udp_port()
    path = params_file(
        "jem_hil_bridge",
        {
            "port": port,
            "target_port": target.getsockname()[1],
            "diagnostics_period_s": 0.1,
            "min_subscribers": 1,
            **params,
        },
    )
    bridge = run_node("jem_hil_bridge", "--ros-args", "--params-file", str(path))
    return bridge, target, port


def stream_records(mcap: Path) -> list[tuple[str, int]]:
    """(topic, log time) of every message record in file order (no index used)."""
    channels: dict[int, str] = {}
    out = []
    with open(mcap, "rb") as fh:
        for record in StreamReader(fh, skip_magic=False).records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                out.append((channels[record.channel_id], record.log_time))
    return out


def assert_log_time_order(mcap: Path) -> list[tuple[str, int]]:
    """The records in file order have non-decreasing log times (``mcap doctor
    --strict-message-order``); returns them."""
    records = stream_records(mcap)
    times = np.array([t for _, t in records], dtype=np.int64)
    back = np.flatnonzero(np.diff(times) < 0)
    assert back.size == 0, [records[i : i + 2] for i in back[:5]]
    return records


def frame_position(to: str, *tf_messages: Any) -> Any:
    """Position of frame ``to`` in jem_base, composed along the (parent, translation,
    rotation) chain of the decoded TFMessages ``tf_messages`` (e.g. a /tf and the
    /tf_static)."""
    import numpy as np

    from jem_msgs_py import topics

    frames = {}
    for msg in tf_messages:
        for t in msg.transforms:
            tr, r = t.transform.translation, t.transform.rotation
            frames[t.child_frame_id] = (t.header.frame_id, np.array([tr.x, tr.y, tr.z]), r)
    pos, frame = np.zeros(3), to
    while frame != topics.BASE_FRAME:
        parent, p, r = frames[frame]
        x, y, z, w = r.x, r.y, r.z, r.w
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        pos, frame = rot @ pos + p, parent
    return pos
