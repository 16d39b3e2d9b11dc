"""Identify the arm's unknown geometry from the paper's section 5 outcomes: ``jem_identify``.

The free numbers of the model are :data:`jem_description.geometry.PARAMETERS` (each bounded
so that the public facts of docs/model.md hold). One *evaluation* of a parameter vector runs
the five scenarios (Sims 1-4 and sim4_auto, offline, compiled core) with the generated URDF
as the plant's and the controller's model, the laws in the null-space form
:data:`NULL_SPACE` and sim4_auto switching at :data:`AUTO_SWITCHING`, and scores them with
:func:`objective`: a sum of smooth penalty terms,
zero when all five outcomes of the paper hold. :func:`search` minimises it with CMA-ES over
the normalised box, each generation's runs on the sweep engine
(:func:`jem_bringup.sweep.run_samples`); every evaluation is appended to
``DIR/evaluations.jsonl`` and a rerun of the same command replays that log into the
optimiser and goes on.

Commands::

    jem_identify search --out DIR --budget N [--x0 FILE.json] [--end-time S] [--workers N]
    jem_identify evaluate --out DIR [--params FILE.json] [--end-time S] [--set NAME=VALUE ...]
    jem_identify urdf --params FILE.json --out FILE.urdf
    jem_identify sensitivity --params FILE.json --out DIR [--steps F ...] [--end-time S]

Exit codes: 0 done, 2 a bad argument or file, 1 an internal error.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from jem_bringup.sweep.engine import json_safe, read_jsonl
from jem_msgs_py.cli_errors import ArgumentParser, UserError, check_output_dir, cli_main, out

PROG = "jem_identify"
# The five scenarios of the paper's section 5 and their files (relative to --scenarios).
SCENARIOS: tuple[str, ...] = ("sim1", "sim2", "sim3", "sim4", "sim4_auto")
DEFAULT_SCENARIO_DIR = "params/scenarios"
# The identification runs the laws in the form that is singular where det A = 0 and keeps
# rmc and vsc distinct (docs/controller.md, "The null-space forms"): the restricted inverse
# with the paper's right-hand side. `restricted` makes rmc and vsc one law wherever det A
# != 0, so "Sim 1 fails, Sim 2 completes" could not hold; `printed` has no algorithmic
# singularity at all, so "fails at a det A crossing" could not hold.
NULL_SPACE = "restricted_printed"
EVALUATIONS_FILE = "evaluations.jsonl"
SETTINGS_FILE = "settings.json"
BEST_FILE = "best.json"

# The paper's statements as numbers (section 5.1).
T_FAIL = {"sim1": 10.0, "sim3": 15.0}  # [s] "around 10 s", "around 15 s"
T_TOL = 1.0  # [s] "near": within 1 s of the stated time costs nothing
CROSS_TOL = 0.5  # [s] the failure is "at" a det A crossing: one within 0.5 s before it
NO_CROSSING_S = 10.0  # [s] the crossing term of a run whose det A never changes sign
# A failure where the switching measure (vs_sigma_ratio) is this low is at the algorithmic
# singularity even without a det A sign change: a law singular at det A = 0 blows up while
# det A approaches zero, so its run ends just before the sign change (identification.md, 2).
MEASURE_SINGULAR = 1e-3
# A run that does not fail near its target is scored by how close its switching measure
# comes to singular there: APPROACH_S_PER_DECADE seconds of crossing term per decade of the
# lowest measure within T_TOL of the target above MEASURE_SINGULAR (capped at NO_CROSSING_S).
# Without it, every model whose vsc completes Sim 3 scores alike, and CMA-ES has no slope.
APPROACH_S_PER_DECADE = 5.0
# sim4_auto's switching thresholds in the identification. The public estimate's (3e-5 /
# 1e-4) come from its study; on a model where vsc fails at its singularity the run ends
# where the measure is below MEASURE_SINGULAR, long before 3e-5, and sim4_auto would be
# Sim 3. So the supervisor enters mcc where the objective places the singularity, and
# leaves it above three times that (the estimate's hysteresis ratio, rounded). The default
# scenarios carry the same values; they are set here too, so that a search does not depend
# on the switching of the scenario files it is given.
AUTO_SWITCHING = {
    "switching.enter_below": MEASURE_SINGULAR,
    "switching.exit_above": 3.0 * MEASURE_SINGULAR,
}
# Bumped whenever the objective changes: a search folder holds one objective's values.
OBJECTIVE_VERSION = 2
SIM2_DEFLECTION_DEG = 0.5  # [deg] "well under a degree"
ERROR_PENALTY = 100.0  # a run that raised: worse than any outcome
RATIO_CAP = 10.0  # a deflection ratio term is capped (Sim 3 failing at once has ~0 deflection)


# -- one run in a worker ---------------------------------------------------------------------


def status_measures(samples: Any) -> dict[str, Any]:
    """What the objective needs beyond the summary: where det A changes sign before the
    run ended or diverged, the lowest normalised measure (vs_sigma_ratio) and its time, and
    the lowest measure in each second of the run (``measure_min_by_s[k]`` over [k, k + 1) s,
    None where it is not finite)."""
    from jem_msgs_py import status as st

    status = np.array(samples.status_rows).reshape(-1, st.SIZE)
    if not len(status):
        return {
            "det_a_crossings_s": [],
            "min_measure": None,
            "min_measure_t_s": None,
            "measure_min_by_s": [],
        }
    status = status[np.argsort(status[:, st.SIM_TIME], kind="stable")]
    det = status[:, st.DET_A]
    t = status[:, st.SIM_TIME]
    sign = np.sign(det)
    change = np.flatnonzero((sign[1:] != sign[:-1]) & (sign[1:] != 0) & (sign[:-1] != 0)) + 1
    measure = status[:, st.MEASURE]
    finite = np.isfinite(measure)
    k = int(np.argmin(np.where(finite, measure, np.inf))) if finite.any() else None
    by_s: list[float | None] = []
    second = np.floor(t).astype(int)
    for sec in range(int(second.max()) + 1):
        inside = (second == sec) & finite
        by_s.append(float(measure[inside].min()) if inside.any() else None)
    return {
        "det_a_crossings_s": [float(x) for x in t[change][:50]],
        "min_measure": float(measure[k]) if k is not None else None,
        "min_measure_t_s": float(t[k]) if k is not None else None,
        "measure_min_by_s": by_s,
    }


@contextmanager
def model_urdf(x: Sequence[float]) -> Iterator[Path]:
    """The URDF of parameter vector ``x`` as a temporary file, removed on exit.

    Raises:
        ValueError: ``x`` is outside the box or of the wrong length.
    """
    from jem_description import geometry

    with tempfile.TemporaryDirectory(prefix="jem_identify_") as tmp:
        urdf = Path(tmp) / "model.urdf"
        urdf.write_text(geometry.urdf_text(x))
        yield urdf


def with_model(
    sample: Mapping[str, Any], urdf: str | os.PathLike[str], null_space: str = NULL_SPACE
) -> dict[str, Any]:
    """``sample`` (an engine sample, or ``{"scenario": FILE}``) with ``urdf`` as both nodes'
    ``urdf_path`` (the plant and the controller compute with the same model) and the laws
    in ``null_space``."""
    sample = dict(sample)
    sample["plant"] = {**(sample.get("plant") or {}), "urdf_path": str(urdf)}
    # The sample's own controller parameters (--set) win over the identification's law.
    sample["controller"] = {"null_space": null_space, **(sample.get("controller") or {})}
    sample["controller"]["urdf_path"] = str(urdf)
    return sample


def scenario_task(sample: Mapping[str, Any]) -> dict[str, Any]:
    """The engine's task: one scenario of one parameter vector (``sample["model"]``).

    The URDF is generated here, in the worker, from the vector (the sample stays a small
    JSON-able dict) and set as both nodes' ``urdf_path``; the laws get ``null_space``.
    """
    from jem_bringup.sweep.sample import run_sample

    sample = dict(sample)
    x = sample.pop("model")
    null_space = sample.pop("null_space", NULL_SPACE)
    try:
        with model_urdf(x) as urdf:
            return run_sample(with_model(sample, urdf, null_space), measures=status_measures)
    except ValueError as exc:  # the vector (run_sample records its own failures)
        return {"id": str(sample.get("id", "")), "outcome": "error", "reason": str(exc)}


def samples_of(
    eval_id: str,
    x: Sequence[float],
    scenario_dir: str | os.PathLike[str],
    end_time: float | None,
    null_space: str = NULL_SPACE,
    bag_dir: str | os.PathLike[str] | None = None,
    tau_limit: float | None = None,
    controller: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """The five engine samples of one evaluation (ids ``EVAL/SCENARIO``); with ``bag_dir``
    each run writes its bag and ``summary.json`` to ``bag_dir/SCENARIO``; ``tau_limit``
    replaces the scenarios' divergence check torque limit [N m]. sim4_auto switches at
    :data:`AUTO_SWITCHING`. ``controller``: controller parameters (dotted names,
    ``gains.G_M``) set in every scenario, last (they win over the two above)."""
    samples: list[dict[str, Any]] = []
    for name in SCENARIOS:
        sample: dict[str, Any] = {
            "id": f"{eval_id}/{name}",
            "scenario": str(Path(scenario_dir) / f"{name}.yaml"),
            "end_time": end_time,
            "model": [float(v) for v in x],
            "null_space": null_space,
        }
        if bag_dir is not None:
            sample["bag"] = str(Path(bag_dir) / name)
        overrides = _controller_section(name, tau_limit, controller)
        if overrides:
            sample["controller"] = overrides
        samples.append(sample)
    return samples


def _controller_section(
    name: str, tau_limit: float | None, controller: Mapping[str, Any] | None
) -> dict[str, Any]:
    """The controller parameters the identification sets in scenario ``name``: sim4_auto's
    :data:`AUTO_SWITCHING`, ``tau_limit``, then ``controller`` (which wins)."""
    overrides: dict[str, Any] = dict(AUTO_SWITCHING) if name == "sim4_auto" else {}
    if tau_limit is not None:
        overrides["divergence.tau_limit"] = float(tau_limit)
    overrides.update(controller or {})
    return overrides


# -- the objective ---------------------------------------------------------------------------


def _max_deflection_deg(row: Mapping[str, Any]) -> float:
    defl = [v for v in (row.get("max_deflection_rad") or []) if v is not None]
    return math.degrees(max(defl)) if defl else math.inf


def _failed_at(row: Mapping[str, Any]) -> float | None:
    """When the run stopped early (divergence, refused effort), else None."""
    if row.get("diverged_at") is not None:
        return float(row["diverged_at"])
    if not row.get("completed"):
        return float(row.get("sim_time_s") or 0.0)
    return None


def _approach(row: Mapping[str, Any], target: float) -> float:
    """Decades of the lowest measure within T_TOL of ``target`` above MEASURE_SINGULAR,
    times APPROACH_S_PER_DECADE [s]; NO_CROSSING_S if the run has no measure there."""
    by_s = row.get("measure_min_by_s") or []
    lo, hi = math.floor(target - T_TOL), math.ceil(target + T_TOL)
    window = [m for m in by_s[max(0, lo) : hi] if m is not None and m > 0]
    if not window:
        return NO_CROSSING_S
    decades = max(0.0, math.log10(min(window) / MEASURE_SINGULAR))
    return min(NO_CROSSING_S, APPROACH_S_PER_DECADE * decades)


def _fail_term(row: Mapping[str, Any], target: float) -> dict[str, float]:
    """ "Fails at a det A crossing near ``target``": time error beyond T_TOL [s] plus the
    distance of the failure from the last det A crossing before it, beyond CROSS_TOL [s];
    the time of the run's lowest switching measure counts as a crossing when that measure
    is below MEASURE_SINGULAR. A run that completes is scored as failing at its end, and
    its crossing term is the distance of its crossing nearest ``target`` or
    :func:`_approach`, the smaller (a gradient towards the right geometry)."""
    end = float(row.get("end_time_s") or 0.0)
    crossings = [float(c) for c in row.get("det_a_crossings_s") or []]
    t_fail = _failed_at(row)
    if t_fail is None:
        time_err = max(0.0, end - target - T_TOL)
        near = min((abs(c - target) for c in crossings), default=NO_CROSSING_S)
        cross_err = min(NO_CROSSING_S, near, _approach(row, target))
    else:
        time_err = max(0.0, abs(t_fail - target) - T_TOL)
        before = [t_fail - c for c in crossings if c <= t_fail + 1e-9]
        low, t_low = row.get("min_measure"), row.get("min_measure_t_s")
        if low is not None and t_low is not None and low < MEASURE_SINGULAR:
            before.append(max(0.0, t_fail - float(t_low)))
        cross_err = min(NO_CROSSING_S, max(0.0, min(before, default=NO_CROSSING_S) - CROSS_TOL))
    return {"time": time_err, "crossing": cross_err}


def _complete_term(row: Mapping[str, Any]) -> float:
    """ "Completes": the seconds of the run missing after an early stop [s]."""
    t_fail = _failed_at(row)
    if t_fail is None:
        return 0.0
    return max(0.0, float(row.get("end_time_s") or 0.0) - t_fail)


def objective(rows: Mapping[str, Mapping[str, Any]]) -> tuple[float, dict[str, float]]:
    """The penalty of one evaluation from its five rows (by scenario name): total and terms.

    Terms (each zero when the paper's statement holds):

    - ``sim1.time``, ``sim1.crossing``: Sim 1 (rmc, 1 m) "becomes unstable at an algorithmic
      singularity around 10 s": failure time error beyond 1 s, and failure more than 0.5 s
      after the last det A sign change, or after the run's lowest switching measure when
      it is below MEASURE_SINGULAR [s];
    - ``sim2.complete``, ``sim2.deflection``: Sim 2 (vsc, 1 m) completes "with small
      vibrations": seconds missing, and max deflection / 0.5 deg - 1 beyond 0;
    - ``sim3.time``, ``sim3.crossing``: Sim 3 (vsc, 3 m) fails at an algorithmic singularity
      around 15 s, as for Sim 1;
    - ``sim4.complete``, ``sim4.deflection`` (and the same for ``sim4_auto``): Sim 4 (mcc
      from 8 to 15 s) passes the singularity and completes the 3 m path, with deflections
      no larger than Sim 3's before its failure: seconds missing, and
      max deflection / Sim 3's - 1 beyond 0 (capped at 10).

    A scenario whose run raised (``outcome`` error or crashed) costs ERROR_PENALTY.
    """
    terms: dict[str, float] = {}
    for name in SCENARIOS:
        row = rows.get(name) or {}
        if row.get("outcome") in (None, "error", "crashed"):
            terms[f"{name}.error"] = ERROR_PENALTY
    if terms:
        return float(sum(terms.values())), terms
    for name in ("sim1", "sim3"):
        for key, value in _fail_term(rows[name], T_FAIL[name]).items():
            terms[f"{name}.{key}"] = value
    terms["sim2.complete"] = _complete_term(rows["sim2"])
    terms["sim2.deflection"] = max(0.0, _max_deflection_deg(rows["sim2"]) / SIM2_DEFLECTION_DEG - 1)
    terms["sim2.deflection"] = min(RATIO_CAP, terms["sim2.deflection"])
    sim3 = _max_deflection_deg(rows["sim3"])
    for name in ("sim4", "sim4_auto"):
        terms[f"{name}.complete"] = _complete_term(rows[name])
        ratio = _max_deflection_deg(rows[name]) / sim3 if sim3 > 0 else math.inf
        terms[f"{name}.deflection"] = min(RATIO_CAP, max(0.0, ratio - 1.0))
    return float(sum(terms.values())), terms


STATEMENTS: dict[str, tuple[str, ...]] = {
    "sim1 fails near 10 s at a det A crossing": ("sim1.time", "sim1.crossing"),
    "sim2 completes, deflection < 0.5 deg": ("sim2.complete", "sim2.deflection"),
    "sim3 fails near 15 s at a det A crossing": ("sim3.time", "sim3.crossing"),
    "sim4 completes, deflection <= sim3's": ("sim4.complete", "sim4.deflection"),
    "sim4_auto completes, deflection <= sim3's": ("sim4_auto.complete", "sim4_auto.deflection"),
}


def outcomes(terms: Mapping[str, float]) -> dict[str, bool]:
    """Which of the paper's five statements hold (all their terms zero)."""
    if any(k.endswith(".error") for k in terms):
        return {name: False for name in STATEMENTS}
    return {name: all(terms[k] == 0.0 for k in keys) for name, keys in STATEMENTS.items()}


def outcome_line(name: str, row: Mapping[str, Any]) -> str:
    """One line: how a scenario ended, its deflection and its det A crossings."""
    t_fail = _failed_at(row)
    how = "completed" if t_fail is None else f"{row.get('outcome')} at {t_fail:.3f} s"
    cross = ", ".join(f"{c:.2f}" for c in (row.get("det_a_crossings_s") or [])[:6]) or "none"
    return (
        f"{name}: {how}; max deflection {_max_deflection_deg(row):.3f} deg;"
        f" det A crossings [s]: {cross}"
    )


# -- running evaluations on the engine -------------------------------------------------------


def evaluate_many(
    candidates: Sequence[tuple[str, Sequence[float]]],
    *,
    scenario_dir: str | os.PathLike[str],
    end_time: float | None,
    workers: int | None = None,
    address: str | None = None,
    on_eval: Callable[[dict[str, Any]], None] | None = None,
    bag_dir: str | os.PathLike[str] | None = None,
    tau_limit: float | None = None,
    controller: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Evaluate ``(eval_id, x)`` pairs through the sweep engine; one record per candidate.

    A record: ``id``, ``x`` (the parameter vector), ``params`` (by name), ``f`` and
    ``terms`` (:func:`objective`), ``rows`` (the five rows, by scenario). ``on_eval`` sees
    each record as soon as its five runs are back. With ``bag_dir`` every run also writes
    its bag to ``bag_dir/EVAL_ID/SCENARIO`` (without it, no file: the search's way);
    ``tau_limit`` replaces the scenarios' divergence check torque limit [N m];
    ``controller`` sets controller parameters in every run (:func:`samples_of`).
    """
    from jem_bringup.sweep import run_samples
    from jem_description import geometry

    samples = [
        s
        for eid, x in candidates
        for s in samples_of(
            eid,
            x,
            scenario_dir,
            end_time,
            bag_dir=None if bag_dir is None else Path(bag_dir) / eid,
            tau_limit=tau_limit,
            controller=controller,
        )
    ]
    xs = {eid: [float(v) for v in x] for eid, x in candidates}
    pending: dict[str, dict[str, Any]] = {eid: {} for eid, _ in candidates}
    records: dict[str, dict[str, Any]] = {}

    def on_row(row: dict[str, Any]) -> None:
        eid, name = str(row["id"]).rsplit("/", 1)
        pending[eid][name] = row
        if len(pending[eid]) == len(SCENARIOS):
            f, terms = objective(pending[eid])
            rec = {
                "id": eid,
                "x": xs[eid],
                "params": geometry.as_dict(xs[eid]),
                "f": f,
                "terms": terms,
                "rows": pending[eid],
            }
            records[eid] = rec
            if on_eval is not None:
                on_eval(rec)

    run_samples(samples, task=scenario_task, workers=workers, address=address, on_row=on_row)
    return [records[eid] for eid, _ in candidates]


def read_log(path: Path) -> list[dict[str, Any]]:
    """The records of an evaluation log (a line torn by a kill is dropped)."""
    return [r for r in read_jsonl(path) if "id" in r and "f" in r]


def search(
    out_dir: str | os.PathLike[str],
    *,
    budget: int,
    scenario_dir: str | os.PathLike[str] = DEFAULT_SCENARIO_DIR,
    end_time: float | None = None,
    seed: int = 12,
    sigma0: float = 0.25,
    popsize: int | None = None,
    workers: int | None = 1,
    address: str | None = None,
    progress: bool = True,
    x0: Sequence[float] | None = None,
    tau_limit: float | None = None,
) -> dict[str, Any] | None:
    """CMA-ES over the normalised parameter box from ``x0`` (default: the public estimate),
    ``budget`` evaluations in all (those in the log count); the best record, or None.
    ``tau_limit`` replaces the scenarios' divergence check torque limit [N m].

    Resumable: the generations in ``DIR/evaluations.jsonl`` are replayed into the optimiser
    (ask, then tell with the logged candidates and values), a generation cut short is
    completed, and the search goes on. The settings are in ``DIR/settings.json``: a rerun
    with other settings in the same folder is refused (UserError).
    """
    import cma

    from jem_description import geometry

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = geometry.nominal() if x0 is None else geometry.vector(x0)
    settings = {
        "objective": OBJECTIVE_VERSION,
        "x0": [float(v) for v in start],
        "tau_limit": tau_limit,
        "sim4_auto": AUTO_SWITCHING,
        "seed": seed,
        "sigma0": sigma0,
        "popsize": popsize,
        "end_time": end_time,
        "null_space": NULL_SPACE,
        "scenarios": [str(Path(scenario_dir) / f"{n}.yaml") for n in SCENARIOS],
        "parameters": list(geometry.NAMES),
    }
    settings_path = out / SETTINGS_FILE
    if settings_path.is_file():
        before = json.loads(settings_path.read_text())
        if before != json.loads(json.dumps(settings)):
            raise UserError(f"--out {out}: holds a search with other settings; choose a new --out")
    else:
        settings_path.write_text(json.dumps(settings, indent=1) + "\n")
    # Flat generations (every candidate failing alike, as near the public estimate; failure
    # times are steps of 1 ms) must not end the search: cma widens its step itself, and
    # the budget ends the search.
    opts: dict[str, Any] = {
        "bounds": [0.0, 1.0],
        "seed": seed,
        "verbose": -9,
        "tolflatfitness": 10**9,
        "tolfun": 0.0,
        "tolfunhist": 0.0,
    }
    if popsize:
        opts["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(list(geometry.to_unit(start)), sigma0, opts)
    log_path = out / EVALUATIONS_FILE
    logged = {rec["id"]: rec for rec in read_log(log_path)}
    done = len(logged)
    best: dict[str, Any] | None = min(logged.values(), key=lambda r: r["f"], default=None)
    t0 = time.monotonic()
    new = 0
    if progress:
        print(f"{PROG}: budget {budget}, {done} evaluations in the log", file=sys.stderr)
    with log_path.open("a") as log:

        def record(rec: dict[str, Any]) -> None:
            nonlocal best, done, new
            log.write(json.dumps(json_safe(rec)) + "\n")
            log.flush()
            logged[rec["id"]] = rec
            done += 1
            new += 1
            if best is None or rec["f"] < best["f"]:
                best = rec
            if progress:
                rate = new / max(time.monotonic() - t0, 1e-9)
                left = (budget - done) / rate / 60 if rate > 0 else math.inf
                worst = sorted(rec["terms"].items(), key=lambda kv: -kv[1])[:2]
                text = ", ".join(f"{k} {v:.2f}" for k, v in worst if v > 0) or "all hold"
                print(
                    f"{PROG}: [{done}/{budget}] {rec['id']} f = {rec['f']:.3f} ({text})"
                    f" | best {best['f']:.3f} ({best['id']}) | {left:.1f} min left",
                    file=sys.stderr,
                    flush=True,
                )

        gen = 0
        while not es.stop():
            asked = es.ask()
            ids = [f"g{gen:03d}c{i:02d}" for i in range(len(asked))]
            # A logged candidate replaces the asked one: the optimiser continues as it ran.
            unit = [
                np.array(geometry.to_unit(logged[i]["x"])) if i in logged else a
                for i, a in zip(ids, asked, strict=True)
            ]
            todo = [(i, geometry.from_unit(u)) for i, u in zip(ids, unit, strict=True)]
            todo = [(i, x) for i, x in todo if i not in logged][: max(0, budget - done)]
            if todo:
                evaluate_many(
                    todo,
                    scenario_dir=scenario_dir,
                    end_time=end_time,
                    workers=workers,
                    address=address,
                    on_eval=record,
                    tau_limit=tau_limit,
                )
            if not all(i in logged for i in ids):
                break  # the budget ends inside this generation
            es.tell(unit, [float(logged[i]["f"]) for i in ids])
            gen += 1
            if done >= budget:
                break
    if progress and es.stop():
        print(f"{PROG}: CMA-ES stopped: {dict(es.stop())}", file=sys.stderr)
    if best is not None:
        (out / BEST_FILE).write_text(
            json.dumps({"id": best["id"], "f": best["f"], "params": best["params"]}, indent=1)
            + "\n"
        )
    return best


def sensitivity(
    x: Sequence[float],
    out_dir: str | os.PathLike[str],
    *,
    steps: Sequence[float] = (0.1, 0.3),
    scenario_dir: str | os.PathLike[str] = DEFAULT_SCENARIO_DIR,
    end_time: float | None = None,
    workers: int | None = 1,
    tau_limit: float | None = None,
) -> dict[str, Any]:
    """One parameter at a time: ``x`` moved by each of ``steps`` (fractions of the
    parameter's range) down and up, the five runs of each; for every parameter, the
    smallest move down and up at which one of the five statements flips against ``x``.

    Writes ``DIR/sensitivity.json`` (every evaluation and the result) and returns it.
    """
    from jem_description import geometry

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    x = geometry.vector(x)
    u0 = geometry.to_unit(x)
    candidates: list[tuple[str, np.ndarray]] = [("base", x)]
    for k, name in enumerate(geometry.NAMES):
        for step in steps:
            for sign in (-1, 1):
                u = u0.copy()
                u[k] = u0[k] + sign * step
                if 0.0 <= u[k] <= 1.0:
                    candidates.append(
                        (f"{name}{'+' if sign > 0 else '-'}{step:g}", geometry.from_unit(u))
                    )
    recs = evaluate_many(
        candidates,
        scenario_dir=scenario_dir,
        end_time=end_time,
        workers=workers,
        tau_limit=tau_limit,
    )
    by_id = {r["id"]: r for r in recs}
    base = outcomes(by_id["base"]["terms"])
    result: dict[str, Any] = {"base": {"f": by_id["base"]["f"], "outcomes": base}, "params": {}}
    for k, name in enumerate(geometry.NAMES):
        entry: dict[str, Any] = {"value": float(x[k])}
        for sign, side in ((-1, "down"), (1, "up")):
            flip = None
            for step in sorted(steps):
                rec = by_id.get(f"{name}{'+' if sign > 0 else '-'}{step:g}")
                if rec is None:
                    continue  # outside the box
                now = outcomes(rec["terms"])
                changed = [s for s in STATEMENTS if now[s] != base[s]]
                if changed:
                    flip = {"step": step, "value": float(rec["x"][k]), "flips": changed}
                    break
            entry[side] = flip
        entry["f"] = {  # the objective at each move, by its label ("-0.1", "+0.3")
            label: by_id[f"{name}{label}"]["f"]
            for label in (f"{c}{step:g}" for step in steps for c in "-+")
            if f"{name}{label}" in by_id
        }
        result["params"][name] = entry
    (out / "sensitivity.json").write_text(
        json.dumps(json_safe({"result": result, "evaluations": recs}), indent=1) + "\n"
    )
    return result


# -- command line ----------------------------------------------------------------------------


def read_params(path: str | os.PathLike[str] | None, option: str = "--params") -> np.ndarray:
    """The parameter vector of a JSON file (``{"params": {...}}`` or ``{name: value}``; the
    public estimate for None), as ``jem_identify evaluate --params`` reads it.

    Raises:
        UserError: the file is missing, not JSON, or a value is unknown or out of its bounds.
    """
    from jem_description import geometry
    from jem_msgs_py.cli_errors import read_text

    if path is None:
        return geometry.nominal()
    text = read_text(path, option)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{option} {path}: not JSON ({exc})") from None
    if isinstance(data, dict) and isinstance(data.get("params"), dict):
        data = data["params"]
    if not isinstance(data, dict):
        raise UserError(f"{option} {path}: expected an object of parameter values")
    try:
        return geometry.vector(data)
    except ValueError as exc:
        raise UserError(f"{option} {path}: {exc}") from None


def _parser() -> ArgumentParser:
    p = ArgumentParser(
        prog=PROG,
        description="Identify the arm's unknown geometry from the paper's section 5 outcomes.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("search", help="CMA-ES search (resumable) into a folder")
    s.add_argument("--out", required=True, help="folder of the log (resumed if it exists)")
    s.add_argument("--budget", type=int, required=True, help="evaluations in all (5 runs each)")
    s.add_argument("--popsize", type=int, default=None, help="CMA-ES population (default: cma's)")
    s.add_argument("--seed", type=int, default=12)
    s.add_argument("--sigma0", type=float, default=0.25, help="initial step, normalised box")
    s.add_argument(
        "--x0", default=None, help="JSON of parameters to start from (default: the public estimate)"
    )
    e = sub.add_parser("evaluate", help="run the five scenarios of one parameter vector")
    e.add_argument(
        "--params", default=None, help="JSON of parameters (default: the public estimate's)"
    )
    e.add_argument(
        "--out",
        required=True,
        help="folder: evaluation.json and a bag per scenario (FOLDER/sim1, ...)",
    )
    e.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", dest="overrides",
        help="a controller parameter for every run, e.g. gains.G_M=[2000,2000,2000]"
        " (VALUE in YAML; repeatable)",
    )  # fmt: skip
    n = sub.add_parser("sensitivity", help="one-at-a-time scan around a parameter vector")
    n.add_argument(
        "--params", default=None, help="JSON of parameters (default: the public estimate's)"
    )
    n.add_argument("--out", required=True, help="folder: sensitivity.json")
    n.add_argument(
        "--steps", type=float, nargs="+", default=[0.1, 0.3],
        help="moves as fractions of each parameter's range (default 0.1 0.3)",
    )  # fmt: skip
    for sp in (s, e, n):
        sp.add_argument("--end-time", type=float, default=None, help="[s] (default: scenarios')")
        sp.add_argument("--scenarios", default=DEFAULT_SCENARIO_DIR, help="folder of sim1..")
        sp.add_argument("--workers", type=int, default=1, help="local engine workers")
        sp.add_argument(
            "--tau-limit", type=float, default=None,
            help="[N m] the divergence check's torque limit (default: the scenarios')",
        )  # fmt: skip
        sp.add_argument("--quiet", action="store_true")
    u = sub.add_parser("urdf", help="write the URDF of a parameter vector")
    u.add_argument(
        "--params", default=None, help="JSON of parameters (default: the public estimate's)"
    )
    u.add_argument("--out", required=True, help="URDF file to write")
    return p


def _numbers(value: Any) -> Any:
    """YAML 1.1 reads ``1e-3`` (no dot) as a string; a string that is a float is one here."""
    if isinstance(value, list):
        return [_numbers(v) for v in value]
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def controller_overrides(items: Sequence[str], scenario_dir: str | os.PathLike[str]) -> dict:
    """``NAME=VALUE`` items as controller parameters (VALUE parsed as YAML), checked against
    every scenario of ``scenario_dir`` as the controller node would check them.

    Raises:
        UserError: an item without ``=``, a VALUE that is not YAML, or a parameter the
            controller refuses (unknown name, wrong size, out of range), in one line.
    """
    import yaml

    from jem_bringup.sweep.sample import sample_scenario
    from jem_controller.controller_params import build_config, resolve_values
    from jem_msgs_py.params import ParamError

    overrides: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise UserError(f"--set {item!r}: expected NAME=VALUE, e.g. gains.G_M=[2000,2000,2000]")
        try:
            overrides[name.strip()] = _numbers(yaml.safe_load(text))
        except yaml.YAMLError as exc:
            raise UserError(f"--set {item!r}: VALUE is not YAML ({type(exc).__name__})") from None
    for name in SCENARIOS if overrides else ():
        # Checked as the runs will see it: with the identification's own parameters.
        section = {"null_space": NULL_SPACE, **_controller_section(name, None, overrides)}
        sample = {"scenario": str(Path(scenario_dir) / f"{name}.yaml"), "controller": section}
        try:
            build_config(resolve_values(sample_scenario(sample).controller))
        except (ParamError, ValueError, TypeError) as exc:
            raise UserError(f"--set: {name}: {exc}") from None
    return overrides


def _check_common(args: Any) -> None:
    if args.workers < 1:
        raise UserError(f"--workers: must be at least 1, got {args.workers}")
    if args.end_time is not None and not (math.isfinite(args.end_time) and args.end_time > 0):
        raise UserError(f"--end-time: must be a positive number of seconds, got {args.end_time}")
    if args.tau_limit is not None and not (math.isfinite(args.tau_limit) and args.tau_limit > 0):
        raise UserError(f"--tau-limit: must be a positive torque [N m], got {args.tau_limit}")
    for name in SCENARIOS:
        if not (Path(args.scenarios) / f"{name}.yaml").is_file():
            raise UserError(f"--scenarios {args.scenarios}: no {name}.yaml there")


def _run(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "urdf":
        from jem_description import geometry

        x = read_params(args.params)
        path = Path(args.out)
        if path.is_dir():
            raise UserError(f"--out {path}: is a folder, expected a file name")
        path.write_text(geometry.urdf_text(x))
        out(f"{PROG}: {path}")
        return 0
    _check_common(args)
    overrides = controller_overrides(getattr(args, "overrides", []), args.scenarios)
    # Every argument is checked before the folder is made: bad input leaves nothing behind.
    x0 = x = None
    if args.command == "search":
        if args.budget < 1:
            raise UserError(f"--budget: must be at least 1, got {args.budget}")
        if args.popsize is not None and args.popsize < 2:
            raise UserError(f"--popsize: must be at least 2, got {args.popsize}")
        if not (math.isfinite(args.sigma0) and 0 < args.sigma0 <= 1):
            raise UserError(f"--sigma0: must be in (0, 1], got {args.sigma0}")
        x0 = None if args.x0 is None else read_params(args.x0, "--x0")
    else:
        x = read_params(args.params)
    if args.command == "sensitivity" and not all(
        math.isfinite(v) and 0 < v <= 1 for v in args.steps
    ):
        raise UserError(f"--steps: each must be in (0, 1], got {args.steps}")
    folder = check_output_dir(args.out, "--out")
    folder.mkdir(parents=True, exist_ok=True)
    if args.command == "search":
        best = search(
            folder,
            budget=args.budget,
            scenario_dir=args.scenarios,
            end_time=args.end_time,
            seed=args.seed,
            sigma0=args.sigma0,
            popsize=args.popsize,
            workers=args.workers,
            progress=not args.quiet,
            x0=x0,
            tau_limit=args.tau_limit,
        )
        if best is not None:
            out(f"{PROG}: best f = {best['f']:.4f} ({best['id']}) -> {folder / BEST_FILE}")
        return 0
    if args.command == "sensitivity":
        res = sensitivity(
            x, folder, steps=args.steps, scenario_dir=args.scenarios,
            end_time=args.end_time, workers=args.workers, tau_limit=args.tau_limit,
        )  # fmt: skip
        out(f"base f = {res['base']['f']:.4f}; statements: {res['base']['outcomes']}")
        out("| parameter | value | flips down at | flips up at |")
        out("|---|---|---|---|")
        for name, entry in res["params"].items():
            cells = []
            for side in ("down", "up"):
                flip = entry[side]
                cells.append(
                    "none within the scan" if flip is None
                    else f"{flip['value']:.4g} (step {flip['step']:g}: {'; '.join(flip['flips'])})"
                )  # fmt: skip
            out(f"| {name} | {entry['value']:.4g} | {cells[0]} | {cells[1]} |")
        return 0
    # The record's id is the folder's name, so the bags land in FOLDER/SCENARIO.
    (rec,) = evaluate_many(
        [(folder.name, x)],
        scenario_dir=args.scenarios,
        end_time=args.end_time,
        workers=args.workers,
        bag_dir=folder.parent,
        tau_limit=args.tau_limit,
        controller=overrides,
    )
    rec["controller"] = overrides
    (folder / "evaluation.json").write_text(json.dumps(json_safe(rec), indent=1) + "\n")
    for name in SCENARIOS:
        out(outcome_line(name, rec["rows"][name]))
    nonzero = {k: round(v, 4) for k, v in rec["terms"].items() if v > 0}
    out(f"f = {rec['f']:.4f}" + (f" ({nonzero})" if nonzero else " (all five outcomes hold)"))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return cli_main(PROG, lambda: _run(argv))


if __name__ == "__main__":
    sys.exit(main())
