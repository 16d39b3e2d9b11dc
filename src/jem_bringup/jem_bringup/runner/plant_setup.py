"""The plant of a scenario without ROS: its ``jem_plant`` section read as the node reads it.

Uses the plant node's own parameter schema and builder
(:mod:`jem_dynamics_sim.plant_config`), so the offline plant is the node's
plant: same defaults, same checks, same step count for ``end_time``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from jem_msgs_py.params import ParamError, validate_value
from jem_msgs_py.topics import PLANT_NODE


def _flatten(section: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in section.items():
        if isinstance(value, Mapping):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def section_values(specs: Any, section: Mapping[str, Any], node: str) -> dict[str, Any]:
    """Defaults of ``specs`` overlaid by a params-file ``section``, validated like the node does."""
    by_name = {s.name: s for s in specs}
    values = {s.name: validate_value(s, s.default) for s in specs}
    for name, raw in _flatten(section).items():
        if name == "use_sim_time":
            continue
        spec = by_name.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter '{name}' for node '{node}'")
        values[name] = validate_value(spec, raw)
    return values


@dataclass(frozen=True)
class PlantSetup:
    """What the runner needs of the plant: its config, the end of the run, the step."""

    config: Any  # jem_dynamics_sim.plant_config.PlantConfig
    model: Any  # pinocchio.Model of the plant

    @property
    def dt_ns(self) -> int:
        return int(self.config.dt_ns)

    @property
    def dt_s(self) -> float:
        return self.dt_ns * 1e-9

    @property
    def n_states(self) -> int:
        """States published: k = 0 .. end_step (the last at t = end_time)."""
        return int(self.config.end_step) + 1

    @property
    def end_time_s(self) -> float:
        return self.config.end_step * self.dt_ns * 1e-9

    def build(self) -> tuple[Any, Any]:
        """A fresh plant at q0 and its sensors: the node's own classes (brakes released)."""
        from jem_dynamics_sim.brakes import BrakedArm
        from jem_dynamics_sim.sensors import Sensors

        plant = BrakedArm(self.model, self.config.plant, self.config.q0)
        return plant, Sensors(self.config.sensors)

    def initial_tau(self) -> np.ndarray:
        """Torque reported with state 0 (nothing commanded yet) [N m]."""
        return np.zeros(9)

    def applied_tau(self, effort: np.ndarray) -> np.ndarray:
        """The commanded effort [N m] (9,) as the plant node takes it off the wire: a float64
        copy with ``effort_array``'s checks and limit (``effort_values``).

        Raises:
            ConversionError: an effort the plant node would refuse (beyond
                ``torque_limit``); in lockstep the node would wait for a valid one
                and time out.
        """
        from jem_msgs_py.convert import effort_values
        from jem_msgs_py.topics import ACTIVE_JOINT_NAMES

        return effort_values(effort, ACTIVE_JOINT_NAMES, self.config.plant.torque_limit)

    def controller_model(self, controller_section: Mapping[str, Any]) -> Any:
        """The controller's model: its own ``urdf_path``, else the plant's model file."""
        from jem_description.model import load_model

        urdf = controller_section.get("urdf_path") or None
        return self.model if urdf == self.config.urdf_path else load_model(urdf)


def plant_setup(section: Mapping[str, Any], end_time_override: float | None = None) -> PlantSetup:
    """:class:`PlantSetup` of a scenario's ``jem_plant`` section (plus ``--end-time``).

    Raises:
        ParamError: an unknown or invalid plant parameter, or a run without an end.
    """
    from jem_dynamics_sim.plant_config import PLANT_SPECS, build_config
    from jem_msgs_py.params import load_model_parameter

    values = section_values(PLANT_SPECS, section, PLANT_NODE)
    if end_time_override is not None:
        values["end_time"] = validate_value(
            next(s for s in PLANT_SPECS if s.name == "end_time"), float(end_time_override)
        )
    if values["end_time"] <= 0.0:
        raise ParamError("parameter 'end_time' of jem_plant: a scenario needs an end time > 0")
    model = load_model_parameter(values["urdf_path"], PLANT_NODE)
    return PlantSetup(config=build_config(values, model), model=model)
