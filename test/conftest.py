"""Fixtures shared by the node tests (see helpers.py for what they wrap).

- ``ros_domain``: a random ROS_DOMAIN_ID for this test (also set in os.environ),
  discovery limited to this host, so parallel test runs do not cross-talk.
- ``run_node``: start a console script in that domain,
  ``run_node("jem_plant", "--ros-args", "--params-file", path)`` -> NodeProcess;
  every process still running at the end of the test is killed.
- ``ros_peer``: an in-process RosPeer node in the same domain.
- ``params_file``: write a params YAML, ``params_file("jem_plant", {...})`` -> Path.
"""

from __future__ import annotations

import os
import random
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from helpers import NodeProcess, RosPeer, ros_env, script, write_params

# Fast DDS maps a domain to UDP ports 7400 + 250 * id + ...; ids up to 232 fit.
_DOMAIN_IDS = range(1, 200)
_rng = random.SystemRandom()  # not affected by tests that seed `random`


@pytest.fixture(autouse=True)
def _process_state_restored() -> Iterator[None]:
    """Each test gets the process's SIGINT/SIGTERM handlers and environment back.

    A node's main called in this process leaves SIGINT ignored at its end (on purpose:
    its run is over), and a child started later would inherit that and never see
    Ctrl-C. A local Dask cluster writes variables into ``os.environ`` itself
    (``MALLOC_TRIM_THRESHOLD_``, ``OMP_NUM_THREADS``, ...), which every later child
    would inherit."""
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    environ = dict(os.environ)
    yield
    for sig, handler in saved.items():
        signal.signal(sig, handler)
    if dict(os.environ) != environ:
        os.environ.clear()
        os.environ.update(environ)


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    domain = _rng.choice(_DOMAIN_IDS)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return domain


@pytest.fixture
def run_node(ros_domain: int, tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    started: list[NodeProcess] = []

    def start(name: str, *args: str, env: dict[str, str] | None = None) -> NodeProcess:
        proc = NodeProcess([script(name), *args], ros_env(ros_domain, env), tmp_path / "logs")
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.kill()


@pytest.fixture
def ros_peer(ros_domain: int) -> Iterator[RosPeer]:
    peer = RosPeer(ros_domain)
    yield peer
    peer.close()


@pytest.fixture
def params_file(tmp_path: Path) -> Callable[..., Path]:
    count = iter(range(1000))

    def write(node_name: str, params: dict[str, Any], name: str | None = None) -> Path:
        return write_params(tmp_path / (name or f"params{next(count)}.yaml"), node_name, params)

    return write
