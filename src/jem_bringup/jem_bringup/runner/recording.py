"""Topics of a scenario bag, chosen as the recorder chooses them.

The offline runner declares in its bag what ``jem_recorder`` would record in
a ROS-graph run of the same scenario: the wire-contract topics (types and the
publishers' offered QoS, so ``ros2 bag play`` offers the same profiles)
selected by the recorder's ``topics`` and ``exclude_regex`` parameters, read
from the scenario's ``jem_recorder`` section with the recorder's own schema.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from jem_bringup.runner.plant_setup import section_values
from jem_msgs_py import transforms
from jem_msgs_py.recorder_node import SPECS as RECORDER_SPECS
from jem_msgs_py.recorder_node import TopicSelector, bag_transforms, contract_topics
from jem_msgs_py.topics import RECORDER_NODE


def recorded_topics(recorder_section: Mapping[str, Any]) -> dict[str, tuple[str, Any]]:
    """Fully qualified topic -> (type, offered QoS) that the scenario's recorder records.

    Raises:
        ParamError: an unknown or invalid recorder parameter.
    """
    values = section_values(RECORDER_SPECS, recorder_section, RECORDER_NODE)
    selector = TopicSelector(values["topics"], values["exclude_regex"])
    table = {name: spec for name, spec in contract_topics().items() if selector.wants(name)}
    if values["transforms"]:  # written by the recorder itself, whatever it subscribes
        table.update(transforms.bag_topics())
    return table


def recorded_transforms(recorder_section: Mapping[str, Any]) -> transforms.BagTransforms | None:
    """The recorder's ``/tf`` source for the scenario (None: it writes no transforms).

    Raises:
        ParamError: an invalid recorder parameter (``urdf_path``).
    """
    return bag_transforms(section_values(RECORDER_SPECS, recorder_section, RECORDER_NODE))


def declare_topics(writer: Any, table: Mapping[str, tuple[str, Any]]) -> None:
    """``add_topic`` every topic of ``table`` (name -> (type, QoS))."""
    for name, (msg_type, profile) in table.items():
        writer.add_topic(name, msg_type, profile)
