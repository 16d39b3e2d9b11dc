"""Parameter handling shared by every node of the suite.

Each node lists its parameters once, as a sequence of :class:`ParamSpec`, and
gets from it:

- the ROS declaration (``declare_parameters``): every parameter declared with a
  ``ParameterDescriptor`` (type, description, range), validated for type,
  range, array length, finiteness and choices, so ``ros2 param describe``
  shows the same facts as ``--help``;
- the command line (``node_main``): ``--help`` lists every parameter, the
  ``--params-file`` arguments are checked *before* rclpy starts (rcl would
  otherwise fail inside ``rclpy.init`` with a multi-line log and a traceback),
  and every bad input ends the process with exit code 2 and exactly one line
  on stderr that names the parameter and what is wrong.

Why ``dynamic_typing=True`` in the descriptors: with a statically typed
descriptor rclpy raises ``InvalidParameterTypeException`` for ``dt: 1`` given to
a double, and a YAML list ``[1, 2, 3]`` arrives as INTEGER_ARRAY, not
DOUBLE_ARRAY. Users write both, so the type check is ours: an integer is
accepted for a double (and an integer array for a double array), everything
else of the wrong type is rejected with a clear message. The values are read
once at start-up; changing them at run time is refused by a set-parameters
callback (the nodes are not reconfigurable while running).
"""

from __future__ import annotations

import argparse
import difflib
import math
import os
import re
import signal
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from jem_msgs_py import stop
from jem_msgs_py.cli_errors import (
    ArgumentParser,
    UserError,
    one_line,
    read_text,
    report_internal_error,
)

TYPES = (
    "double",
    "integer",
    "bool",
    "string",
    "double_array",
    "string_array",
    "integer_array",
)

# Parameters rclpy declares on every node by itself; a params file may set them.
ROS_BUILTIN_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})

EXIT_OK = 0
EXIT_FAILURE = 1  # the run itself failed (e.g. a lockstep peer vanished)
EXIT_USAGE = 2  # bad command line or parameters


class ParamError(UserError, ValueError):
    """A parameter or params file is wrong; the message is one line naming it."""


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: name, type, default, meaning, and its constraints.

    ``range`` bounds a scalar (and each element of a numeric array), both ends
    included. ``length`` fixes the length of an array. ``choices`` restricts a
    string (or each element of a string array).
    """

    name: str
    type: str
    default: Any
    description: str
    range: tuple[float, float] | None = None
    length: int | None = None
    choices: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ValueError(f"ParamSpec {self.name!r}: unknown type {self.type!r}")
        if self.is_array and len(self.default) == 0:
            # rclpy cannot infer the type of an empty list, and rcl reads `[]` as unset.
            raise ValueError(f"ParamSpec {self.name!r}: an array default must not be empty")
        # The default must pass the spec's own checks: a wrong default is a bug.
        validate_value(self, self.default)

    @property
    def is_array(self) -> bool:
        return self.type.endswith("_array")


def _describe(value: Any) -> str:
    """Short text of an offending value for an error message."""
    if isinstance(value, bool):
        return f"bool {str(value).lower()}"
    if isinstance(value, (int, np.integer)):
        return f"integer {int(value)}"
    if isinstance(value, (float, np.floating)):
        return f"double {float(value)!r}"  # repr of np.float64 would say 'np.float64(nan)'
    if isinstance(value, str):
        return f"string {value!r}"
    if value is None:
        return "no value"
    if isinstance(value, (list, tuple, np.ndarray)):
        text = repr([v.item() if isinstance(v, np.generic) else v for v in value])
        return f"array {text if len(text) <= 60 else text[:57] + '...'}"
    return f"{type(value).__name__} {value!r}"


def _check_scalar_number(spec: ParamSpec, value: Any, integer: bool, where: str) -> float | int:
    """Type, finiteness and range of one number (a scalar or an array element)."""
    kind = "an integer" if integer else "a double"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParamError(f"parameter '{spec.name}'{where}: expected {kind}, got {_describe(value)}")
    if integer and not isinstance(value, (int, np.integer)):
        raise ParamError(f"parameter '{spec.name}'{where}: expected {kind}, got {_describe(value)}")
    number = int(value) if integer else float(value)
    if not integer and not math.isfinite(number):
        raise ParamError(f"parameter '{spec.name}'{where}: must be finite, got {number!r}")
    if spec.range is not None:
        low, high = spec.range
        if not low <= number <= high:
            raise ParamError(
                f"parameter '{spec.name}'{where}: {number!r} is out of range {_range_text(spec)}"
            )
    return number


def _check_string(spec: ParamSpec, value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise ParamError(
            f"parameter '{spec.name}'{where}: expected a string, got {_describe(value)}"
        )
    if spec.choices is not None and value not in spec.choices:
        raise ParamError(
            f"parameter '{spec.name}'{where}: {value!r} is not one of {', '.join(spec.choices)}"
        )
    return value


def validate_value(spec: ParamSpec, value: Any) -> Any:
    """Check ``value`` against ``spec``; return it in its canonical Python type.

    Doubles come back as ``float`` (an integer is accepted), integers as ``int``,
    numeric arrays as ``np.ndarray`` (float64 for double arrays, int64 for
    integer arrays), string arrays as ``tuple[str, ...]``.

    Raises:
        ParamError: one line naming the parameter and what is wrong.
    """
    if spec.type == "double":
        return _check_scalar_number(spec, value, integer=False, where="")
    if spec.type == "integer":
        return _check_scalar_number(spec, value, integer=True, where="")
    if spec.type == "bool":
        if not isinstance(value, bool):
            raise ParamError(
                f"parameter '{spec.name}': expected a bool (true/false), got {_describe(value)}"
            )
        return value
    if spec.type == "string":
        return _check_string(spec, value, where="")
    # Arrays.
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, np.ndarray)):
        raise ParamError(
            f"parameter '{spec.name}': expected {spec.type.replace('_', ' ')}, "
            f"got {_describe(value)}"
        )
    items = list(value)
    if spec.length is not None and len(items) != spec.length:
        raise ParamError(
            f"parameter '{spec.name}': expected {spec.length} elements, got {len(items)}"
        )
    if spec.type == "string_array":
        return tuple(_check_string(spec, v, where=f"[{i}]") for i, v in enumerate(items))
    integer = spec.type == "integer_array"
    numbers = [
        _check_scalar_number(spec, v, integer=integer, where=f"[{i}]") for i, v in enumerate(items)
    ]
    return np.array(numbers, dtype=np.int64 if integer else np.float64)


def _ros_type(spec: ParamSpec) -> int:
    from rcl_interfaces.msg import ParameterType

    return {
        "double": ParameterType.PARAMETER_DOUBLE,
        "integer": ParameterType.PARAMETER_INTEGER,
        "bool": ParameterType.PARAMETER_BOOL,
        "string": ParameterType.PARAMETER_STRING,
        "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
        "integer_array": ParameterType.PARAMETER_INTEGER_ARRAY,
        "string_array": ParameterType.PARAMETER_STRING_ARRAY,
    }[spec.type]


def _range_text(spec: ParamSpec) -> str:
    """``[low, high]``; integers in full (``2147483647``, not ``2.14748e+09``)."""
    assert spec.range is not None
    if spec.type in ("integer", "integer_array"):
        return f"[{int(spec.range[0])}, {int(spec.range[1])}]"
    return f"[{spec.range[0]:g}, {spec.range[1]:g}]"


def _constraints_text(spec: ParamSpec) -> str:
    parts = []
    if spec.length is not None:
        parts.append(f"length {spec.length}")
    if spec.range is not None:
        parts.append(f"range {_range_text(spec)}")
    if spec.choices is not None:
        parts.append("one of " + ", ".join(spec.choices))
    if spec.type in ("double", "double_array"):
        parts.append("finite")
    return "; ".join(parts)


def descriptor(spec: ParamSpec) -> Any:
    """``rcl_interfaces/ParameterDescriptor`` of ``spec`` (what ``ros2 param describe`` shows)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    desc = ParameterDescriptor(
        name=spec.name,
        description=spec.description,
        additional_constraints=_constraints_text(spec),
        dynamic_typing=True,  # see the module docstring: our own type check
    )
    if spec.range is not None and spec.type in ("double", "double_array"):
        desc.floating_point_range = [
            FloatingPointRange(from_value=float(spec.range[0]), to_value=float(spec.range[1]))
        ]
    if spec.range is not None and spec.type in ("integer", "integer_array"):
        desc.integer_range = [
            IntegerRange(from_value=int(spec.range[0]), to_value=int(spec.range[1]))
        ]
    return desc


def _ros_default(spec: ParamSpec) -> Any:
    """The default in the Python type rclpy maps to the spec's ROS type."""
    if spec.type == "double":
        return float(spec.default)
    if spec.type == "integer":
        return int(spec.default)
    if spec.type == "double_array":
        return [float(v) for v in spec.default]
    if spec.type == "integer_array":
        return [int(v) for v in spec.default]
    if spec.type == "string_array":
        return [str(v) for v in spec.default]
    return spec.default


def declare_parameters(node: Any, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node``, validate the values, return ``name -> value``.

    Values are canonical (see :func:`validate_value`); arrays are ``np.ndarray``
    float64. A value that needed a type change (integer for a double) is set
    back on the node in the declared type, so ``ros2 param get`` shows it as a
    double. After this call the declared parameters are read-only.

    Raises:
        ParamError: the first invalid parameter, one line.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    values: dict[str, Any] = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, _ros_default(spec), descriptor(spec))
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            # rclpy applied the descriptor's range and refused the value without
            # keeping it. A refused declaration stores nothing, so declare again
            # without the range to read the value, and report it in our words.
            bare = descriptor(spec)
            bare.floating_point_range = []
            bare.integer_range = []
            raw = node.declare_parameter(spec.name, _ros_default(spec), bare).value
            validate_value(spec, raw)  # raises the precise ParamError
            raise ParamError(f"parameter '{spec.name}': {exc}") from None
        raw = param.value
        if param.type_ == Parameter.Type.NOT_SET:
            raise ParamError(f"parameter '{spec.name}': has no value (empty or null)")
        value = validate_value(spec, raw)
        values[spec.name] = value
        if param.type_.value != _ros_type(spec):
            # e.g. `dt: 1` arrived as INTEGER; store it as the declared DOUBLE.
            node.set_parameters([Parameter(spec.name, value=_to_ros(spec, value))])

    frozen = {spec.name for spec in specs}

    def _refuse_changes(params: list[Any]) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            if p.name in frozen and p.name in values:
                return SetParametersResult(
                    successful=False,
                    reason=f"parameter '{p.name}' is read at start-up; restart to change it",
                )
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(_refuse_changes)
    return values


def _to_ros(spec: ParamSpec, value: Any) -> Any:
    if spec.type == "double_array":
        return [float(v) for v in value]
    if spec.type == "integer_array":
        return [int(v) for v in value]
    if spec.type == "string_array":
        return list(value)
    return value


# --------------------------------------------------------------------------------------
# Params files: checked before rclpy starts.


def _flatten(section: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested YAML maps become dotted parameter names, as rcl does."""
    flat: dict[str, Any] = {}
    for key, value in section.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, prefix=name + "."))
        else:
            flat[name] = value
    return flat


def _node_key_matches(key: str, node_fqn: str) -> bool:
    """Whether a top-level params-file key applies to the node ``node_fqn``.

    rcl accepts ``node``, ``/ns/node`` and the wildcards ``/**`` (any number of
    name tokens) and ``*`` (one token). A key without a leading slash is
    relative, matching the node name in any namespace.
    """
    key = str(key)
    if not key.startswith("/"):
        key = "/**/" + key
    pattern = ""
    for token in key.strip("/").split("/"):
        if token == "**":
            pattern += r"(/[^/]+)*"
        else:
            pattern += "/" + re.escape(token).replace(r"\*", "[^/]+")
    return re.fullmatch(pattern, node_fqn) is not None


def check_params_file(
    path: str, node_name: str, specs: Sequence[ParamSpec], namespace: str = "/"
) -> None:
    """Check one ``--params-file`` for the node ``node_name`` before rcl reads it.

    Catches what rcl would turn into an init failure (missing file, YAML
    syntax, mixed-type or nested arrays) and what rcl would silently accept but
    is surely a mistake (an unknown key, a null value, no section for this
    node). Types and ranges are checked later, at declaration, so that ``-p``
    overrides go through the same checks.

    Raises:
        ParamError: one line naming the file and the key.
    """
    import yaml

    if not os.path.isfile(path):
        raise ParamError(f"params file '{path}': no such file")
    try:
        text = read_text(path, "params file")
    except UserError as exc:
        raise ParamError(str(exc)) from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ParamError(f"params file '{path}': bad YAML{where}: {problem}") from None
    if not isinstance(doc, Mapping):
        raise ParamError(
            f"params file '{path}': expected '<node_name>: ros__parameters: ...' at the top level"
        )
    fqn = namespace.rstrip("/") + "/" + node_name
    known = {spec.name: spec for spec in specs}
    matched = False
    for key, section in doc.items():
        if not _node_key_matches(key, fqn):
            _check_near_miss(path, str(key), node_name)
            continue
        matched = True
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ParamError(f"params file '{path}': section '{key}' has no 'ros__parameters' map")
        extra = [k for k in section if k != "ros__parameters"]
        if extra:
            raise ParamError(
                f"params file '{path}': section '{key}' has '{extra[0]}' beside 'ros__parameters'"
            )
        params = section["ros__parameters"]
        if params is None:
            continue
        if not isinstance(params, Mapping):
            raise ParamError(f"params file '{path}': '{key}.ros__parameters' is not a map")
        for name, value in _flatten(params).items():
            if name not in known and name not in ROS_BUILTIN_PARAMETERS:
                raise ParamError(
                    f"params file '{path}': unknown parameter '{name}' for node '{node_name}'"
                )
            _check_yaml_value(path, name, value)
    if not matched:
        keys = ", ".join(str(k) for k in doc) or "none"
        raise ParamError(
            f"params file '{path}': no section for node '{node_name}' (top-level keys: {keys})"
        )


def _check_near_miss(path: str, key: str, node_name: str) -> None:
    """A section one typo away from ``node_name`` (``jem_recordr``) would be ignored silently.

    Sections of the suite's other nodes are fine (one file may serve several
    nodes); a key that is none of them but close to this node's name is refused.
    """
    from jem_msgs_py import topics

    last = key.rstrip("/").rsplit("/", 1)[-1]
    if last in topics.NODE_NAMES or "*" in last:
        return
    if difflib.get_close_matches(last, [node_name], n=1, cutoff=0.8):
        raise ParamError(
            f"params file '{path}': section '{key}' is not a node of the suite "
            f"(did you mean '{node_name}'?)"
        )


def _check_yaml_value(path: str, name: str, value: Any) -> None:
    """What rcl's YAML parser refuses or mangles, named before it gets there."""
    if value is None:
        raise ParamError(f"parameter '{name}' in '{path}': has no value (null)")
    if isinstance(value, list):
        if any(isinstance(v, (list, Mapping)) for v in value):
            raise ParamError(f"parameter '{name}' in '{path}': nested arrays are not supported")
        if any(v is None for v in value):
            raise ParamError(f"parameter '{name}' in '{path}': array has a null element")
        kinds = {type(v) for v in value}
        if kinds == {int, float}:
            raise ParamError(
                f"parameter '{name}' in '{path}': array mixes integers and doubles "
                "(write every element as a double, e.g. 1.0)"
            )
        if len(kinds) > 1:
            raise ParamError(f"parameter '{name}' in '{path}': array mixes element types")


# --------------------------------------------------------------------------------------
# The common main().


def _split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[list[str]]]:
    """Split ``argv`` (without the program name) into user args and ``--ros-args`` blocks."""
    user: list[str] = []
    blocks: list[list[str]] = []
    i = 0
    while i < len(argv):
        if argv[i] == "--ros-args":
            block = []
            i += 1
            while i < len(argv) and argv[i] not in ("--", "--ros-args"):
                block.append(argv[i])
                i += 1
            if i < len(argv) and argv[i] == "--":
                i += 1
            blocks.append(block)
            continue
        user.append(argv[i])
        i += 1
    return user, blocks


def _ros_block_facts(
    blocks: Sequence[Sequence[str]], node_name: str
) -> tuple[list[str], str, str | None]:
    """Params files, the (possibly remapped) node name and namespace from ``--ros-args``."""
    files: list[str] = []
    name, namespace = node_name, None  # None: not remapped
    for block in blocks:
        for j, arg in enumerate(block):
            if arg == "--params-file":
                if j + 1 >= len(block):
                    raise ParamError("--params-file needs a file name")
                files.append(block[j + 1])
            elif arg in ("-r", "--remap") and j + 1 < len(block):
                rule = block[j + 1]
                for prefix in ("__node:=", "__name:="):
                    if rule.startswith(prefix):
                        name = rule[len(prefix) :]
                if rule.startswith("__ns:="):
                    namespace = rule[len("__ns:=") :] or "/"
    return files, name, namespace


def format_parameter_table(specs: Sequence[ParamSpec]) -> str:
    """Plain-text list of the parameters (for ``--help``)."""
    lines = []
    for spec in specs:
        default = spec.default
        if isinstance(default, (list, tuple, np.ndarray)):
            default = (
                "[" + ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in default) + "]"
            )
        elif isinstance(default, str):
            default = repr(default)
        elif isinstance(default, bool):
            default = str(default).lower()
        constraints = _constraints_text(spec)
        lines.append(f"  {spec.name} ({spec.type}, default {default})")
        lines.append(f"      {spec.description}" + (f" [{constraints}]" if constraints else ""))
    return "\n".join(lines)


def format_parameter_markdown(specs: Sequence[ParamSpec]) -> str:
    """Markdown table of the parameters (for docs/interfaces.md)."""
    rows = ["| name | type | default | constraints | description |", "|---|---|---|---|---|"]
    for spec in specs:
        default = spec.default
        if isinstance(default, (list, tuple, np.ndarray)):
            default = (
                "[" + ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in default) + "]"
            )
        elif isinstance(default, str):
            default = f'"{default}"'
        elif isinstance(default, bool):
            default = str(default).lower()
        desc = spec.description.replace("|", "\\|")
        rows.append(
            f"| `{spec.name}` | {spec.type} | `{default}` | {_constraints_text(spec)} | {desc} |"
        )
    return "\n".join(rows)


def _node_relative_copies(
    args: list[str], files: Sequence[str], node_name: str, tmpdir: str
) -> list[str]:
    """``args`` with each params file that has a bare ``<node_name>:`` key replaced by a copy.

    rcl reads a top-level key without a leading slash as an absolute name
    (``jem_plant`` = ``/jem_plant``), so it would not reach the node in its
    namespace (``/jem/jem_plant``). The suite's params files use the plain
    ``<node_name>: ros__parameters:`` layout, meaning "this node, in whatever
    namespace it runs"; the copy spells that as ``/**/<node_name>``.
    """
    import yaml

    out = list(args)
    for n, path in enumerate(files):
        doc = yaml.safe_load(read_text(path, "params file"))  # checked before: UTF-8, a map
        if node_name not in doc:
            continue
        fixed = {(f"/**/{k}" if k == node_name else k): v for k, v in doc.items()}
        copy = os.path.join(tmpdir, f"{n}_{os.path.basename(path)}")
        with open(copy, "w", encoding="utf-8") as fh:
            yaml.safe_dump(fixed, fh, default_flow_style=None, sort_keys=False)
        for i in range(len(out) - 1):
            if out[i] == "--params-file" and out[i + 1] == path:
                out[i + 1] = copy
                break
    return out


def node_main(
    node_name: str,
    specs: Sequence[ParamSpec],
    description: str,
    run: Callable[[argparse.Namespace | None, list[str]], int],
    argv: Sequence[str] | None = None,
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
    namespace: str = "/jem",
) -> int:
    """The common ``main()`` of every node; returns the process exit code.

    1. ``--help`` (before ``--ros-args``) prints ``description``, the usage and
       every parameter with type, default, constraints and meaning; exit 0.
    2. Every ``--ros-args --params-file F`` is checked by
       :func:`check_params_file` before rclpy starts. A bare ``<node_name>:``
       section applies to the node in any namespace (see
       :func:`_node_relative_copies`); ``namespace`` is the node's default
       namespace (``-r __ns:=...`` overrides it).
    3. ``rclpy.init(args=argv)`` without rclpy's signal handlers: SIGINT and
       SIGTERM set the flag of :mod:`jem_msgs_py.stop`, which the node's loops
       poll (``stop.running(context)``); the context is shut down after ``run``
       returns, so the node's last log lines still reach ``/rosout``.
    4. ``run(options, argv)``: ``options`` is the ``argparse.Namespace`` of the
       arguments before ``--ros-args`` (``None`` when ``add_arguments`` is not
       given and there are none), ``argv`` the full argument list given to
       ``rclpy.init``. ``run`` creates its node with ``node_name``, calls
       :func:`declare_parameters` and spins; its return value is the exit code.
    5. ``ParamError`` (any :class:`~jem_msgs_py.cli_errors.UserError`) anywhere
       -> one line on stderr, exit 2. SIGINT/SIGTERM (``KeyboardInterrupt``,
       ``ExternalShutdownException``) -> exit 0. Any other exception -> one line
       and the trace in a log file (:mod:`jem_msgs_py.cli_errors`), exit 1.
       rclpy is shut down in every case.
    """
    args = list(sys.argv if argv is None else argv)
    prog = os.path.basename(args[0]) if args else node_name
    user_args, blocks = _split_ros_args(args[1:])
    parser = ArgumentParser(
        prog=prog,
        description=description,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        usage=f"{prog} [options] [--ros-args --params-file FILE [-p NAME:=VALUE ...]]",
        epilog=(
            f"parameters (node '{node_name}'; set them in a params file under "
            f"'{node_name}: ros__parameters:' or with -p NAME:=VALUE):\n"
            + format_parameter_table(specs)
            + "\n\nexit codes: 0 done or stopped by SIGINT/SIGTERM, 1 run failed, "
            "2 bad parameters or params file"
        ),
    )
    if add_arguments is not None:
        add_arguments(parser)
    try:
        options = parser.parse_args(user_args)
    except SystemExit as exc:  # --help (0) or a usage error (2, already printed)
        return int(exc.code or 0)
    if add_arguments is None:
        options = None
    try:
        files, name, ns = _ros_block_facts(blocks, node_name)
        for path in files:
            check_params_file(path, name, specs, namespace if ns is None else ns)
    except ParamError as exc:
        print(f"{prog}: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE

    import tempfile

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    with tempfile.TemporaryDirectory(prefix=f"{node_name}_params_") as tmpdir:
        ros_args = _node_relative_copies(args, files, name, tmpdir)
        try:
            # Our handlers, not rclpy's: the context stays up until the node is done.
            rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:  # rcl rejected the ROS arguments
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"{prog}: bad --ros-args: {first}", file=sys.stderr)
            return EXIT_USAGE
        stop.install()
        try:
            return int(run(options, ros_args))
        except UserError as exc:
            print(f"{prog}: {one_line(exc)}", file=sys.stderr)
            return exc.exit_code
        except (KeyboardInterrupt, ExternalShutdownException):
            return EXIT_OK
        except Exception as exc:
            # The context was shut down from outside (another part of the process, or a
            # run that installs rclpy's handlers) while rclpy was inside a call on one of
            # its entities (e.g. taking a message): rclpy raises from that call. Anything
            # raised while the context is still up is a real error: one line here, the
            # trace in a log file.
            if not rclpy.ok():
                return EXIT_OK
            return report_internal_error(prog, exc)
        finally:
            _teardown(rclpy)


def _teardown(rclpy: Any) -> None:
    """Shut rclpy down with SIGINT ignored, whatever KeyboardInterrupt is still pending.

    A second signal raises KeyboardInterrupt (:mod:`jem_msgs_py.stop`) at the next
    bytecode the main thread runs, possibly after ``run`` returned, in this teardown.
    Raised there it escaped as a traceback and the process died of SIGINT (exit -2),
    so a node stopped by ``jem_sim`` after a completed run looked failed. The run is
    over: every further SIGINT is moot.
    """
    for _ in range(100):  # each pass can only be interrupted by one more signal
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            rclpy.try_shutdown()
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            return
        except KeyboardInterrupt:
            continue


def load_model_parameter(urdf_path: str, node: str | None = None) -> Any:
    """The model a node's ``urdf_path`` parameter names: a file or a ``package://`` URI
    (empty: the default model).

    Raises:
        ParamError: the file is unusable; a bad model is bad configuration (exit 2,
            one line naming the parameter, and ``node`` when given).
    """
    from jem_description.model import ModelError, load_model  # pinocchio: only when used

    try:
        return load_model(urdf_path or None)
    except ModelError as exc:
        where = f" of {node}" if node else ""
        raise ParamError(f"parameter 'urdf_path'{where}: {exc}") from None
