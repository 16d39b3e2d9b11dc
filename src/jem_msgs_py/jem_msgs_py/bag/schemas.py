"""Message definitions and type hashes of ROS 2 message types, as rosbag2 stores them.

rosbag2 (Jazzy, ``rosbag2_cpp`` ``LocalMessageDefinitionSource``) writes one MCAP
schema per type, named ``pkg/msg/Type`` with encoding ``ros2msg``. Its data is
the *complete* definition: the type's ``.msg`` file as installed (comments
kept), then for every dependency, depth first in sorted order and each once::

    <newline>
    ================================================================================   (80 '=')
    MSG: pkg/Type
    <text of pkg/msg/Type.msg>

Dependencies are the non-primitive field types found by the same pattern
rosbag2 uses; a type without a package resolves in the package of the file
that names it. Readers (Foxglove, ``mcap_ros2``) need the dependencies to
decode.

The type hash (``RIHS01_<sha256>``, REP-2011) comes from the type-description
JSON that rosidl installs next to each ``.msg``; it is the hash rmw announces
for the type, so it equals what a live publisher reports. ``share/tf2_msgs`` beside
this module holds the official ``TFMessage.msg`` and its hash (no ``tf2_msgs``
package is installed in a virtual environment); an installed one comes first.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import re
import sys
from pathlib import Path

DELIMITER = "=" * 80
SCHEMA_ENCODING = "ros2msg"

# rosbag2's pattern: the field type at the start of a (non-comment) line.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    [
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
    ]
)
_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$")


class SchemaError(LookupError):
    """A message type's definition could not be found; the message names the type."""


def split_type(type_name: str) -> tuple[str, str]:
    """``"pkg/msg/Type"`` or ``"pkg/Type"`` -> ``("pkg", "Type")``."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise SchemaError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return match.group(1), match.group(3)


def normalize_type(type_name: str) -> str:
    """The canonical ``pkg/msg/Type`` spelling that rosbag2 and rmw use."""
    pkg, name = split_type(type_name)
    return f"{pkg}/msg/{name}"


def _share_candidates(package: str) -> list[Path]:
    roots: list[Path] = []
    # A sourced ROS 2 install: the ament index prefixes, in overlay order.
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            roots.append(Path(prefix))
    # A virtual environment with the message wheels: share/ beside lib/.
    roots.append(Path(sys.prefix))
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/<pkg>/__init__.py -> <prefix>
        roots.append(Path(spec.origin).resolve().parents[4])
    # Last: the definitions this package ships for types without a Python wheel here
    # (tf2_msgs/msg/TFMessage: the bags' /tf, written by our own encoder).
    roots.append(Path(__file__).resolve().parent)
    return [root / "share" / package for root in roots]


@functools.cache
def share_dir(package: str) -> Path:
    """The ``share/<package>`` folder holding ``msg/*.msg`` of an installed package."""
    for candidate in _share_candidates(package):
        if (candidate / "msg").is_dir():
            return candidate
    raise SchemaError(f"no installed share/{package}/msg folder found (is {package} installed?)")


@functools.cache
def msg_text(type_name: str) -> str:
    """The installed ``.msg`` text of ``type_name``, as rosbag2 reads it."""
    pkg, name = split_type(type_name)
    path = share_dir(pkg) / "msg" / f"{name}.msg"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SchemaError(f"no definition of {type_name}: {exc.strerror}") from None


def dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types named in ``text``, sorted (rosbag2 keeps a std::set)."""
    deps: set[str] = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(deps)


@functools.cache
def full_definition(type_name: str) -> str:
    """Complete ``ros2msg`` definition of ``type_name`` with all dependencies (see module doc)."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise SchemaError(f"definition of {type_name} nests too deeply")
        pkg, _ = split_type(name)
        text = msg_text(name)
        for dep in dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                text += f"\n{DELIMITER}\nMSG: {dep}\n" + append(dep, depth - 1)
        return text

    return append(type_name, 50)


@functools.cache
def type_hash(type_name: str) -> str:
    """REP-2011 type hash ``RIHS01_...`` of ``type_name`` from its installed description."""
    pkg, name = split_type(type_name)
    path = share_dir(pkg) / "msg" / f"{name}.json"
    canonical = normalize_type(type_name)
    try:
        description = json.loads(path.read_text(encoding="utf-8"))
        for entry in description["type_hashes"]:
            if entry["type_name"] == canonical:
                return str(entry["hash_string"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SchemaError(f"no type hash for {type_name} in {path.name}: {exc}") from None
    raise SchemaError(f"no type hash for {type_name} in {path.name}")


def format_type_hash(version: int, value: bytes) -> str:
    """rmw's ``rosidl_type_hash_t`` as its string form ``RIHS01_<hex>`` ('' when unset)."""
    if version <= 0:
        return ""
    return f"RIHS{version:02d}_{bytes(value).hex()}"


def message_class(type_name: str) -> type:
    """The generated Python class of ``type_name`` (``pkg.msg.Type``)."""
    pkg, name = split_type(type_name)
    try:
        module = importlib.import_module(f"{pkg}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise SchemaError(f"message type {type_name} is not installed") from None


def type_name_of(msg_or_class: object) -> str:
    """``pkg/msg/Type`` of a generated message instance or class."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    pkg = cls.__module__.split(".")[0]
    return f"{pkg}/msg/{cls.__name__}"
