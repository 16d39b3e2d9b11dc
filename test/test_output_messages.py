"""OutputMessages (refilled messages) gives the messages output_messages builds.

Compared field for field (message equality) and by the serialised length: the CDR
alignment padding bytes rclpy writes are not initialised, so raw bytes may differ there.
"""

import dataclasses

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from jem_controller.config import ControllerConfig
from jem_controller.controller import Controller
from jem_controller.controller_node import OutputMessages, output_messages
from jem_controller.quantities import default_model, initial_configuration
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams
from jem_msgs_py import topics


def _wire(msgs):
    """(topic, message as it comes off the wire, serialised length) per message."""
    out = []
    for topic, msg in msgs:
        data = serialize_message(msg)
        out.append((topic, deserialize_message(data, type(msg)), len(data)))
    return out


def test_refilled_messages_serialise_like_built_ones_step_after_step():
    model = default_model()
    plant = FlexibleJointPlant(model, PlantParams.from_model(model), initial_configuration())
    ctrl = Controller(model, ControllerConfig(law="vsc"), plant.q)
    outputs = OutputMessages()
    for k in range(5):
        out = ctrl.step(k * 1e-3, plant.q, plant.v)
        stamp_ns = 7_000_000_000 + k * 1_000_000  # seconds and nanoseconds both set
        assert _wire(outputs(stamp_ns, out)) == _wire(output_messages(stamp_ns, out))
        plant.step(out.tau)
    # A diverged step: no effort, DIVERGED set in the status; the next step refills all.
    bad = dataclasses.replace(out, diverged="t=0.004 s: test", tau=np.zeros(9))
    got = _wire(outputs(9_000_000, bad))
    assert got == _wire(output_messages(9_000_000, bad))
    assert topics.EFFORT_COMMAND not in [t for t, *_ in got]
    again = ctrl.step(5e-3, plant.q, plant.v)
    assert _wire(outputs(10_000_000, again)) == _wire(output_messages(10_000_000, again))
