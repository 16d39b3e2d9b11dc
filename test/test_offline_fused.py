"""The offline runner's fused C++ loop writes the bag of its per-step loop, byte for byte.

Each scenario runs both ways (``run_offline(..., fused=False)`` and ``fused=True``) and the
two MCAP files are read front to back: every message record (topic, log time, publish time,
sequence, payload) in file order, the ``metadata.yaml`` text and the runs' results must be
equal. The scenarios cover a completed run, an mcc switch (mode messages), a divergence
(diagnostics, no effort on the last step) and an effort the plant would refuse.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import PARAMS_DIR

from jem_bringup.runner import chunk_messages, offline
from jem_bringup.runner.offline import fused_loop_possible, run_offline
from jem_bringup.runner.plant_setup import plant_setup
from jem_bringup.runner.scenario import Scenario, load_scenario
from jem_controller.controller_params import build_config, resolve_values
from jem_msgs_py import topics
from jem_msgs_py.bag import scan

SCENARIOS = PARAMS_DIR / "scenarios"


def _records(bag: Path) -> list[tuple[str, int, int, int, bytes]]:
    messages: list[Any] = []
    found = scan(bag, on_message=messages.append)
    assert found.complete and found.error is None
    names = {cid: channel.topic for cid, channel in found.channels.items()}
    return [
        (names[m.channel_id], m.log_time, m.publish_time, m.sequence, bytes(m.data))
        for m in messages
    ]


def _both_ways(
    scenario: Scenario, end_time_s: float, tmp_path: Path
) -> tuple[dict[str, Any], dict[str, Any]]:
    setup = plant_setup(scenario.plant, end_time_s)
    config = build_config(resolve_values(scenario.controller))
    runs = {}
    for fused in (False, True):
        bag = tmp_path / ("fused" if fused else "per_step") / "run"
        result = run_offline(scenario, bag, setup=setup, config=config, fused=fused)
        runs[fused] = {
            "result": result,
            "records": _records(bag),
            "metadata": (bag / "metadata.yaml").read_text(),
        }
    return runs[False], runs[True]


def _assert_same(per_step: dict[str, Any], fused: dict[str, Any]) -> None:
    a, b = per_step["records"], fused["records"]
    assert len(a) == len(b)
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        assert x == y, (i, x[:4], y[:4])
    assert per_step["metadata"] == fused["metadata"]
    assert per_step["result"] == fused["result"]


def _with_plant(name: str, **plant: Any) -> Scenario:
    scenario = load_scenario(SCENARIOS / name)
    sections = copy.deepcopy(scenario.sections)
    sections["jem_plant"].update(plant)
    return Scenario(name=scenario.name, path=scenario.path, sections=sections)


def _topic_count(records: list[tuple], topic: str) -> int:
    return sum(1 for r in records if r[0] == topic)


def test_completed_run_is_the_same_bag(tmp_path: Path) -> None:
    per_step, fused = _both_ways(load_scenario(SCENARIOS / "sim2.yaml"), 2.0, tmp_path)
    _assert_same(per_step, fused)
    assert fused["result"].outcome == "completed" and fused["result"].steps == 2001
    assert _topic_count(fused["records"], topics.resolve(topics.JOINT_STATES)) == 2001


def test_progress_is_called_per_chunk(tmp_path: Path) -> None:
    scenario = load_scenario(SCENARIOS / "sim2.yaml")
    setup = plant_setup(scenario.plant, 2.5)
    config = build_config(resolve_values(scenario.controller))
    seen: list[tuple[float, float]] = []
    run_offline(
        scenario,
        tmp_path / "run",
        setup=setup,
        config=config,
        fused=True,
        progress=lambda t, end: seen.append((t, end)),
    )
    step = offline.CHUNK_STEPS * setup.dt_s
    assert [t for t, _ in seen] == pytest.approx([step - setup.dt_s, 2 * step - setup.dt_s])
    assert all(end == pytest.approx(2.5) for _, end in seen)


def test_mcc_switch_is_the_same_bag(tmp_path: Path) -> None:
    per_step, fused = _both_ways(load_scenario(SCENARIOS / "sim4.yaml"), 8.3, tmp_path)
    _assert_same(per_step, fused)
    modes = [r for r in fused["records"] if r[0] == topics.resolve(topics.MODE)]
    assert len(modes) == 2  # vsc at the start, mcc at t_in = 8 s
    assert modes[1][1] == 8_000_000_000


def test_divergence_is_the_same_bag(tmp_path: Path) -> None:
    per_step, fused = _both_ways(load_scenario(SCENARIOS / "sim1.yaml"), 40.0, tmp_path)
    _assert_same(per_step, fused)
    result = fused["result"]
    assert result.outcome == "diverged"
    records = fused["records"]
    assert _topic_count(records, topics.DIAGNOSTICS) == 1 and records[-1][0] == topics.DIAGNOSTICS
    effort = topics.resolve(topics.EFFORT_COMMAND)
    assert _topic_count(records, effort) == result.steps - 1  # none for the divergent step


def test_refused_effort_is_the_same_bag(tmp_path: Path) -> None:
    scenario = _with_plant("sim2.yaml", torque_limit=[0.5] * 9)
    per_step, fused = _both_ways(scenario, 2.0, tmp_path)
    _assert_same(per_step, fused)
    result = fused["result"]
    assert result.outcome == "failed" and "would reject the effort" in result.message
    assert 1 < result.steps < 2001


def test_the_comparison_sees_one_wrong_stamp(tmp_path: Path, monkeypatch) -> None:
    """The equality above is not vacuous: one stamp off by 1 ns in one chunk is found."""
    real = chunk_messages.stamp_bytes

    def one_wrong(stamps_ns: np.ndarray) -> np.ndarray:
        stamps = np.array(stamps_ns, copy=True)
        stamps[17] += 1  # the header stamps of step 17 (its log time stays right)
        return real(stamps)

    monkeypatch.setattr(chunk_messages, "stamp_bytes", one_wrong)
    per_step, fused = _both_ways(load_scenario(SCENARIOS / "sim2.yaml"), 0.2, tmp_path)
    with pytest.raises(AssertionError):
        _assert_same(per_step, fused)


def test_noisy_sensors_keep_the_per_step_loop(tmp_path: Path) -> None:
    scenario = _with_plant("sim2.yaml", output_noise_rad=1e-6)
    setup = plant_setup(scenario.plant, 0.05)
    config = build_config(resolve_values(scenario.controller))
    plant, sensors = setup.build()
    assert not fused_loop_possible(plant, sensors, config)
    with pytest.raises(ValueError, match="fused loop"):
        run_offline(scenario, tmp_path / "a", setup=setup, config=config, fused=True)
    result = run_offline(scenario, tmp_path / "b", setup=setup, config=config)
    assert result.outcome == "completed" and result.steps == 51


def test_the_controller_after_fused_chunks_is_the_per_step_one(tmp_path: Path, monkeypatch) -> None:
    """Switch events and the last step's quantities of the controller a fused run leaves
    behind are those of a per-step run (the wrapper is kept in step with its C++ core)."""
    from jem_controller import controller as controller_module

    made: list[Any] = []

    class Kept(controller_module.Controller):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(controller_module, "Controller", Kept)
    per_step, fused = _both_ways(load_scenario(SCENARIOS / "sim4.yaml"), 8.1, tmp_path)
    _assert_same(per_step, fused)
    a, b = made
    assert [str(e) for e in a.events] == [str(e) for e in b.events] and len(b.events) == 1
    qa, qb = a.last_quantities, b.last_quantities
    assert np.array_equal(qa.q, qb.q) and np.array_equal(qa.v, qb.v)
    assert np.array_equal(qa.H_Mm, qb.H_Mm)
