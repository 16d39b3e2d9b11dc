"""Parameters of the ``jem_controller`` node and the builder to :class:`ControllerConfig`.

One list (:data:`SPECS`) feeds the ROS declaration, ``--help``, the params-file
check and the offline runner. Names are dotted like the config they fill
(``gains.K_p``); a params file may nest them (``gains: {K_p: [...]}``), as
rcl flattens nested maps. Defaults are read from :class:`ControllerConfig`
itself, so the config stays the one source of the section 5.1 numbers.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from jem_controller.config import (
    BACKENDS,
    D_MC_SIGNS,
    LAWS,
    MEASURES,
    NULL_SPACES,
    SWITCHING_MODES,
    ConfigError,
    ControllerConfig,
    DivergenceSpec,
    Gains,
    PathSpec,
    SwitchingSpec,
)
from jem_msgs_py.params import ParamError, ParamSpec, validate_value
from jem_msgs_py.rt_sched import RT_SPECS

ANSWER_POLICIES = ("latest", "every")
# ee_pose, ee_pose_desired and momentum [Hz]: 100 samples/s draw every figure panel as the
# 1 kHz series does (docs/interfaces.md, "Rates"); the rest of the answer is at 1 kHz.
POSE_RATE_HZ = 100.0
_D = ControllerConfig()


def _arr(x: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in x)


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "law",
        "string",
        _D.law,
        "control law: rmc (25), vsc (28), mcc = vsc + mcc (18) switching",
        choices=LAWS,
    ),
    ParamSpec(
        "backend",
        "string",
        "compiled",
        "implementation of the step: compiled (C++, jem_core) or reference (the Python modules "
        "the docs describe; same results to round-off, ~10x slower)",
        choices=BACKENDS,
    ),
    ParamSpec(
        "null_space",
        "string",
        _D.null_space,
        "null-space term of rmc (24) / vsc (27), also in mcc's vsc phases: printed; restricted "
        "(N_H (J_m N_H)^+ / N_J (H_Mm N_J)^+, task priority: both constraints exact); "
        "restricted_printed (those inverses, the printed right-hand side). Both restricted "
        "forms are singular at det A = 0",
        choices=NULL_SPACES,
    ),
    # Gains (section 5.1), diagonal matrices as vectors.
    ParamSpec(
        "gains.K_p",
        "double_array",
        _arr(_D.gains.K_p),
        "position/orientation gain K_p [1/s^2] (eq. 12)",
        range=(0.0, 1e9),
        length=6,
    ),
    ParamSpec(
        "gains.K_d",
        "double_array",
        _arr(_D.gains.K_d),
        "velocity gain K_d [1/s] (eq. 12)",
        range=(0.0, 1e9),
        length=6,
    ),
    ParamSpec(
        "gains.G_M",
        "double_array",
        _arr(_D.gains.G_M),
        "vibration suppression gain G_M [1/s] (eq. 21)",
        range=(0.0, 1e9),
        length=3,
    ),
    ParamSpec(
        "gains.G_m",
        "double_array",
        _arr(_D.gains.G_m),
        "momentum feedback gain G_m [1/s] (eq. 20)",
        range=(0.0, 1e9),
        length=2,
    ),
    ParamSpec(
        "gains.D_m",
        "double_array",
        _arr(_D.gains.D_m),
        "model of the mini-arm joint damping D_m [N m s/rad]",
        range=(0.0, 1e9),
        length=9,
    ),
    ParamSpec(
        "gains.D_mc",
        "double_array",
        _arr(_D.gains.D_mc),
        "control damping D_mc [N m s/rad] (raised on joint 6: z6 || z7)",
        range=(0.0, 1e9),
        length=9,
    ),
    ParamSpec(
        "gains.D_mc_sign",
        "string",
        _D.gains.D_mc_sign,
        "D_mc as damping (-D_mc qd) or as printed in (18)/(25)/(28) (+D_mc qd)",
        choices=D_MC_SIGNS,
    ),
    # Path.
    ParamSpec(
        "path.direction",
        "double_array",
        _arr(_D.path.direction),
        "direction of the straight-line path, base frame (normalised)",
        range=(-1e3, 1e3),
        length=3,
    ),
    ParamSpec("path.length_m", "double", _D.path.length_m, "path length [m]", range=(0.0, 20.0)),
    ParamSpec(
        "path.duration_s",
        "double",
        _D.path.duration_s,
        "duration T of the fifth-order time scaling [s]",
        range=(1e-3, 1e4),
    ),
    ParamSpec(
        "path.start_s",
        "double",
        _D.path.start_s,
        "start of the motion after the first state [s]",
        range=(0.0, 1e4),
    ),
    # Switching (law mcc only).
    ParamSpec(
        "switching.mode",
        "string",
        _D.switching.mode,
        "vsc <-> mcc switching: none, manual (t_in, t_out) or auto (measure, hysteresis)",
        choices=SWITCHING_MODES,
    ),
    ParamSpec(
        "switching.t_in",
        "double",
        _D.switching.t_in,
        "manual: enter mcc at t_in [s]",
        range=(0.0, 1e4),
    ),
    ParamSpec(
        "switching.t_out",
        "double",
        _D.switching.t_out,
        "manual: leave mcc at t_out [s]",
        range=(0.0, 1e4),
    ),
    ParamSpec(
        "switching.measure",
        "string",
        _D.switching.measure,
        "auto: normalised singularity measure switched on",
        choices=MEASURES,
    ),
    ParamSpec(
        "switching.enter_below",
        "double",
        _D.switching.enter_below,
        "auto: enter mcc when the measure falls below [-]",
        range=(0.0, 1e6),
    ),
    ParamSpec(
        "switching.exit_above",
        "double",
        _D.switching.exit_above,
        "auto: leave mcc when the measure rises above [-] (> enter_below)",
        range=(0.0, 1e6),
    ),
    ParamSpec(
        "switching.min_dwell_s",
        "double",
        _D.switching.min_dwell_s,
        "auto: minimum time between two switches [s]",
        range=(0.0, 1e4),
    ),
    # Divergence: the run stops.
    ParamSpec(
        "divergence.tau_limit",
        "double",
        _D.divergence.tau_limit,
        "divergence when any |tau_i| exceeds [N m]",
        range=(1e-9, 1e9),
    ),
    ParamSpec(
        "divergence.ee_pos_error_limit_m",
        "double",
        _D.divergence.ee_pos_error_limit_m,
        "divergence when the end-effector position error exceeds [m]",
        range=(1e-12, 1e3),
    ),
    ParamSpec(
        "divergence.ee_ori_error_limit_rad",
        "double",
        _D.divergence.ee_ori_error_limit_rad,
        "divergence when the end-effector orientation error exceeds [rad]",
        range=(1e-12, 10.0),
    ),
    # Node.
    ParamSpec(
        "urdf_path",
        "string",
        "",
        "URDF of the arm: a file or package://PACKAGE/PATH; empty: the default (identified) model",
    ),
    ParamSpec(
        "use_motor_states",
        "bool",
        True,
        "pair each joint state with the motor state of the same stamp (resolver deflection)",
    ),
    ParamSpec(
        "state_timeout_ms",
        "double",
        500.0,
        "wall time without a joint state after which commanding stops (WARN on /diagnostics) [ms]",
        range=(1.0, 1e6),
    ),
    ParamSpec(
        "answer_states",
        "string",
        "latest",
        "latest: answer the newest complete state and skip older unanswered ones (counted; "
        "a realtime plant never gets a stale answer); every: answer each state in stamp "
        "order (open-loop replay of a bag). Lockstep gives the same answers with either",
        choices=ANSWER_POLICIES,
    ),
    ParamSpec(
        "wait_for_subscribers",
        "integer",
        0,
        "before answering the first state, wait until every answer topic has this many "
        "matched subscribers (effort_command one more: the plant); 0: answer at once",
        range=(0, 100),
    ),
    ParamSpec(
        "pose_rate_hz",
        "double",
        POSE_RATE_HZ,
        "rate [Hz of sim time] of ee_pose, ee_pose_desired and momentum (effort_command and "
        "status answer every state); 0: with every answer",
        range=(0.0, 1e6),
    ),
    *RT_SPECS,  # for the thread that runs the node's loop and the control step
)

SPEC_BY_NAME = {s.name: s for s in SPECS}


def resolve_values(section: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults overlaid by ``section`` (a ``ros__parameters`` map), validated, without ROS.

    Nested maps are flattened to dotted names as rcl does. Used by the offline
    runner, so it reads a scenario exactly as the node does.

    Raises:
        ParamError: an unknown or invalid parameter, one line.
    """
    flat: dict[str, Any] = {}

    def walk(m: Mapping[str, Any], prefix: str) -> None:
        for k, v in m.items():
            if isinstance(v, Mapping):
                walk(v, f"{prefix}{k}.")
            else:
                flat[f"{prefix}{k}"] = v

    walk(section, "")
    values = {s.name: validate_value(s, s.default) for s in SPECS}
    for name, raw in flat.items():
        if name == "use_sim_time":
            continue
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter '{name}' for node 'jem_controller'")
        values[name] = validate_value(spec, raw)
    return values


def build_config(values: Mapping[str, Any]) -> ControllerConfig:
    """:class:`ControllerConfig` from validated parameter values (``name -> value``).

    Raises:
        ParamError: a combination the config refuses (e.g. law mcc with switching none).
    """
    v = values
    try:
        return ControllerConfig(
            law=v["law"],
            backend=v["backend"],
            null_space=v["null_space"],
            gains=Gains(
                K_p=v["gains.K_p"],
                K_d=v["gains.K_d"],
                G_M=v["gains.G_M"],
                G_m=v["gains.G_m"],
                D_m=v["gains.D_m"],
                D_mc=v["gains.D_mc"],
                D_mc_sign=v["gains.D_mc_sign"],
            ),
            path=PathSpec(
                direction=v["path.direction"],
                length_m=v["path.length_m"],
                duration_s=v["path.duration_s"],
                start_s=v["path.start_s"],
            ),
            switching=SwitchingSpec(
                mode=v["switching.mode"],
                t_in=v["switching.t_in"],
                t_out=v["switching.t_out"],
                measure=v["switching.measure"],
                enter_below=v["switching.enter_below"],
                exit_above=v["switching.exit_above"],
                min_dwell_s=v["switching.min_dwell_s"],
            ),
            divergence=DivergenceSpec(
                tau_limit=v["divergence.tau_limit"],
                ee_pos_error_limit_m=v["divergence.ee_pos_error_limit_m"],
                ee_ori_error_limit_rad=v["divergence.ee_ori_error_limit_rad"],
            ),
        )
    except ConfigError as exc:
        raise ParamError(f"parameters: {exc}") from None
