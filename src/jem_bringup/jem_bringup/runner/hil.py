"""``jem_sim run --plant hil``: the target and the bridge in place of the plant.

The scenario's ``jem_plant:`` section seeds the target: its physics parameters
(``dt``, ``end_time``, ``q0_deg``, stiffness, damping, ``urdf_path``,
``torque_limit``, the sensor model; the list is
:data:`jem_dynamics_sim.hil_config.PHYSICS_PARAMS`) become ``jem_hil_target``
parameters, so the target simulates the arm the plant would; the plant's
timing parameters (``mode``, ``lockstep_*``) do not apply. The target runs in
``stepped`` mode (deterministic: the offline run's trajectory). The bridge
takes the plant's ``torque_limit`` and ``urdf_path``, so it rejects the
efforts the plant would. Optional ``jem_hil_target:`` and ``jem_hil_bridge:``
sections of the scenario override all that (e.g. ``mode: realtime``).

Ports: unless the scenario names them, two free loopback UDP ports are chosen
for the run, so several runs can share a host. The generated params files are
written to ``DIR/logs/`` beside the node logs.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path
from typing import Any

import yaml

from jem_bringup.runner.scenario import Scenario

TARGET_NODE = "jem_hil_target"
BRIDGE_NODE = "jem_hil_bridge"
TARGET_MODULE = "jem_dynamics_sim.hil_target"
BRIDGE_MODULE = "jem_dynamics_sim.hil_bridge_node"
# Parameters of the run (not of the scenario), given on the command line like the plant's.
BRIDGE_OVERRIDES = {"publish_clock": True, "min_subscribers": 2}
BRIDGE_FROM_PLANT = ("torque_limit", "urdf_path", "end_time")


# RTPS well-known ports (DDS-RTPS 2.2, 9.6.1.1), which Fast DDS follows: domain d owns
# 7400 + 250 * d + [0, 250) (multicast at +0/+1, participant p's unicast at +10/+11 + 2p).
_RTPS_PORT_BASE = 7400
_RTPS_DOMAIN_GAIN = 250


def dds_ports(domain_id: int) -> range:
    """The UDP ports that DDS participants of ``domain_id`` bind by rule."""
    start = _RTPS_PORT_BASE + _RTPS_DOMAIN_GAIN * domain_id
    return range(start, start + _RTPS_DOMAIN_GAIN)


def _kernel_udp_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def free_udp_port(host: str = "127.0.0.1", domain_id: int | None = None) -> int:
    """A UDP port of ``host`` that is free now and stays clear of the ROS graph.

    The kernel picks from its ephemeral range, which holds the DDS ports of domains
    102-232. A port is free only until it is bound, and a node started in between
    binds its domain's ports, so the DDS ports of ``domain_id`` (default: this
    process's ``ROS_DOMAIN_ID``) are never returned.
    """
    if domain_id is None:
        env = os.environ.get("ROS_DOMAIN_ID", "")
        domain_id = int(env) if env.isdigit() else 0
    taken = dds_ports(domain_id)
    for _ in range(64):
        port = _kernel_udp_port(host)
        if port not in taken:
            return port
    raise RuntimeError(f"no free UDP port on {host} outside domain {domain_id}'s DDS ports")


def _plain(value: Any) -> Any:
    """YAML-safe copy (tuples and numpy arrays as lists)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


def hil_sections(scenario: Scenario) -> dict[str, dict[str, Any]]:
    """The ``ros__parameters`` of target and bridge for ``scenario`` (see module)."""
    from jem_dynamics_sim.hil_config import PHYSICS_PARAMS

    plant = scenario.plant
    target: dict[str, Any] = {k: plant[k] for k in PHYSICS_PARAMS if k in plant}
    target["mode"] = "stepped"
    target.update(scenario.sections.get(TARGET_NODE, {}))
    bridge: dict[str, Any] = {k: plant[k] for k in BRIDGE_FROM_PLANT if k in plant}
    bridge.update(scenario.sections.get(BRIDGE_NODE, {}))
    t_port = target.get("port", bridge.get("target_port")) or free_udp_port()
    b_port = bridge.get("port", target.get("bridge_port")) or free_udp_port()
    target["port"] = t_port
    target.setdefault("bridge_port", b_port)  # each side is told the other's port
    bridge["port"] = b_port
    bridge.setdefault("target_port", t_port)
    return {TARGET_NODE: _plain(target), BRIDGE_NODE: _plain(bridge)}


def check_hil_sections(scenario: Scenario) -> None:
    """Validate the target's and the bridge's parameters as the nodes will (before any start).

    Raises:
        ParamError: an unknown or invalid parameter, named with its node.
    """
    from jem_bringup.runner.plant_setup import section_values
    from jem_dynamics_sim.hil_config import (
        BRIDGE_SPECS,
        TARGET_SPECS,
        build_bridge_config,
        build_target_config,
    )
    from jem_msgs_py.params import ParamError

    sections = hil_sections(scenario)
    for node, specs, build in (
        (TARGET_NODE, TARGET_SPECS, build_target_config),
        (BRIDGE_NODE, BRIDGE_SPECS, build_bridge_config),
    ):
        try:
            build(section_values(specs, sections[node], node))
        except ParamError as exc:
            raise ParamError(f"{node}: {exc}") from None


def write_hil_params(scenario: Scenario, folder: Path) -> dict[str, Path]:
    """One params file per HIL node in ``folder`` (node -> path)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    for node, params in hil_sections(scenario).items():
        path = folder / f"{node}.params.yaml"
        path.write_text(
            yaml.safe_dump({node: {"ros__parameters": params}}, sort_keys=False),
            encoding="utf-8",
        )
        paths[node] = path
    return paths
