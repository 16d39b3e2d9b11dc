"""The controller's answer on the wire: which answers carry the poses (pose_rate_hz), and
the bytes against the reference messages at every rate."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

from jem_controller.answer_wire import ANSWER_TOPICS, AnswerEncoder, PoseSchedule
from jem_controller.config import ControllerConfig
from jem_controller.controller import Controller
from jem_controller.controller_node import OutputMessages
from jem_controller.controller_params import resolve_values
from jem_controller.quantities import default_model, initial_configuration
from jem_msgs_py import status, topics

MS = 1_000_000


def _due(schedule: PoseSchedule, stamps_ms: list[int]) -> list[int]:
    return [k for k in stamps_ms if schedule.due(7_000 * MS + k * MS)]


def test_schedule_picks_the_first_state_at_each_period() -> None:
    assert _due(PoseSchedule(100.0), list(range(25))) == [0, 10, 20]
    # A controller that skips states (answer_states: latest) still publishes at the rate,
    # never twice in a period, and not on a multiple it skipped over.
    assert _due(PoseSchedule(100.0), [0, 3, 7, 12, 19, 21, 30, 55, 56]) == [0, 12, 21, 30, 55]
    assert _due(PoseSchedule(0.0), [0, 1, 2, 5]) == [0, 1, 2, 5]  # 0: every answer
    assert _due(PoseSchedule(1000.0), [0, 1, 2, 5]) == [0, 1, 2, 5]  # the state rate


def test_default_rate_is_the_documented_one() -> None:
    assert resolve_values({})["pose_rate_hz"] == 100.0


def _steps(n: int) -> list:
    model = default_model()
    q = initial_configuration()
    ctrl = Controller(model, ControllerConfig(law="vsc"), q)
    return [ctrl.step(k * 1e-3, q, np.zeros(12)) for k in range(n)]


@pytest.mark.parametrize("rate_hz", [0.0, 100.0, 250.0])
def test_encoded_answers_are_the_reference_messages_at_the_rate(rate_hz: float) -> None:
    pose_ks = {0.0: list(range(12)), 100.0: [0, 10], 250.0: [0, 4, 8]}[rate_hz]
    encoder, reference = AnswerEncoder(rate_hz), OutputMessages()
    for k, out in enumerate(_steps(12)):
        stamp = 3 * 10**9 + k * MS
        got = encoder.encode(stamp, out)
        every_state = (topics.EFFORT_COMMAND, topics.STATUS)
        want = [(t, m) for t, m in reference(stamp, out) if k in pose_ks or t in every_state]
        assert [t for t, _ in got] == [t for t, _ in want], k
        for (_, data), (_, msg) in zip(got, want, strict=True):
            assert deserialize_message(data, type(msg)) == msg


def test_a_divergent_answer_has_poses_and_status_but_no_effort() -> None:
    out = _steps(3)[-1]
    encoder = AnswerEncoder(100.0)
    assert [t for t, _ in encoder.encode(0, out)] == list(ANSWER_TOPICS)
    assert [t for t, _ in encoder.encode(MS, out)] == [topics.EFFORT_COMMAND, topics.STATUS]
    bad = dataclasses.replace(out, diverged="test", tau=np.full(9, np.nan))
    got = dict(encoder.encode(2 * MS, bad))  # within the period: poses only for divergence
    assert list(got) == [t for t in ANSWER_TOPICS if t != topics.EFFORT_COMMAND]
    row = deserialize_message(got[topics.STATUS], Float64MultiArray)
    assert row.data[status.DIVERGED] == 1.0
