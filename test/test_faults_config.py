"""Bad configuration for every node and for jem_sim: exit 2 and one line naming the problem.

Parametrised over the six nodes (wrong type, out of range, wrong length, unknown
key, missing params file) and over the two nodes that load the arm model (a URDF
that does not parse, one that lacks the joints). The plant's full table of
cases is in test_params.py, the controller's in test_controller_node.py,
jem_sim's scenario and option checks in test_sim_runner.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from helpers import PARAMS_DIR, run_cli

pytestmark = pytest.mark.ros

# node -> (a parameter and a value of the wrong type, out of range, of the wrong length)
CASES = {
    "jem_plant": [("dt", "fast", "dt"), ("dt", 2.0, "out of range"), ("stiffness", [1.0], "")],
    "jem_controller": [
        ("law", 3, "law"),
        ("state_timeout_ms", -1.0, "state_timeout_ms"),
        ("gains.K_p", [1.0, 2.0], "K_p"),
    ],
    "jem_recorder": [("chunk_size", "big", "chunk_size"), ("flush_period_s", -1.0, "")],
    "jem_replay": [("rate", "fast", "rate"), ("rate", -2.0, "rate")],
    "jem_hil_bridge": [("port", "x", "port"), ("port", 70000, "port")],
    "jem_hil_target": [("dt", "x", "dt"), ("stiffness", [1.0, 2.0], "stiffness")],
}
BAD_VALUES = [
    (node, name, value, words) for node, cases in CASES.items() for name, value, words in cases
]


def _nested(name: str, value: object) -> dict:
    head, _, rest = name.partition(".")
    return {head: _nested(rest, value)} if rest else {head: value}


def _one_line(stderr: str, node: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr and lines[0].startswith(f"{node}: "), stderr
    return lines[0]


@pytest.mark.parametrize(
    ("node", "name", "value", "words"),
    BAD_VALUES,
    ids=[f"{n}-{p}-{v!r}" for n, p, v, _ in BAD_VALUES],
)
def test_bad_value_exits_2_naming_the_parameter(tmp_path, node, name, value, words) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": _nested(name, value)}}))
    res = run_cli(node, "--ros-args", "--params-file", str(path), timeout=30)
    assert res.returncode == 2, res.stderr
    line = _one_line(res.stderr, node)
    assert f"'{name}'" in line and words in line, line


@pytest.mark.parametrize("node", sorted(CASES))
def test_unknown_key_and_missing_file_exit_2(tmp_path: Path, node: str) -> None:
    path = tmp_path / "typo.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": {"no_such_param": 1.0}}}))
    res = run_cli(node, "--ros-args", "--params-file", str(path), timeout=30)
    assert res.returncode == 2, res.stderr
    assert "unknown parameter 'no_such_param'" in _one_line(res.stderr, node)
    res = run_cli(node, "--ros-args", "--params-file", str(tmp_path / "nope.yaml"), timeout=30)
    assert res.returncode == 2, res.stderr
    assert "no such file" in _one_line(res.stderr, node)


URDFS = {
    "unparsable": ('<robot name="arm"><link name=', "does not parse"),
    "no joints": ('<robot name="arm"><link name="base"/></robot>', "joint 'j1' is missing"),
}


@pytest.mark.parametrize("node", ["jem_plant", "jem_controller"])
@pytest.mark.parametrize("kind", sorted(URDFS))
def test_bad_urdf_exits_2_with_one_line(tmp_path: Path, node: str, kind: str) -> None:
    text, words = URDFS[kind]
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text)
    res = run_cli(node, "--ros-args", "-p", f"urdf_path:={urdf}", timeout=30)
    assert res.returncode == 2, res.stderr
    line = _one_line(res.stderr, node)
    assert "'urdf_path'" in line and words in line, line


def test_jem_sim_unknown_scenario_key_and_bad_urdf(tmp_path: Path) -> None:
    doc = yaml.safe_load((PARAMS_DIR / "scenarios" / "sim2.yaml").read_text())
    out = str(tmp_path / "out")
    bad = tmp_path / "typo.yaml"
    doc["jem_controller"]["ros__parameters"]["gainz"] = {"K_p": [1.0] * 6}
    bad.write_text(yaml.safe_dump(doc))
    res = run_cli("jem_sim", "run", str(bad), "--out", out, timeout=60)
    assert res.returncode == 2, res.stderr
    assert "gainz" in _one_line(res.stderr, "jem_sim")
    del doc["jem_controller"]["ros__parameters"]["gainz"]
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(URDFS["no joints"][0])
    doc["jem_plant"]["ros__parameters"]["urdf_path"] = str(urdf)
    bad.write_text(yaml.safe_dump(doc))
    res = run_cli("jem_sim", "run", str(bad), "--out", out, "--offline", timeout=60)
    assert res.returncode == 2, res.stderr
    assert "joint 'j1' is missing" in _one_line(res.stderr, "jem_sim")
