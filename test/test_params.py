"""Shared parameter handling: specs, validation, params-file checks, the common main().

The bad-input cases run the real console script ``jem_plant`` as a subprocess
and assert exit code 2 and exactly one stderr line naming the parameter.
"""

from __future__ import annotations

import math
import signal
from pathlib import Path

import numpy as np
import pytest
from helpers import PARAMS_DIR, RosPeer, run_cli

from jem_msgs_py.params import (
    ParamError,
    ParamSpec,
    _node_key_matches,
    check_params_file,
    declare_parameters,
    descriptor,
    node_main,
    validate_value,
)

DT = ParamSpec("dt", "double", 1e-3, "step [s]", range=(1e-5, 0.1))
N = ParamSpec("n", "integer", 2, "count", range=(1, 10))
Q = ParamSpec("q", "double_array", [0.0, 0.0, 0.0], "angles", length=3, range=(-4.0, 4.0))
MODE = ParamSpec("mode", "string", "a", "mode", choices=("a", "b"))
FLAG = ParamSpec("flag", "bool", False, "flag")
NAMES = ParamSpec("names", "string_array", ["x"], "names", choices=("x", "y"))
IDS = ParamSpec("ids", "integer_array", [1, 2], "ids", length=2, range=(0, 5))
SPECS = (DT, N, Q, MODE, FLAG, NAMES, IDS)


# -- validate_value ------------------------------------------------------------------


def test_integer_for_a_double_and_integer_arrays_become_float() -> None:
    assert validate_value(ParamSpec("x", "double", 1.0, "x"), 2) == 2.0
    assert isinstance(validate_value(ParamSpec("x", "double", 1.0, "x"), 2), float)
    out = validate_value(Q, [1, 2, 3])
    assert out.dtype == np.float64 and out.tolist() == [1.0, 2.0, 3.0]
    assert validate_value(IDS, [0, 5]).dtype == np.int64


@pytest.mark.parametrize(
    ("spec", "value", "words"),
    [
        (DT, "fast", "expected a double, got string 'fast'"),
        (DT, True, "expected a double, got bool true"),
        (DT, 0.5, "0.5 is out of range [1e-05, 0.1]"),
        (DT, math.nan, "must be finite"),
        (DT, math.inf, "must be finite"),
        (N, 2.5, "expected an integer, got double 2.5"),
        (N, 11, "11 is out of range [1, 10]"),
        (Q, [1.0, 2.0], "expected 3 elements, got 2"),
        (Q, [1.0, math.nan, 2.0], "'q'[1]: must be finite"),
        (Q, [1.0, 5.0, 2.0], "'q'[1]: 5.0 is out of range"),
        (Q, 1.0, "expected double array"),
        (Q, ["a", "b", "c"], "'q'[0]: expected a double"),
        (MODE, "c", "'c' is not one of a, b"),
        (MODE, 3, "expected a string"),
        (FLAG, 1, "expected a bool"),
        (NAMES, ["x", "z"], "'names'[1]: 'z' is not one of x, y"),
        (IDS, [1, 2.0], "'ids'[1]: expected an integer"),
    ],
)
def test_validation_errors_name_the_parameter(spec, value, words) -> None:
    with pytest.raises(ParamError) as err:
        validate_value(spec, value)
    text = str(err.value)
    assert f"parameter '{spec.name}'" in text and words in text
    assert "\n" not in text


def test_specs_refuse_bad_defaults() -> None:
    with pytest.raises(ParamError):
        ParamSpec("x", "double", 5.0, "x", range=(0.0, 1.0))
    with pytest.raises(ValueError, match="unknown type"):
        ParamSpec("x", "float", 5.0, "x")
    with pytest.raises(ValueError, match="must not be empty"):
        ParamSpec("x", "double_array", [], "x")


def test_descriptor_carries_type_description_and_range() -> None:
    d = descriptor(DT)
    assert d.description == "step [s]" and d.dynamic_typing
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (
        1e-5,
        0.1,
    )
    assert descriptor(N).integer_range[0].to_value == 10
    assert "length 3" in descriptor(Q).additional_constraints


# -- params files ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "fqn", "match"),
    [
        ("jem_plant", "/jem/jem_plant", True),
        ("/jem/jem_plant", "/jem/jem_plant", True),
        ("/**", "/jem/jem_plant", True),
        ("/**/jem_plant", "/jem_plant", True),
        ("/*/jem_plant", "/jem/jem_plant", True),
        ("/other/jem_plant", "/jem/jem_plant", False),
        ("jem_controller", "/jem/jem_plant", False),
    ],
)
def test_node_keys(key, fqn, match) -> None:
    assert _node_key_matches(key, fqn) is match


def _write(tmp_path, text: str):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("node:\n  ros__parameters:\n    dtt: 1.0\n", "unknown parameter 'dtt'"),
        ("node:\n  ros__parameters:\n    dt: [1.0\n", "bad YAML at line"),
        ("node:\n  ros__parameters:\n    q: [1, 2.5, 3]\n", "'q' in"),
        ("node:\n  ros__parameters:\n    q: [[1.0], [2.0]]\n", "nested arrays"),
        ("node:\n  ros__parameters:\n    dt:\n", "'dt' in"),
        ("other:\n  ros__parameters:\n    dt: 1.0\n", "no section for node 'node'"),
        ("node:\n  dt: 1.0\n", "no 'ros__parameters'"),
        ("- 1\n- 2\n", "at the top level"),
    ],
)
def test_params_file_problems(tmp_path, text, words) -> None:
    with pytest.raises(ParamError, match=None) as err:
        check_params_file(_write(tmp_path, text), "node", SPECS, "/jem")
    assert words in str(err.value) and "\n" not in str(err.value)


def test_params_file_accepts_a_good_file_and_other_nodes_sections(tmp_path) -> None:
    text = (
        "node:\n  ros__parameters:\n    dt: 0.002\n    q: [1, 2, 3]\n    use_sim_time: false\n"
        "other:\n  ros__parameters:\n    anything: 1\n"
        "/**:\n  ros__parameters:\n    n: 3\n"
    )
    check_params_file(_write(tmp_path, text), "node", SPECS, "/jem")


def test_missing_params_file(tmp_path) -> None:
    with pytest.raises(ParamError, match="no such file"):
        check_params_file(str(tmp_path / "nope.yaml"), "node", SPECS)


# -- declare_parameters on a real node -----------------------------------------------


def test_declare_parameters_types_ranges_and_read_only(ros_domain: int) -> None:
    from rclpy.parameter import Parameter

    peer = RosPeer(ros_domain, name="params_test")
    try:
        node = peer.node
        values = declare_parameters(node, SPECS)
        assert values["dt"] == 1e-3 and values["n"] == 2 and values["mode"] == "a"
        assert isinstance(values["q"], np.ndarray) and values["q"].dtype == np.float64
        assert values["names"] == ("x",)
        assert node.get_parameter("q").type_ == Parameter.Type.DOUBLE_ARRAY
        assert node.describe_parameter("dt").description == "step [s]"
        result = node.set_parameters([Parameter("dt", value=0.002)])[0]
        assert not result.successful and "restart" in result.reason
        assert node.get_parameter("dt").value == 1e-3
    finally:
        peer.close()


# -- the console script end to end ---------------------------------------------------

BAD_FILES = [
    # (what, params, the words of the message)
    ("wrong type", {"dt": "fast"}, "parameter 'dt': expected a double, got string 'fast'"),
    ("wrong type int", {"substeps": 2.5}, "parameter 'substeps': expected an integer"),
    ("out of range", {"dt": 0.5}, "parameter 'dt': 0.5 is out of range [1e-05, 0.1]"),
    ("out of range int", {"substeps": 0}, "parameter 'substeps': 0 is out of range"),
    ("array length", {"q0_deg": [0.0] * 11}, "parameter 'q0_deg': expected 12 elements, got 11"),
    ("non-finite", {"stiffness": [8000.0, float("nan"), 8000.0]}, "'stiffness'[1]: must be finite"),
    ("infinite", {"end_time": float("inf")}, "parameter 'end_time': must be finite"),
    ("choice", {"mode": "fast"}, "parameter 'mode': 'fast' is not one of lockstep, realtime"),
    ("unknown key", {"stifness": [1.0, 1.0, 1.0]}, "unknown parameter 'stifness'"),
    ("mixed array", {"stiffness": [8000, 8000.5, 8000]}, "parameter 'stiffness' in"),
    ("model file", {"urdf_path": "no/such/model.urdf"}, "parameter 'urdf_path'"),
]


def _one_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


@pytest.mark.ros
@pytest.mark.parametrize(("what", "params", "words"), BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_params_file_exits_2_with_one_line(params_file, what, params, words) -> None:
    path = params_file("jem_plant", params)
    result = run_cli("jem_plant", "--ros-args", "--params-file", str(path), timeout=30)
    assert result.returncode == 2, result.stderr
    line = _one_line(result.stderr)
    assert line.startswith("jem_plant: ") and words in line, line


@pytest.mark.ros
def test_missing_and_unparsable_params_files(tmp_path) -> None:
    result = run_cli("jem_plant", "--ros-args", "--params-file", str(tmp_path / "nope.yaml"))
    assert result.returncode == 2
    assert "no such file" in _one_line(result.stderr)
    bad = tmp_path / "bad.yaml"
    bad.write_text("jem_plant:\n  ros__parameters:\n    dt: [0.001\n")
    result = run_cli("jem_plant", "--ros-args", "--params-file", str(bad))
    assert result.returncode == 2
    assert "bad YAML" in _one_line(result.stderr)


@pytest.mark.ros
def test_command_line_override_is_validated_too() -> None:
    result = run_cli("jem_plant", "--ros-args", "-p", "dt:=2.0")
    assert result.returncode == 2
    assert "parameter 'dt': 2.0 is out of range" in _one_line(result.stderr)


@pytest.mark.ros
def test_node_starts_from_the_shipped_params_and_stops_on_sigint(run_node) -> None:
    node = run_node("jem_plant", "--ros-args", "--params-file", str(PARAMS_DIR / "plant.yaml"))
    assert node.wait_for_output("waiting for an effort_command publisher", timeout=20), (
        node.stderr()
    )
    rc, _ = node.stop(signal.SIGINT, timeout=1.0)  # raises if not gone within 1 s
    assert rc == 0, node.stderr()
    assert "Traceback" not in node.stderr()


@pytest.mark.ros
def test_integer_for_double_in_a_file_starts(run_node, params_file) -> None:
    """Users write `end_time: 5` for a double: accepted. SIGTERM ends the node within 1 s."""
    path = params_file("jem_plant", {"end_time": 5, "dt": 0.001, "stiffness": [8000, 8000, 8000]})
    node = run_node("jem_plant", "--ros-args", "--params-file", str(path))
    assert node.wait_for_output("end time 5 s", timeout=20), node.stderr()
    rc, _ = node.stop(signal.SIGTERM, timeout=1.0)
    assert rc == 0, node.stderr()


def test_node_main_help_lists_every_parameter(capsys) -> None:
    rc = node_main("node", SPECS, "A test node.", lambda options, argv: 0, ["prog", "--help"])
    out = capsys.readouterr().out
    assert rc == 0
    for spec in SPECS:
        assert f"  {spec.name} ({spec.type}, default" in out
    assert "range [1e-05, 0.1]" in out and "one of a, b" in out


def test_interfaces_doc_parameter_tables_are_current() -> None:
    """docs/interfaces.md lists each node's parameters as its ParamSpec list says."""
    import importlib.util

    from helpers import REPO_ROOT

    path = REPO_ROOT / "docs" / "scripts" / "param_tables.py"
    spec = importlib.util.spec_from_file_location("param_tables", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = module.DOC.read_text()
    assert module.render(text) == text, "run docs/scripts/param_tables.py"
    for node in module.SOURCES:
        assert f"<!-- BEGIN params {node} -->" in text


@pytest.mark.ros
def test_bare_node_section_reaches_a_remapped_namespace(run_node, params_file) -> None:
    """`jem_plant:` means this node wherever it runs (rcl alone reads it as /jem_plant)."""
    path = params_file("jem_plant", {"end_time": 7.5})
    node = run_node("jem_plant", "--ros-args", "-r", "__ns:=/elsewhere", "--params-file", str(path))
    assert node.wait_for_output("end time 7.5 s", timeout=20), node.stderr()
    assert "[elsewhere.jem_plant]" in node.stderr()
    rc, _ = node.stop(signal.SIGINT, timeout=1.0)
    assert rc == 0


@pytest.mark.ros
def test_node_main_error_after_a_signal_shutdown_is_a_clean_stop(
    ros_domain: int,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """rclpy raises from a call that a signal's shutdown interrupted: exit 0. The same
    error while the context is still up is a real failure: exit 1, one line, the trace
    in a log file."""
    import rclpy

    def interrupted(_options, _argv) -> int:
        rclpy.shutdown()  # what rclpy's SIGINT handler does
        raise RuntimeError("Unable to convert call argument '0' to Python object")

    def broken(_options, _argv) -> int:
        raise RuntimeError("a real bug")

    assert node_main("jem_test", [], "test", interrupted, argv=["jem_test"]) == 0
    monkeypatch.setenv("JEM_LOG_DIR", str(tmp_path))
    capsys.readouterr()
    assert node_main("jem_test", [], "test", broken, argv=["jem_test"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("jem_test: internal error: RuntimeError: a real bug (trace in ")
    (log,) = tmp_path.glob("jem_test-*.log")
    assert "Traceback" in log.read_text() and "a real bug" in log.read_text()
