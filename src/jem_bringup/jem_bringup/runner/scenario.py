"""A scenario: one params file with a section for every node it runs.

The file is a standard ROS 2 params file (``<node_name>: ros__parameters: ...``)
with the sections ``jem_plant``, ``jem_controller`` and, optionally,
``jem_recorder``; the same file is handed to every node with
``--ros-args --params-file``, exactly as ``ros2 launch`` would. Its name is the
file name without ``.yaml`` (``sim2.yaml`` -> ``sim2``).
"""

from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from jem_msgs_py.cli_errors import UserError, read_text
from jem_msgs_py.topics import (
    CONTROLLER_NODE,
    HIL_BRIDGE_NODE,
    HIL_TARGET_NODE,
    PLANT_NODE,
    RECORDER_NODE,
)

REQUIRED_SECTIONS = (PLANT_NODE, CONTROLLER_NODE)
# Every section a scenario may have; another name is a typo that would be ignored silently.
KNOWN_SECTIONS = (*REQUIRED_SECTIONS, RECORDER_NODE, HIL_BRIDGE_NODE, HIL_TARGET_NODE)


class ScenarioError(UserError, ValueError):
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
        text = read_text(p, "scenario file")
    except UserError as exc:
        raise ScenarioError(str(exc)) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ScenarioError(f"scenario {p}: not valid YAML{where}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario {p}: expected a mapping of node sections")
    sections: dict[str, dict[str, Any]] = {}
    for node, body in data.items():
        if node not in KNOWN_SECTIONS:
            close = difflib.get_close_matches(str(node), KNOWN_SECTIONS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ScenarioError(
                f"scenario {p}: unknown section {node!r}{hint}; known: {', '.join(KNOWN_SECTIONS)}"
            )
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters", {}), dict):
            raise ScenarioError(f"scenario {p}: section {node!r} needs a ros__parameters mapping")
        extra = [k for k in body if k != "ros__parameters"]
        if extra:
            raise ScenarioError(
                f"scenario {p}: section {node!r} has {extra[0]!r} beside 'ros__parameters'"
            )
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
