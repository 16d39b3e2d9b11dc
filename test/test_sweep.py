"""jem_sweep: specs, samples with model errors, the summary without a bag, the Dask engine
(outcomes, resumption, a crashed worker), the report."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import REPO_ROOT

from jem_bringup.sweep import engine, run_sample, sweep
from jem_bringup.sweep.cli import main as sweep_main
from jem_bringup.sweep.report import write_report
from jem_bringup.sweep.sample import perturbed_model
from jem_bringup.sweep.spec import SpecError, expand, load_spec

SIM2 = str(REPO_ROOT / "params" / "scenarios" / "sim2.yaml")
SIM4 = str(REPO_ROOT / "params" / "scenarios" / "sim4.yaml")


def _spec(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "spec.yaml"
    p.write_text(text)
    return p


GOOD = f"""
scenario: {SIM2}
seed: 5
samples: 3
end_time: 0.2
vary:
  controller_model.mass: {{uniform: [0.0, 0.2], sign: random}}
  plant.stiffness: {{uniform: [0.0, 0.5], sign: random, relative: true}}
  controller.path.length_m: {{values: [0.5, 1.0]}}
"""


def test_spec_expands_reproducibly_with_the_applied_values(tmp_path: Path) -> None:
    spec = load_spec(_spec(tmp_path, GOOD))
    a, b = expand(spec), expand(spec)
    assert a == b  # seeded
    assert len(a) == 6 and [s["id"] for s in a] == [f"{i:05d}" for i in range(6)]
    assert [s["controller"]["path.length_m"] for s in a] == [0.5] * 3 + [1.0] * 3
    for s in a:
        v = s["values"]
        size, signs = v["plant.stiffness"], np.array(v["plant.stiffness.signs"])
        assert 0.0 <= size <= 0.5 and set(np.abs(signs)) == {1.0}
        np.testing.assert_allclose(s["plant"]["stiffness"], 8000.0 * (1.0 + size * signs))
        mass = np.array(s["controller_model"]["mass"])
        np.testing.assert_allclose(np.abs(mass), v["controller_model.mass"])
    other = load_spec(_spec(tmp_path, GOOD.replace("seed: 5", "seed: 6")))
    assert expand(other) != a


@pytest.mark.parametrize(
    "body,message",
    [
        ("scenario: nowhere.yaml\n", "scenario file not found"),
        (f"scenario: {SIM2}\nsampels: 3\n", "unknown key 'sampels'"),
        (f"scenario: {SIM2}\nsamples: 0\n", "samples: expected a positive integer"),
        (
            f"scenario: {SIM2}\nvary:\n  plant.stifness: {{values: [1]}}\n",
            "no parameter 'stifness'",
        ),
        (f"scenario: {SIM2}\nvary:\n  arm.mass: {{values: [1]}}\n", "unknown target"),
        (
            f"scenario: {SIM2}\nvary:\n  controller_model.mass: {{uniform: [0.2, 0.1]}}\n",
            "hi 0.1 < lo 0.2",
        ),
        (
            f"scenario: {SIM2}\nvary:\n  plant.dt: {{uniform: [0, 1], sign: random}}\n",
            "need a vector",
        ),
        (f"scenario: {SIM2}\nvary:\n  controller.law: {{values: [pid]}}\n", "sample 00000"),
        (f"scenario: {SIM2}\nvary: [1, 2\n", "not valid YAML"),
    ],
)
def test_spec_errors_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], body: str, message: str
) -> None:
    spec = _spec(tmp_path, body)
    assert sweep_main(["run", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("jem_sweep: ") and message in err, err
    assert not (tmp_path / "out" / engine.ROWS_FILE).exists()
    with pytest.raises(SpecError):
        load_spec(spec)


def test_perturbed_model_scales_the_links_and_leaves_the_nominal_alone() -> None:
    from jem_description.model import load_model

    model = load_model()
    masses = [model.inertias[j].mass for j in range(1, 13)]
    e = np.linspace(-0.2, 0.2, 12)
    out = perturbed_model(model, {"mass": e, "inertia": -e})
    for j in range(1, 13):
        assert out.inertias[j].mass == pytest.approx(masses[j - 1] * (1 + e[j - 1]))
        np.testing.assert_allclose(
            out.inertias[j].inertia, model.inertias[j].inertia * (1 - e[j - 1])
        )
        np.testing.assert_array_equal(out.inertias[j].lever, model.inertias[j].lever)
    assert [model.inertias[j].mass for j in range(1, 13)] == masses
    with pytest.raises(ValueError, match="12"):
        perturbed_model(model, {"mass": [0.1] * 3})


def test_a_controller_model_of_its_own_in_the_fused_and_the_per_step_loop(tmp_path: Path) -> None:
    """The fused C++ loop takes a controller model other than the plant's, and gives the
    per-step loop's bag; the summary from the sink is the summary of that bag."""
    from jem_bringup.runner import summary as sm
    from jem_bringup.runner.offline import run_offline
    from jem_bringup.runner.plant_setup import plant_setup
    from jem_bringup.runner.scenario import load_scenario
    from jem_controller.controller_params import build_config, resolve_values

    scenario = load_scenario(SIM2)
    config = build_config(resolve_values(scenario.controller))
    setup = plant_setup(scenario.plant, 0.3)
    wrong = perturbed_model(setup.model, {"mass": [0.2] * 12, "inertia": [-0.2] * 12})

    def summary(samples: Any) -> dict[str, Any]:
        s = sm.summarize(
            samples,
            scenario="sim2",
            law="vsc",
            path_length_m=1.0,
            end_time_s=setup.end_time_s,
            dt_s=setup.dt_s,
            wall_s=1.0,
        )
        return s

    runs = {}
    for name, fused in (("fused", True), ("steps", False)):
        run_offline(
            scenario,
            tmp_path / name,
            setup=setup,
            config=config,
            fused=fused,
            controller_model=wrong,
        )
        runs[name] = summary(sm.collect_bag(tmp_path / name))
    sink = sm.SummarySink()
    run_offline(scenario, None, setup=setup, config=config, controller_model=wrong, sink=sink)
    run_offline(scenario, tmp_path / "nominal", setup=setup, config=config)
    nominal = summary(sm.collect_bag(tmp_path / "nominal"))
    assert runs["fused"] == runs["steps"] == summary(sink.samples)
    assert runs["fused"]["completed"]
    assert runs["fused"]["max_ee_pos_error_m"] != nominal["max_ee_pos_error_m"]


# -- the engine -------------------------------------------------------------------------------


def _short(i: str, **extra: Any) -> dict[str, Any]:
    return {"id": i, "scenario": SIM2, "end_time": 0.3, **extra}


def test_short_sweep_through_the_engine_records_every_outcome(tmp_path: Path) -> None:
    samples = [
        _short("ok", values={"mass": 0.0}),
        _short("wrong-model", controller_model={"mass": [0.2] * 12}, values={"mass": 0.2}),
        # tau beyond a 1 mN m limit: the controller's divergence check ends the run
        _short("diverges", controller={"divergence.tau_limit": 1e-3}, values={"mass": 0.0}),
        _short("raises", controller_model={"mass": [-1.5] * 12}, values={"mass": -1.5}),
        _short("bagged", bag=str(tmp_path / "bag"), values={"mass": 0.0}),
    ]
    rows = sweep(samples, tmp_path / "out", workers=2, progress=False)
    assert [r["id"] for r in rows] == [s["id"] for s in samples]
    outcome = {r["id"]: r["outcome"] for r in rows}
    assert outcome == {
        "ok": "completed",
        "wrong-model": "completed",
        "diverges": "diverged",
        "raises": "error",
        "bagged": "completed",
    }
    by_id = {r["id"]: r for r in rows}
    assert "relative errors must be finite and > -1" in by_id["raises"]["reason"]
    assert by_id["diverges"]["diverged_at"] is not None and by_id["diverges"]["reason"]
    assert by_id["ok"]["steps"] == 301 and by_id["wrong-model"]["x.mass"] == 0.2
    summary = json.loads((tmp_path / "bag" / "summary.json").read_text())
    for key in summary:  # the row holds every summary.json field, the same but the wall time
        if key not in ("wall_s", "realtime_factor"):
            assert by_id["bagged"][key] == summary[key], key
            assert by_id["ok"][key] == summary[key], key
    table = engine.read_table(tmp_path / "out" / engine.TABLE_FILE)
    assert [r["id"] for r in table] == [s["id"] for s in samples]
    assert [r["outcome"] for r in table] == [r["outcome"] for r in rows]


def test_a_rerun_skips_the_finished_samples(tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = sweep([_short("a"), _short("b")], out, workers=1, progress=False)
    # a killed sweep may leave a torn last line: that sample is simply run again
    with (out / engine.ROWS_FILE).open("a") as f:
        f.write('{"id": "c", "outc')
    rows = sweep([_short("a"), _short("b"), _short("c")], out, workers=1, progress=False)
    assert rows[:2] == first  # not run again: the very same rows (wall times included)
    assert rows[2]["outcome"] == "completed"
    ids = [
        json.loads(line)["id"]
        for line in (out / engine.ROWS_FILE).read_text().splitlines()
        if line.endswith("}")
    ]
    assert ids == ["a", "b", "c"]


def kill_worker_once(sample: dict[str, Any]) -> dict[str, Any]:
    """A task that kills the worker process it runs in, the first time (marker file), or
    every time (``always``)."""
    marker = Path(sample["values"]["marker"])
    if sample["values"].get("always") or not marker.exists():
        marker.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return {"id": sample["id"], "outcome": "completed", "pid": os.getpid()}


def test_a_crashed_worker_is_retried_and_never_ends_the_sweep(tmp_path: Path) -> None:
    # One worker holds all three tasks, "always" first: each of its kills is charged by Dask
    # to the bystanders too, so they are given up with it, and must be run again alone.
    samples = [
        {
            "id": "always",
            "scenario": SIM2,
            "values": {"marker": str(tmp_path / "always"), "always": True},
        },
        {"id": "once", "scenario": SIM2, "values": {"marker": str(tmp_path / "once")}},
        {"id": "fine", "scenario": SIM2, "values": {"marker": str(tmp_path / "fine")}},
    ]
    (tmp_path / "fine").write_text("")
    seen: list[str] = []
    rows = engine.run_samples(
        samples, task=kill_worker_once, workers=1, on_row=lambda r: seen.append(r["id"])
    )
    by_id = {r["id"]: r for r in rows}
    assert by_id["once"]["outcome"] == "completed"
    assert by_id["once"]["pid"] != int((tmp_path / "once").read_text())  # a new worker ran it
    assert by_id["fine"]["outcome"] == "completed"
    assert by_id["always"]["outcome"] == "crashed"
    assert "KilledWorker" in by_id["always"]["reason"]
    assert sorted(seen) == ["always", "fine", "once"]  # each row reported once


def test_run_sample_in_process_gives_an_error_row_for_an_unknown_parameter() -> None:
    row = run_sample(_short("bad", plant={"stifness": [1.0, 1.0, 1.0]}))
    assert row["outcome"] == "error" and "stifness" in row["reason"]


# -- the report -------------------------------------------------------------------------------


def test_report_counts_outcomes_and_draws_the_figures(tmp_path: Path) -> None:
    rows = []
    for i in range(8):
        rows.append(
            {
                "id": f"{i}",
                "scenario": "sim2" if i < 4 else "sim4",
                "law": "vsc" if i < 4 else "mcc",
                "outcome": "completed" if i % 4 < 3 else "diverged",
                "completed": i % 4 < 3,
                "max_deflection_rad": [1e-3 * (i + 1), 0.0, 0.0],
                "max_ee_pos_error_m": 1e-4 * (i + 1),
                "reason": "" if i % 4 < 3 else "tau beyond limit",
                "x.controller_model.mass": 0.05 * (i % 4),
                "x.plant.stiffness": 0.1 * (i % 3),
            }
        )
    engine.write_table(rows, tmp_path / engine.TABLE_FILE)
    folder = write_report([tmp_path])
    text = (folder / "report.md").read_text()
    assert "| sim2 (vsc) | 4 | 3 | 1 | 0 | 0 | 0 | 75% |" in text
    assert "| sim4 (mcc) | 4 | 3 | 1 | 0 | 0 | 0 | 75% |" in text
    assert (
        "2 x sim2 (vsc): tau beyond limit" not in text
        and "1 x sim2 (vsc): tau beyond limit" in text
    )
    assert "![error_vs_size.png](error_vs_size.png)" in text
    for f in ("success_rate.png", "distributions.png", "error_vs_size.png", "parameter_space.png"):
        assert (folder / f).stat().st_size > 1000


def test_report_of_an_empty_folder_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert sweep_main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no table.parquet or rows.jsonl" in err


def test_address_attaches_to_a_running_cluster_and_leaves_it_running() -> None:
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as cluster:
        rows = engine.run_samples([_short("remote")], address=cluster.scheduler_address)
        assert rows[0]["outcome"] == "completed" and rows[0]["steps"] == 301
        with Client(cluster.scheduler_address) as client:  # still there for the next sweep
            assert len(client.scheduler_info()["workers"]) == 1


def test_an_unreachable_address_is_one_line_and_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 2.0)
    spec = _spec(tmp_path, f"scenario: {SIM2}\nend_time: 0.1\n")
    out = str(tmp_path / "o")
    args = ["run", str(spec), "--out", out, "--address", "tcp://127.0.0.1:9", "--quiet"]
    assert sweep_main(args) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot reach the scheduler at tcp://127.0.0.1:9" in err, err


SWEEPS = REPO_ROOT / "params" / "sweeps"


@pytest.mark.parametrize(
    "name", sorted(p.relative_to(SWEEPS).as_posix() for p in SWEEPS.rglob("*.yaml"))
)
def test_every_committed_sweep_spec_expands(name: str) -> None:
    """Each spec of params/sweeps names an existing scenario and its samples pass the nodes'
    checks (expand runs them), so `make robustness` and `make sweep-demo` cannot break
    unseen."""
    spec = load_spec(SWEEPS / name)
    assert spec.scenario.is_file(), spec.scenario
    samples = expand(spec)
    assert len(samples) >= spec.samples


@pytest.mark.parametrize("law", ["vsc", "mcc", "mcc_auto"])
def test_the_estimate_robustness_study_draws_the_same_errors(law: str) -> None:
    """The robustness study on the default model and on the public estimate compare the
    same 200 error samples: the same seed and axes, only the scenario differs."""
    default = expand(load_spec(SWEEPS / f"robust_{law}.yaml"))
    estimate = expand(load_spec(SWEEPS / "estimate" / f"robust_{law}.yaml"))
    assert [s["values"] for s in default] == [s["values"] for s in estimate]
    assert "estimate" in estimate[0]["scenario"] and "estimate" not in default[0]["scenario"]
