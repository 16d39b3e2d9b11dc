"""One sample of a sweep: a scenario with overrides and model errors, run offline, one row.

A sample description is a plain dict (JSON-able, so it travels to any worker and into
the table):

- ``id`` (str): unique within a sweep; the key of resumption;
- ``scenario`` (str): path of the base scenario file;
- ``plant``, ``controller`` (dict, optional): parameters of the ``jem_plant`` and
  ``jem_controller`` sections, dotted names (``gains.K_p``), replacing the scenario's;
- ``plant_model``, ``controller_model`` (dict, optional): ``{"mass": [...], "inertia":
  [...]}``, relative errors of the 12 links' masses and rotational inertias (about the
  CoM, CoM kept): link i gets ``m (1 + e_i)``. ``plant_model`` changes the simulated arm,
  ``controller_model`` only the pin.Model the controller computes with: a computed-torque
  law that believes other inertias than the arm has. Without ``controller_model`` the
  controller uses the nominal model (also when the plant's is perturbed);
- ``end_time`` (float, optional): replaces the plant's ``end_time`` [s];
- ``bag`` (str, optional): write the run's bag (and its ``summary.json``) to this folder;
  without it the run writes no file (:class:`jem_bringup.runner.summary.SummarySink`);
- ``values`` (dict, optional): the sampled values, copied into the row.

The row (:func:`run_sample`) holds every ``summary.json`` field, ``id``, ``outcome``
(``completed``, ``diverged``, ``failed``: the plant would refuse an effort, or the run
ended early; ``error``: the sample raised, ``reason`` says what), the sampled values as
``x.<name>`` columns and ``bag`` (folder or "").
"""

from __future__ import annotations

import copy
import math
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

N_LINKS = 12
MODEL_ERROR_KEYS = ("mass", "inertia")
SAMPLE_KEYS = frozenset(
    {"id", "scenario", "plant", "controller", "plant_model", "controller_model", "end_time"}
    | {"bag", "values"}
)


def perturbed_model(model: Any, errors: Mapping[str, Sequence[float]] | None) -> Any:
    """A copy of ``model`` whose link i has mass ``m_i (1 + mass[i])`` and rotational
    inertia about its CoM ``I_i (1 + inertia[i])`` (CoM unchanged); ``model`` if no error.

    Raises:
        ValueError: an unknown key, a length other than 12, or a non-positive result.
    """
    import pinocchio as pin

    if not errors:
        return model
    unknown = set(errors) - set(MODEL_ERROR_KEYS)
    if unknown:
        raise ValueError(f"model error: unknown key {sorted(unknown)[0]!r} (mass, inertia)")
    scale = {}
    for key in MODEL_ERROR_KEYS:
        e = np.asarray(errors.get(key, np.zeros(N_LINKS)), dtype=float).reshape(-1)
        if e.size != N_LINKS:
            raise ValueError(f"model error {key}: {e.size} values, expected {N_LINKS}")
        if not np.all(np.isfinite(e)) or np.any(e <= -1.0):
            raise ValueError(f"model error {key}: relative errors must be finite and > -1")
        scale[key] = 1.0 + e
    out = model.copy()
    for i in range(N_LINKS):
        jid = i + 1  # joint i + 1 carries link i + 1 (joint 0 is the universe)
        inertia = out.inertias[jid]
        out.inertias[jid] = pin.Inertia(
            float(inertia.mass * scale["mass"][i]),
            np.array(inertia.lever),
            np.array(inertia.inertia) * scale["inertia"][i],
        )
    return out


def _set_dotted(section: dict[str, Any], name: str, value: Any) -> None:
    """Set ``a.b.c`` in a nested params section (replacing a flat or a nested entry)."""
    section.pop(name, None)
    parts = name.split(".")
    node = section
    for part in parts[:-1]:
        child = node.get(part)
        if not isinstance(child, dict):
            child = {}
            node[part] = child
        node = child
    node[parts[-1]] = value


def sample_scenario(sample: Mapping[str, Any]) -> Any:
    """The sample's :class:`~jem_bringup.runner.scenario.Scenario`: the base file with the
    sample's plant and controller parameters set."""
    from dataclasses import replace

    from jem_bringup.runner.scenario import load_scenario
    from jem_msgs_py.topics import CONTROLLER_NODE, PLANT_NODE

    base = load_scenario(sample["scenario"])
    sections = copy.deepcopy(base.sections)
    for node, key in ((PLANT_NODE, "plant"), (CONTROLLER_NODE, "controller")):
        for name, value in (sample.get(key) or {}).items():
            _set_dotted(sections[node], name, value)
    return replace(base, sections=sections)


def _json_value(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


def run_sample(
    sample: Mapping[str, Any],
    measures: Callable[[Any], Mapping[str, Any]] | None = None,
) -> dict[str, Any]:
    """Run one sample offline and return its row; never raises for a bad sample.

    An exception of the run (a parameter the node refuses, a model error out of range, a
    controller that raises) becomes ``outcome = "error"`` with the message in ``reason``.
    ``measures(samples)``: extra row fields from the run's
    :class:`~jem_bringup.runner.summary.Samples` (what a study needs beyond the summary,
    e.g. the status trace); its fields are added to the row.
    """
    t0 = time.monotonic()
    row: dict[str, Any] = {"id": str(sample.get("id", "")), "bag": ""}
    try:
        row.update(_run(sample, measures))
    except Exception as exc:  # a sample's failure is its outcome, not the sweep's
        last = traceback.extract_tb(exc.__traceback__)[-1:] or None
        where = f" ({Path(last[0].filename).name}:{last[0].lineno})" if last else ""
        text = str(exc).splitlines()[0] if str(exc) else ""
        row.update(
            scenario=Path(str(sample.get("scenario", ""))).stem,
            outcome="error",
            completed=False,
            reason=f"{type(exc).__name__}: {text}{where}",
            wall_s=time.monotonic() - t0,
        )
    for name, value in (sample.get("values") or {}).items():
        row[f"x.{name}"] = _json_value(value)
    return row


def _run(
    sample: Mapping[str, Any], measures: Callable[[Any], Mapping[str, Any]] | None = None
) -> dict[str, Any]:
    from jem_bringup.runner import summary as sm
    from jem_bringup.runner.offline import run_offline
    from jem_bringup.runner.plant_setup import PlantSetup, plant_setup, section_values
    from jem_controller.controller_params import build_config, resolve_values
    from jem_dynamics_sim.plant_config import PLANT_SPECS
    from jem_dynamics_sim.plant_config import build_config as plant_config
    from jem_msgs_py.topics import PLANT_NODE

    unknown = set(sample) - SAMPLE_KEYS
    if unknown:
        raise ValueError(f"sample {sample.get('id')!r}: unknown key {sorted(unknown)[0]!r}")
    scenario = sample_scenario(sample)
    config = build_config(resolve_values(scenario.controller))
    setup = plant_setup(scenario.plant, sample.get("end_time"))
    nominal = setup.model
    controller_model = perturbed_model(
        setup.controller_model(scenario.controller), sample.get("controller_model")
    )
    if sample.get("plant_model"):
        model = perturbed_model(nominal, sample["plant_model"])
        values = section_values(PLANT_SPECS, scenario.plant, PLANT_NODE)
        if sample.get("end_time") is not None:
            values["end_time"] = float(sample["end_time"])
        setup = PlantSetup(config=plant_config(values, model), model=model)
    bag = sample.get("bag") or ""
    t0 = time.monotonic()
    if bag:
        bag_dir = Path(bag)
        bag_dir.mkdir(parents=True, exist_ok=True)
        result = run_offline(
            scenario, bag_dir, setup=setup, config=config, controller_model=controller_model
        )
        wall_s = time.monotonic() - t0
        samples = sm.collect_bag(bag_dir)
    else:
        sink = sm.SummarySink()
        result = run_offline(
            scenario, None, setup=setup, config=config, controller_model=controller_model, sink=sink
        )
        wall_s = time.monotonic() - t0
        samples = sink.samples
    summary = sm.summarize(
        samples,
        scenario=scenario.name,
        law=config.law,
        path_length_m=config.path.length_m,
        end_time_s=setup.end_time_s,
        dt_s=setup.dt_s,
        wall_s=wall_s,
        outcome=result.outcome,
        failure=result.message.splitlines()[0] if result.message else "",
    )
    if bag:
        sm.write_summary(Path(bag) / sm.SUMMARY_FILE, summary)
    if summary["completed"]:
        outcome = "completed"
    elif summary["diverged_at"] is not None:
        outcome = "diverged"
    else:
        outcome = "failed"
    if measures is not None:
        summary.update(measures(samples))
    summary = {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v)
        for k, v in summary.items()
    }
    return {**summary, "outcome": outcome, "bag": str(bag)}
