"""Parameters of the plant node ``jem_plant`` and their translation to the physics.

:data:`PLANT_SPECS` is the node's parameter schema (declared, validated and
listed by ``--help`` through :mod:`jem_msgs_py.params`); :func:`build_config`
turns the validated values into :class:`PlantConfig`, which holds the plain
physics objects (:class:`PlantParams`, :class:`SensorParams`, ``q0`` [rad])
and the node's timing and safety settings. No ROS in here, so the offline
runner and the tests build the same plant from the same YAML.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jem_description.model import Q0_DEG
from jem_msgs_py.params import ParamError, ParamSpec, load_model_parameter
from jem_msgs_py.rt_sched import RT_SPECS, RtSettings, settings_from

from .dynamics import BACKENDS, PlantParams
from .sensors import SensorParams

MODES = ("lockstep", "realtime")

PLANT_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "mode",
        "string",
        "lockstep",
        "lockstep: wait for the effort answering each state, sim time on /clock "
        "(deterministic); realtime: 1 kHz wall-clock loop, zero-order hold of the latest effort",
        choices=MODES,
    ),
    ParamSpec(
        "backend",
        "string",
        "compiled",
        "implementation of the step: compiled (C++, jem_core) or reference (the Python "
        "integrator the docs describe; same results to round-off)",
        choices=BACKENDS,
    ),
    ParamSpec("dt", "double", 1e-3, "step (sample) period [s]", range=(1e-5, 0.1)),
    ParamSpec("substeps", "integer", 1, "RK4 sub-steps per step", range=(1, 1000)),
    ParamSpec(
        "end_time",
        "double",
        0.0,
        "sim time [s] after which the plant stops with exit 0 (0 = run until stopped)",
        range=(0.0, 1e7),
    ),
    ParamSpec(
        "q0_deg",
        "double_array",
        list(Q0_DEG),
        "initial output-side joint angles j1..j12 [deg]; the motor side of j1-j3 is held here",
        range=(-360.0, 360.0),
        length=12,
    ),
    ParamSpec(
        "stiffness",
        "double_array",
        [8000.0] * 3,
        "joint stiffness K_M of j1-j3 [N m/rad]",
        range=(0.0, 1e9),
        length=3,
    ),
    ParamSpec(
        "damping_macro",
        "double_array",
        [10.0] * 3,
        "joint damping D_M of j1-j3 [N m s/rad]",
        range=(0.0, 1e7),
        length=3,
    ),
    ParamSpec(
        "damping_mini",
        "double_array",
        [10.0, 10.0, 10.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0],
        "joint damping D_m of j4-j12 [N m s/rad]",
        range=(0.0, 1e7),
        length=9,
    ),
    ParamSpec(
        "urdf_path",
        "string",
        "",
        "model file (URDF) or package://PACKAGE/PATH; empty = the default (identified) model",
    ),
    ParamSpec(
        "torque_limit",
        "double_array",
        [0.0] * 9,
        "|effort| bound of j4-j12 [N m]; efforts beyond it are rejected; "
        "an entry 0 takes that joint's effort limit from the URDF",
        range=(0.0, 1e6),
        length=9,
    ),
    ParamSpec(
        "output_resolution_rad",
        "double",
        0.0,
        "output-side encoder resolution [rad] (0 = exact)",
        range=(0.0, 0.1),
    ),
    ParamSpec(
        "motor_resolution_rad",
        "double",
        0.0,
        "motor-side resolver resolution [rad] (0 = exact)",
        range=(0.0, 0.1),
    ),
    ParamSpec(
        "output_noise_rad",
        "double",
        0.0,
        "output-side encoder noise, standard deviation [rad] (0 = none)",
        range=(0.0, 0.1),
    ),
    ParamSpec(
        "motor_noise_rad",
        "double",
        0.0,
        "motor-side resolver noise, standard deviation [rad] (0 = none)",
        range=(0.0, 0.1),
    ),
    ParamSpec(
        "sensor_seed", "integer", 0, "seed of the sensor noise generator", range=(0, 2**31 - 1)
    ),
    ParamSpec(
        "qos_depth",
        "integer",
        1000,
        "history depth of the state, command and clock topics (reliable)",
        range=(1, 100000),
    ),
    ParamSpec(
        "effort_timeout_ms",
        "double",
        50.0,
        "realtime: no valid effort for this long [ms] -> safe state "
        "(zero torque, brakes on j4-j12)",
        range=(1.0, 600000.0),
    ),
    ParamSpec(
        "lockstep_min_subscribers",
        "integer",
        1,
        "lockstep: matched subscribers of joint_states required before the first state",
        range=(0, 100),
    ),
    ParamSpec(
        "lockstep_min_clock_subscribers",
        "integer",
        0,
        "lockstep: matched subscribers of /clock required before the first state (a recorder: 1)",
        range=(0, 100),
    ),
    ParamSpec(
        "realtime_min_subscribers",
        "integer",
        0,
        "realtime: matched subscribers of both state topics required before the first cycle "
        "(the controller and a recorder: 2, so a recorded run loses no state); 0: start at once",
        range=(0, 100),
    ),
    ParamSpec(
        "lockstep_timeout_s",
        "double",
        10.0,
        "lockstep: wall time [s] to wait for the effort answering a state before exit 1",
        range=(0.01, 86400.0),
    ),
    ParamSpec(
        "diagnostics_period_s",
        "double",
        1.0,
        "period of the /diagnostics status (wall clock) [s]",
        range=(0.05, 3600.0),
    ),
    ParamSpec(
        "log_throttle_s",
        "double",
        1.0,
        "minimum interval between two logs of the same kind of rejected effort [s]",
        range=(0.0, 3600.0),
    ),
    *RT_SPECS,  # for the thread running the loop (lockstep or realtime)
)


@dataclass(frozen=True)
class PlantConfig:
    """Everything the plant node needs, in SI units."""

    mode: str
    plant: PlantParams
    sensors: SensorParams
    q0: np.ndarray  # [rad] (12,)
    urdf_path: str | None  # None = the default (identified) model
    end_time: float  # [s], 0 = forever
    end_step: int  # last step index published (0 = forever)
    dt_ns: int  # [ns] integer step, stamps t_k = k * dt_ns
    qos_depth: int
    effort_timeout_ns: int
    lockstep_min_subscribers: int
    lockstep_min_clock_subscribers: int
    realtime_min_subscribers: int
    lockstep_timeout_s: float
    diagnostics_period_s: float
    log_throttle_s: float
    # Scheduling of the loop thread; the default leaves it unchanged.
    rt: RtSettings = field(default_factory=RtSettings)


def build_config(values: Mapping[str, Any], model: Any | None = None) -> PlantConfig:
    """:class:`PlantConfig` from validated parameter values (``name -> value``).

    Loads the model (``urdf_path``) unless given, to take the torque limits
    that are 0 from the URDF effort limits.

    Raises:
        ParamError: the model file is unusable, or a value is inconsistent
            (e.g. ``dt`` that is not a whole number of nanoseconds).
    """
    if model is None:
        model = load_model_parameter(values["urdf_path"])
    dt = float(values["dt"])
    dt_ns = round(dt * 1e9)
    if abs(dt_ns - dt * 1e9) > 1e-3:
        raise ParamError(f"parameter 'dt': {dt!r} s is not a whole number of nanoseconds")
    limit = np.array(values["torque_limit"], dtype=float)
    urdf_limit = np.array(model.effortLimit[3:], dtype=float)
    limit = np.where(limit > 0.0, limit, urdf_limit)  # [N m]
    if not np.all(limit > 0.0):
        raise ParamError(
            "parameter 'torque_limit': 0 entries need a positive effort limit in the URDF"
        )
    plant = PlantParams(
        stiffness=np.array(values["stiffness"], dtype=float),
        damping_macro=np.array(values["damping_macro"], dtype=float),
        damping_mini=np.array(values["damping_mini"], dtype=float),
        dt=dt,
        substeps=int(values["substeps"]),
        torque_limit=limit,
        backend=values["backend"],
    )
    sensors = SensorParams(
        output_resolution_rad=float(values["output_resolution_rad"]),
        motor_resolution_rad=float(values["motor_resolution_rad"]),
        output_noise_rad=float(values["output_noise_rad"]),
        motor_noise_rad=float(values["motor_noise_rad"]),
        seed=int(values["sensor_seed"]),
    )
    end_time = float(values["end_time"])
    # The last step published is the one at t = end_time (rounded to a step).
    end_step = 0 if end_time == 0.0 else max(1, math.floor(end_time * 1e9 / dt_ns + 1e-9))
    return PlantConfig(
        mode=str(values["mode"]),
        plant=plant,
        sensors=sensors,
        q0=np.deg2rad(np.array(values["q0_deg"], dtype=float)),
        urdf_path=values["urdf_path"] or None,
        end_time=end_time,
        end_step=end_step,
        dt_ns=dt_ns,
        qos_depth=int(values["qos_depth"]),
        effort_timeout_ns=round(float(values["effort_timeout_ms"]) * 1e6),
        lockstep_min_subscribers=int(values["lockstep_min_subscribers"]),
        lockstep_min_clock_subscribers=int(values["lockstep_min_clock_subscribers"]),
        realtime_min_subscribers=int(values["realtime_min_subscribers"]),
        lockstep_timeout_s=float(values["lockstep_timeout_s"]),
        diagnostics_period_s=float(values["diagnostics_period_s"]),
        log_throttle_s=float(values["log_throttle_s"]),
        rt=settings_from(values),
    )


def default_values() -> dict[str, Any]:
    """The default of every plant parameter (``name -> value``)."""
    return {spec.name: spec.default for spec in PLANT_SPECS}
