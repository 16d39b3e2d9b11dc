"""Parameters of the HIL bridge and the stand-in target, and their builders (no ROS).

The target's physics parameters are the plant's (same names, defaults and
checks, taken from :data:`jem_dynamics_sim.plant_config.PLANT_SPECS`), so a
scenario's ``jem_plant:`` section seeds ``jem_hil_target`` unchanged (the
runner does that, see ``docs/hil-protocol.md``). The link parameters name the
two UDP endpoints; each side accepts datagrams only from the other's address
and port.
"""

from __future__ import annotations

import socket
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from jem_msgs_py.params import ParamError, ParamSpec

from .plant_config import PLANT_SPECS, PlantConfig, build_config, default_values

TARGET_MODES = ("realtime", "stepped")
DEFAULT_BRIDGE_PORT = 47001
DEFAULT_TARGET_PORT = 47002
LOOPBACK = "127.0.0.1"

# Plant parameters that describe the arm and its sensors: what the target simulates.
PHYSICS_PARAMS = (
    "backend",
    "dt",
    "substeps",
    "end_time",
    "q0_deg",
    "stiffness",
    "damping_macro",
    "damping_mini",
    "urdf_path",
    "torque_limit",
    "output_resolution_rad",
    "motor_resolution_rad",
    "output_noise_rad",
    "motor_noise_rad",
    "sensor_seed",
)
_PLANT_BY_NAME = {s.name: s for s in PLANT_SPECS}
_PORT = (1, 65535)


def _endpoint_specs(own: str, peer: str, own_port: int, peer_port: int) -> tuple[ParamSpec, ...]:
    return (
        ParamSpec(
            "bind_address",
            "string",
            LOOPBACK,
            f"IPv4 address the {own} binds its UDP socket to (loopback by default; "
            "0.0.0.0 = every interface)",
        ),
        ParamSpec("port", "integer", own_port, f"UDP port of the {own}", range=_PORT),
        ParamSpec(
            f"{peer}_address",
            "string",
            LOOPBACK,
            f"IPv4 address of the {peer}; datagrams from any other sender are dropped",
        ),
        ParamSpec(f"{peer}_port", "integer", peer_port, f"UDP port of the {peer}", range=_PORT),
    )


TARGET_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "mode",
        "string",
        "realtime",
        "realtime: 1 kHz on absolute deadlines, zero-order hold of the latest valid command; "
        "stepped: one step per command answering the latest state (deterministic, like "
        "the plant's lockstep)",
        choices=TARGET_MODES,
    ),
    *(_PLANT_BY_NAME[name] for name in PHYSICS_PARAMS),
    *_endpoint_specs("target", "bridge", DEFAULT_TARGET_PORT, DEFAULT_BRIDGE_PORT),
    ParamSpec(
        "command_timeout_ms",
        "double",
        50.0,
        "realtime: no valid command for this long [ms] -> safe state "
        "(zero torque, brakes on j4-j12)",
        range=(1.0, 600000.0),
    ),
    ParamSpec(
        "stepped_timeout_s",
        "double",
        10.0,
        "stepped: no valid command for this long [s] -> safe state (brakes on; the "
        "target keeps offering its state)",
        range=(0.01, 86400.0),
    ),
    ParamSpec(
        "resend_ms",
        "double",
        20.0,
        "stepped: offer the current state again (new sequence number) after this long "
        "[ms] without its answer, so a lost datagram does not stall the run",
        range=(1.0, 60000.0),
    ),
)

BRIDGE_SPECS: tuple[ParamSpec, ...] = (
    *_endpoint_specs("bridge", "target", DEFAULT_BRIDGE_PORT, DEFAULT_TARGET_PORT),
    ParamSpec(
        "state_timeout_ms",
        "double",
        200.0,
        "no valid state for this long [ms] -> the target is reported lost "
        "(ERROR diagnostics) and no command is sent until states resume",
        range=(1.0, 600000.0),
    ),
    ParamSpec(
        "end_time",
        "double",
        0.0,
        "target time [s] after which the bridge exits 0, once the state at that time is "
        "answered (0 = run until stopped or until the target's last state)",
        range=(0.0, 1e7),
    ),
    ParamSpec(
        "end_grace_s",
        "double",
        2.0,
        "wall time [s] to wait for the controller's answer to the last state before exit 0",
        range=(0.0, 3600.0),
    ),
    ParamSpec(
        "publish_clock",
        "bool",
        False,
        "publish /clock from the target time (sim time for the rest of the graph)",
    ),
    ParamSpec(
        "min_subscribers",
        "integer",
        1,
        "joint_states subscribers (and one effort_command publisher) that must be matched "
        "before the first state is published; states before that are dropped (counted)",
        range=(0, 100),
    ),
    ParamSpec(
        "torque_limit",
        "double_array",
        [0.0] * 9,
        "|effort| bound of j4-j12 [N m], as jem_plant: efforts beyond it are rejected; "
        "an entry 0 takes that joint's effort limit from the URDF",
        range=(0.0, 1e6),
        length=9,
    ),
    _PLANT_BY_NAME["urdf_path"],
    _PLANT_BY_NAME["qos_depth"],
    ParamSpec(
        "diagnostics_period_s",
        "double",
        1.0,
        "period of the /diagnostics status (wall clock) [s]",
        range=(0.05, 3600.0),
    ),
    _PLANT_BY_NAME["log_throttle_s"],
)


def _ipv4(values: Mapping[str, Any], name: str) -> str:
    text = str(values[name])
    try:
        socket.inet_aton(text)
    except OSError:
        raise ParamError(f"parameter '{name}': {text!r} is not an IPv4 address") from None
    if text.count(".") != 3:
        raise ParamError(f"parameter '{name}': {text!r} is not a dotted IPv4 address")
    return text


@dataclass(frozen=True)
class Endpoints:
    """The two UDP endpoints of one side: where it listens, whom it accepts."""

    bind: tuple[str, int]
    peer: tuple[str, int]


@dataclass(frozen=True)
class TargetConfig:
    mode: str
    plant: PlantConfig  # physics, sensors, q0, dt_ns, end_step (the plant's own builder)
    link: Endpoints
    command_timeout_ns: int
    stepped_timeout_ns: int
    resend_ns: int


@dataclass(frozen=True)
class BridgeConfig:
    link: Endpoints
    state_timeout_ns: int
    end_time_ns: int  # 0 = none
    end_grace_s: float
    publish_clock: bool
    min_subscribers: int
    torque_limit: Any  # np.ndarray (9,) [N m]
    qos_depth: int
    diagnostics_period_s: float
    log_throttle_s: float


def build_target_config(values: Mapping[str, Any], model: Any | None = None) -> TargetConfig:
    """:class:`TargetConfig` from validated ``jem_hil_target`` values.

    Raises:
        ParamError: as :func:`jem_dynamics_sim.plant_config.build_config`.
    """
    plant_values = default_values()
    plant_values.update({name: values[name] for name in PHYSICS_PARAMS})
    plant = build_config(plant_values, model)
    return TargetConfig(
        mode=str(values["mode"]),
        plant=plant,
        link=Endpoints(
            (_ipv4(values, "bind_address"), int(values["port"])),
            (_ipv4(values, "bridge_address"), int(values["bridge_port"])),
        ),
        command_timeout_ns=round(float(values["command_timeout_ms"]) * 1e6),
        stepped_timeout_ns=round(float(values["stepped_timeout_s"]) * 1e9),
        resend_ns=round(float(values["resend_ms"]) * 1e6),
    )


def build_bridge_config(values: Mapping[str, Any], model: Any | None = None) -> BridgeConfig:
    """:class:`BridgeConfig` from validated ``jem_hil_bridge`` values.

    The torque limit is resolved exactly as the plant does (0 entries from the
    URDF), through the plant's builder.
    """
    plant_values = default_values()
    plant_values["torque_limit"] = values["torque_limit"]
    plant_values["urdf_path"] = values["urdf_path"]
    limit = build_config(plant_values, model).plant.torque_limit
    return BridgeConfig(
        link=Endpoints(
            (_ipv4(values, "bind_address"), int(values["port"])),
            (_ipv4(values, "target_address"), int(values["target_port"])),
        ),
        state_timeout_ns=round(float(values["state_timeout_ms"]) * 1e6),
        end_time_ns=round(float(values["end_time"]) * 1e9),
        end_grace_s=float(values["end_grace_s"]),
        publish_clock=bool(values["publish_clock"]),
        min_subscribers=int(values["min_subscribers"]),
        torque_limit=limit,
        qos_depth=int(values["qos_depth"]),
        diagnostics_period_s=float(values["diagnostics_period_s"]),
        log_throttle_s=float(values["log_throttle_s"]),
    )
