"""A sweep spec (YAML): a base scenario and the parameters to vary, expanded to samples.

::

    scenario: ../scenarios/sim2.yaml   # base scenario, relative to the spec file
    seed: 1301                         # draws are reproducible from it
    samples: 200                       # draws per grid point (default 1)
    end_time: 40.0                     # [s] optional, replaces the plant's end_time
    bags: none                         # none | all | [ids]: which samples write a bag
    vary:
      controller_model.mass: {uniform: [0.0, 0.2], sign: random}
      plant.stiffness: {uniform: [0.0, 0.5], sign: random, relative: true}
      controller.gains.K_p: {values: [[10, 10, 10, 10, 10, 10], [20, 20, 20, 20, 20, 20]]}

Targets (the keys of ``vary``):

- ``plant.<name>``, ``controller.<name>``: a parameter of the ``jem_plant`` or
  ``jem_controller`` node (docs/interfaces.md), set to the value; with ``relative: true``
  to ``base (1 + value)``, with ``offset: true`` to ``base + value`` (base: the scenario's
  value, else the node's default). E.g. ``plant.stiffness`` (K_M), ``plant.damping_macro``
  (D_M), ``plant.q0_deg`` (initial configuration), ``controller.path.length_m``,
  ``controller.path.direction``, ``controller.gains.*``;
- ``plant_model.mass``, ``plant_model.inertia``: relative errors of the 12 links' masses
  and inertias of the simulated arm; ``controller_model.mass``, ``controller_model.inertia``:
  of the controller's own model only (the model error of a computed-torque law).

Values (one of): ``values: [...]`` a grid axis (samples are the product of all axes,
times ``samples`` draws of the distributions); ``uniform: [lo, hi]``, ``normal: [mean,
sd]``, ``choice: [...]`` a distribution. Modifiers: ``per_element: true`` draws every
element of a vector target on its own (else one draw for all); ``sign: random`` gives
each element an independent random sign (the draw is then the error's size, the row's
``x.<target>`` column, with the signs in ``x.<target>.signs``).
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from jem_bringup.sweep.sample import MODEL_ERROR_KEYS, N_LINKS
from jem_msgs_py.cli_errors import UserError, read_text

SPEC_KEYS = ("name", "description", "scenario", "seed", "samples", "end_time", "bags", "vary")
DISTRIBUTIONS = ("values", "uniform", "normal", "choice")
MODIFIERS = ("per_element", "sign", "relative", "offset")
MODEL_TARGETS = ("plant_model", "controller_model")


class SpecError(UserError, ValueError):
    """A sweep spec that cannot run; the message is one line naming the problem."""


@dataclass(frozen=True)
class Axis:
    """One entry of ``vary``."""

    target: str  # plant.<name> | controller.<name> | plant_model.<key> | controller_model.<key>
    kind: str  # values | uniform | normal | choice
    args: list[Any]
    size: int | None  # elements of a vector target, None for a scalar
    per_element: bool = False
    random_sign: bool = False
    mode: str = "set"  # set | relative | offset (model errors: set, the error itself)


@dataclass(frozen=True)
class Spec:
    name: str
    path: Path
    scenario: Path
    seed: int
    samples: int
    end_time: float | None
    bags: str | list[str]
    axes: list[Axis] = field(default_factory=list)


def _fail(path: Path, text: str) -> SpecError:
    return SpecError(f"sweep spec {path}: {text}")


def _number(path: Path, where: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise _fail(path, f"{where}: expected a finite number, got {x!r}")
    return float(x)


def _param_specs() -> dict[str, dict[str, Any]]:
    from jem_controller.controller_params import SPECS as CONTROLLER_SPECS
    from jem_dynamics_sim.plant_config import PLANT_SPECS

    return {
        "plant": {s.name: s for s in PLANT_SPECS},
        "controller": {s.name: s for s in CONTROLLER_SPECS},
    }


def _axis(path: Path, target: str, body: Any, specs: Mapping[str, Mapping[str, Any]]) -> Axis:
    where = f"vary.{target}"
    if not isinstance(body, Mapping):
        raise _fail(path, f"{where}: expected a mapping such as {{uniform: [lo, hi]}}")
    unknown = [k for k in body if k not in DISTRIBUTIONS + MODIFIERS]
    if unknown:
        raise _fail(path, f"{where}: unknown key {unknown[0]!r}")
    kinds = [k for k in DISTRIBUTIONS if k in body]
    if len(kinds) != 1:
        raise _fail(path, f"{where}: needs exactly one of {', '.join(DISTRIBUTIONS)}")
    kind = kinds[0]
    head, _, name = target.partition(".")
    mode = "set"
    if head in MODEL_TARGETS:
        if name not in MODEL_ERROR_KEYS:
            raise _fail(path, f"{where}: {head} takes mass or inertia, not {name!r}")
        size: int | None = N_LINKS
        mode = "set"  # the value is the relative error itself
    elif head in specs:
        spec = specs[head].get(name)
        if spec is None:
            raise _fail(path, f"{where}: jem_{head} has no parameter {name!r}")
        size = spec.length if spec.type == "double_array" else None
        if spec.type == "double_array" and size is None:
            size = len(spec.default)
        if body.get("relative") and body.get("offset"):
            raise _fail(path, f"{where}: relative and offset exclude each other")
        mode = "relative" if body.get("relative") else "offset" if body.get("offset") else "set"
    else:
        raise _fail(
            path,
            f"{where}: unknown target (plant.<param>, controller.<param>, plant_model.<mass|"
            "inertia>, controller_model.<mass|inertia>)",
        )
    args = body[kind]
    if not isinstance(args, list) or not args:
        raise _fail(path, f"{where}.{kind}: expected a non-empty list")
    if kind in ("uniform", "normal"):
        if len(args) != 2:
            raise _fail(
                path, f"{where}.{kind}: expected [{'lo, hi' if kind == 'uniform' else 'mean, sd'}]"
            )
        a, b = (_number(path, f"{where}.{kind}", x) for x in args)
        if kind == "uniform" and b < a:
            raise _fail(path, f"{where}.uniform: hi {b} < lo {a}")
        if kind == "normal" and b < 0:
            raise _fail(path, f"{where}.normal: negative sd {b}")
        args = [a, b]
    per_element = bool(body.get("per_element", False))
    sign = body.get("sign")
    if sign not in (None, "random"):
        raise _fail(path, f"{where}.sign: only 'random' is known, got {sign!r}")
    if (per_element or sign) and size is None:
        raise _fail(path, f"{where}: per_element and sign need a vector parameter")
    if (per_element or sign) and kind in ("values", "choice"):
        raise _fail(path, f"{where}: per_element and sign go with uniform or normal")
    return Axis(target, kind, list(args), size, per_element, sign == "random", mode)


def load_spec(path: str | os.PathLike[str]) -> Spec:
    """Read and check a sweep spec.

    Raises:
        SpecError: one line naming the file and the problem.
    """
    p = Path(path)
    if not p.is_file() and not p.is_dir():
        raise SpecError(f"sweep spec not found: {p}")
    try:
        text = read_text(p, "sweep spec")  # a folder, unreadable, not UTF-8
    except UserError as exc:
        raise SpecError(str(exc)) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise _fail(p, f"not valid YAML{where}") from None
    if not isinstance(data, dict):
        raise _fail(p, "expected a mapping (scenario, seed, samples, vary, ...)")
    unknown = [k for k in data if k not in SPEC_KEYS]
    if unknown:
        raise _fail(p, f"unknown key {unknown[0]!r} (known: {', '.join(SPEC_KEYS)})")
    if "scenario" not in data:
        raise _fail(p, "missing 'scenario' (the base scenario file)")
    scenario = (p.parent / str(data["scenario"])).resolve()
    if not scenario.is_file():
        raise _fail(p, f"scenario file not found: {scenario}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _fail(p, f"seed: expected a non-negative integer, got {seed!r}")
    n = data.get("samples", 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise _fail(p, f"samples: expected a positive integer, got {n!r}")
    end_time = data.get("end_time")
    if end_time is not None:
        end_time = _number(p, "end_time", end_time)
        if end_time <= 0:
            raise _fail(p, f"end_time: must be > 0 s, got {end_time}")
    bags = data.get("bags", "none")
    if not (bags in ("none", "all") or isinstance(bags, list)):
        raise _fail(p, f"bags: none, all or a list of sample ids, got {bags!r}")
    vary = data.get("vary") or {}
    if not isinstance(vary, dict):
        raise _fail(p, "vary: expected a mapping of target: {distribution}")
    specs = _param_specs()
    axes = [_axis(p, str(t), body, specs) for t, body in vary.items()]
    spec = Spec(
        name=str(data.get("name") or p.stem),
        path=p.resolve(),
        scenario=scenario,
        seed=seed,
        samples=n,
        end_time=end_time,
        bags=bags if isinstance(bags, str) else [str(b) for b in bags],
        axes=axes,
    )
    expand(spec)  # every sample's parameters pass the nodes' checks, or one line says why
    return spec


def _base_values(spec: Spec) -> dict[str, dict[str, Any]]:
    from jem_bringup.runner.plant_setup import section_values
    from jem_bringup.runner.scenario import ScenarioError, load_scenario
    from jem_controller.controller_params import resolve_values
    from jem_dynamics_sim.plant_config import PLANT_SPECS
    from jem_msgs_py.params import ParamError
    from jem_msgs_py.topics import PLANT_NODE

    try:
        scenario = load_scenario(spec.scenario)
        return {
            "plant": section_values(PLANT_SPECS, scenario.plant, PLANT_NODE),
            "controller": resolve_values(scenario.controller),
        }
    except (ScenarioError, ParamError) as exc:
        raise _fail(spec.path, str(exc)) from None


def _draw(axis: Axis, rng: np.random.Generator) -> Any:
    n = axis.size if axis.per_element else None
    if axis.kind == "uniform":
        x = rng.uniform(axis.args[0], axis.args[1], size=n)
    elif axis.kind == "normal":
        x = rng.normal(axis.args[0], axis.args[1], size=n)
    else:  # choice
        x = axis.args[int(rng.integers(len(axis.args)))]
    return (
        x.tolist() if isinstance(x, np.ndarray) else (float(x) if isinstance(x, np.floating) else x)
    )


def _applied(axis: Axis, drawn: Any, signs: np.ndarray | None, base: Any) -> Any:
    value = np.asarray(drawn, dtype=float) if axis.size is not None else drawn
    if axis.size is not None:
        value = np.broadcast_to(value, (axis.size,)).astype(float)
        if signs is not None:
            value = value * signs
    if axis.mode == "relative":
        value = np.asarray(base, dtype=float) * (1.0 + np.asarray(value, dtype=float))
    elif axis.mode == "offset":
        value = np.asarray(base, dtype=float) + np.asarray(value, dtype=float)
    if isinstance(value, np.ndarray):
        return float(value) if value.ndim == 0 else value.tolist()
    return value


def expand(spec: Spec, out_dir: str | os.PathLike[str] | None = None) -> list[dict[str, Any]]:
    """The sample descriptions of ``spec`` (see :mod:`jem_bringup.sweep.sample`), ids
    ``00000``, ``00001``, ... in grid-major order; the same spec gives the same list.

    ``out_dir``: where the bags go (``out_dir/bags/<id>``) for the samples ``bags`` names.

    Raises:
        SpecError: a sample whose parameters a node would refuse (one line).
    """
    from jem_bringup.runner.plant_setup import section_values
    from jem_bringup.sweep.sample import sample_scenario
    from jem_controller.controller_params import build_config, resolve_values
    from jem_dynamics_sim.plant_config import PLANT_SPECS
    from jem_msgs_py.params import ParamError
    from jem_msgs_py.topics import PLANT_NODE

    base = _base_values(spec)
    grid = [a for a in spec.axes if a.kind == "values"]
    random_axes = [a for a in spec.axes if a.kind != "values"]
    rng = np.random.default_rng(spec.seed)
    out: list[dict[str, Any]] = []
    for point in itertools.product(*(a.args for a in grid)):
        for _ in range(spec.samples):
            chosen = dict(zip((a.target for a in grid), point, strict=True))
            signs: dict[str, np.ndarray] = {}
            for a in random_axes:
                chosen[a.target] = _draw(a, rng)
                if a.random_sign:
                    signs[a.target] = rng.choice([-1.0, 1.0], size=a.size)
            sample: dict[str, Any] = {"id": f"{len(out):05d}", "scenario": str(spec.scenario)}
            values: dict[str, Any] = {}
            for a in spec.axes:
                head, _, name = a.target.partition(".")
                drawn = chosen[a.target]
                values[a.target] = drawn
                if a.target in signs:
                    values[f"{a.target}.signs"] = signs[a.target].tolist()
                b = base[head].get(name) if head in base else None
                applied = _applied(a, drawn, signs.get(a.target), b)
                sample.setdefault(head, {})[name] = applied
            if spec.end_time is not None:
                sample["end_time"] = spec.end_time
            sample["values"] = values
            if out_dir is not None and (
                spec.bags == "all" or (isinstance(spec.bags, list) and sample["id"] in spec.bags)
            ):
                sample["bag"] = str(Path(out_dir) / "bags" / sample["id"])
            out.append(sample)
    for sample in out:  # the nodes' own checks, before anything runs
        try:
            scenario = sample_scenario(sample)
            build_config(resolve_values(scenario.controller))
            section_values(PLANT_SPECS, scenario.plant, PLANT_NODE)
        except (ParamError, ValueError) as exc:
            raise _fail(spec.path, f"sample {sample['id']}: {str(exc).splitlines()[0]}") from None
    return out


def check_samples(samples: Sequence[Mapping[str, Any]]) -> None:
    """Raise :class:`SpecError` unless ``samples`` is a list of descriptions with ids."""
    if not isinstance(samples, Sequence) or not all(isinstance(s, Mapping) for s in samples):
        raise SpecError("samples: expected a list of mappings")
    for s in samples:
        if "id" not in s or "scenario" not in s:
            raise SpecError("samples: every sample needs an 'id' and a 'scenario'")
