"""A scenario: one params file with a section for every node it runs.

The file is a standard ROS 2 params file (``<node_name>: ros__parameters: ...``)
with the sections ``jem_plant``, ``jem_controller`` and, optionally,
``jem_recorder``; the same file is handed to every node with
``--ros-args --params-file``, exactly as ``ros2 launch`` would. Its name is the
file name without ``.yaml`` (``sim2.yaml`` -> ``sim2``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from jem_msgs_py.topics import CONTROLLER_NODE, PLANT_NODE, RECORDER_NODE

REQUIRED_SECTIONS = (PLANT_NODE, CONTROLLER_NODE)


class ScenarioError(ValueError):
    """A scenario file that cannot run; the message is one line naming the problem."""


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)  # node -> ros__parameters

    @property
    def plant(self) -> dict[str, Any]:
        return self.sections.get(PLANT_NODE, {})

    @property
    def controller(self) -> dict[str, Any]:
        return self.sections.get(CONTROLLER_NODE, {})

    @property
    def recorder(self) -> dict[str, Any]:
        return self.sections.get(RECORDER_NODE, {})


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and check a scenario file (sections present, each a mapping)."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"scenario file not found: {p}")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ScenarioError(f"scenario {p}: not valid YAML{where}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario {p}: expected a mapping of node sections")
    sections: dict[str, dict[str, Any]] = {}
    for node, body in data.items():
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters", {}), dict):
            raise ScenarioError(f"scenario {p}: section {node!r} needs a ros__parameters mapping")
        sections[str(node)] = dict(body.get("ros__parameters") or {})
    for node in REQUIRED_SECTIONS:
        if node not in sections:
            raise ScenarioError(f"scenario {p}: missing section {node!r}")
    return Scenario(name=p.stem, path=p.resolve(), sections=sections)


def check_end_time(value: float | None) -> float | None:
    """Validate an ``--end-time`` override [s]."""
    if value is None:
        return None
    if not math.isfinite(value) or value <= 0.0:
        raise ScenarioError(f"--end-time must be a positive number of seconds, got {value}")
    return float(value)
