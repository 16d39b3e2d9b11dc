"""HIL parameters: shipped params files, builders, the runner's seeding of the target (no ROS)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from jem_bringup.runner import hil
from jem_bringup.runner.hil import BRIDGE_NODE, TARGET_NODE, dds_ports, hil_sections
from jem_bringup.runner.scenario import load_scenario
from jem_dynamics_sim.hil_config import (
    BRIDGE_SPECS,
    PHYSICS_PARAMS,
    TARGET_SPECS,
    build_bridge_config,
    build_target_config,
)
from jem_dynamics_sim.plant_config import PLANT_SPECS
from jem_msgs_py.params import ParamError, check_params_file, validate_value

REPO = Path(__file__).resolve().parents[1]


def _defaults(specs) -> dict:
    return {s.name: validate_value(s, s.default) for s in specs}


@pytest.mark.parametrize(
    "node,specs,file",
    [
        ("jem_hil_bridge", BRIDGE_SPECS, "hil_bridge.yaml"),
        ("jem_hil_target", TARGET_SPECS, "hil_target.yaml"),
    ],
)
def test_shipped_params_files_hold_the_defaults(node, specs, file) -> None:
    path = REPO / "params" / file
    check_params_file(str(path), node, specs, "/jem")
    values = yaml.safe_load(path.read_text())[node]["ros__parameters"]
    assert set(values) == {s.name for s in specs}
    for spec in specs:
        np.testing.assert_array_equal(validate_value(spec, values[spec.name]), spec.default)


def test_target_physics_are_the_plants() -> None:
    plant = {s.name: s for s in PLANT_SPECS}
    target = {s.name: s for s in TARGET_SPECS}
    for name in PHYSICS_PARAMS:
        assert target[name] == plant[name]
    cfg = build_target_config(_defaults(TARGET_SPECS))
    assert cfg.mode == "realtime" and cfg.plant.dt_ns == 1_000_000
    assert cfg.link.bind == ("127.0.0.1", 47002) and cfg.link.peer == ("127.0.0.1", 47001)
    assert cfg.command_timeout_ns == 50_000_000
    bridge = build_bridge_config(_defaults(BRIDGE_SPECS))
    assert bridge.link.bind == ("127.0.0.1", 47001) and bridge.link.peer == ("127.0.0.1", 47002)
    np.testing.assert_array_equal(bridge.torque_limit, cfg.plant.plant.torque_limit)


@pytest.mark.parametrize("address", ["localhost", "1.2.3", "300.1.1.1", ""])
def test_addresses_must_be_dotted_ipv4(address: str) -> None:
    values = _defaults(BRIDGE_SPECS)
    values["target_address"] = address
    with pytest.raises(ParamError, match="'target_address'"):
        build_bridge_config(values)


def test_runner_seeds_the_target_from_the_plant_section(tmp_path: Path) -> None:
    scenario = load_scenario(REPO / "params" / "scenarios" / "sim2.yaml")
    sections = hil_sections(scenario)
    target, bridge = sections[TARGET_NODE], sections[BRIDGE_NODE]
    assert target["mode"] == "stepped"
    assert target["end_time"] == 40.0 and target["dt"] == 0.001
    assert target["torque_limit"] == bridge["torque_limit"] == [10000.0] * 9
    assert "lockstep_min_subscribers" not in target  # plant timing does not apply
    assert target["bridge_port"] == bridge["port"] and bridge["target_port"] == target["port"]
    assert target["port"] != bridge["port"]
    for node, params in sections.items():
        path = tmp_path / f"{node}.yaml"
        path.write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
        specs = TARGET_SPECS if node == TARGET_NODE else BRIDGE_SPECS
        check_params_file(str(path), node, specs, "/jem")
        by_name = {s.name: s for s in specs}
        for name, value in params.items():
            validate_value(by_name[name], value)


def test_scenario_hil_sections_override_the_seed(tmp_path: Path) -> None:
    doc = yaml.safe_load((REPO / "params" / "scenarios" / "sim2.yaml").read_text())
    doc["jem_hil_target"] = {"ros__parameters": {"mode": "realtime", "port": 40001}}
    doc["jem_hil_bridge"] = {"ros__parameters": {"port": 40002}}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    sections = hil_sections(load_scenario(path))
    assert sections[TARGET_NODE]["mode"] == "realtime"
    assert sections[TARGET_NODE]["port"] == 40001 == sections[BRIDGE_NODE]["target_port"]
    assert sections[BRIDGE_NODE]["port"] == 40002 == sections[TARGET_NODE]["bridge_port"]


def test_jem_sim_refuses_a_bad_hil_section_in_one_line(tmp_path: Path) -> None:
    import subprocess
    import sys

    doc = yaml.safe_load((REPO / "params" / "scenarios" / "sim2.yaml").read_text())
    doc["jem_hil_target"] = {"ros__parameters": {"mode": "fast"}}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    jem_sim = str(Path(sys.executable).parent / "jem_sim")
    args = [jem_sim, "run", str(path), "--out", str(tmp_path / "o"), "--plant", "hil"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "jem_sim: jem_hil_target: parameter 'mode': 'fast' is not one of realtime, stepped"
    ]


def test_dds_ports_follow_the_rtps_rule() -> None:
    # A CI run lost its bridge to this: domain 120's participant 2 took 37414 (= 7400 +
    # 250 * 120 + 10 + 2 * 2) between the runner's port choice and the bridge's bind.
    assert 37414 in dds_ports(120)
    assert dds_ports(0) == range(7400, 7650)
    assert dds_ports(232)[-1] == 65649


def test_free_udp_port_skips_the_ports_of_the_runs_domain(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    offers = iter([37414, 37400, 37649, 37650])
    monkeypatch.setattr(hil, "_kernel_udp_port", lambda host: next(offers))
    monkeypatch.setenv("ROS_DOMAIN_ID", "120")
    assert hil.free_udp_port() == 37650
    offers = iter([37414, 7400])
    assert hil.free_udp_port(domain_id=0) == 37414


def test_free_udp_port_gives_up_with_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(hil, "_kernel_udp_port", lambda host: 37414)
    with pytest.raises(RuntimeError, match="outside domain 120's DDS ports"):
        hil.free_udp_port(domain_id=120)


def test_free_udp_port_is_bindable() -> None:
    import socket

    port = hil.free_udp_port(domain_id=120)
    assert port not in dds_ports(120)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))
