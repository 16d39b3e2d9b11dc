"""Every console script of the suite exists and answers --help with exit 0."""

from __future__ import annotations

import pytest
from helpers import CONSOLE_SCRIPTS, run_cli

NODES_WITH_PARAMETERS = (
    "jem_plant",
    "jem_controller",
    "jem_recorder",
    "jem_replay",
    "jem_hil_bridge",
    "jem_hil_target",
)


@pytest.mark.parametrize("name", CONSOLE_SCRIPTS)
def test_help_exits_0(name: str) -> None:
    result = run_cli(name, "--help", timeout=60)
    assert result.returncode == 0, result.stderr
    assert "usage:" in result.stdout.lower() and name in result.stdout
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("name", NODES_WITH_PARAMETERS)
def test_node_help_lists_parameters(name: str) -> None:
    out = run_cli(name, "--help", timeout=60).stdout
    assert f"parameters (node '{name}'" in out


@pytest.mark.parametrize("name", ["jem_hil_bridge", "jem_hil_target"])
def test_hil_scripts_refuse_a_bad_port_in_one_line(name: str) -> None:
    result = run_cli(name, "--ros-args", "-p", "port:=0", timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"{name}: parameter 'port': 0 is out of range [1, 65535]"
    ]
