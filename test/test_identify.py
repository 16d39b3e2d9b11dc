"""jem_identify: the objective's terms, and a short search through the sweep engine that
writes its log and resumes without re-running what it logged."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jem_bringup import identify
from jem_description import geometry
from jem_description.model import load_model
from jem_msgs_py.cli_errors import UserError

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "params" / "scenarios"
ESTIMATE_SCENARIOS = SCENARIOS / "estimate"  # sim4_auto at 3e-5 / 1e-4 in the file


def _row(completed: bool, t_fail: float | None, defl_deg: float, crossings=(), end=40.0):
    rad = math.radians(defl_deg)
    return {
        "outcome": "completed" if completed else "diverged",
        "completed": completed,
        "diverged_at": t_fail,
        "sim_time_s": end if completed else t_fail,
        "end_time_s": end,
        "max_deflection_rad": [rad / 3, rad, rad / 2],
        "det_a_crossings_s": list(crossings),
    }


def _paper() -> dict:
    """Rows as the paper describes its five runs."""
    return {
        "sim1": _row(False, 10.2, 0.1, [3.0, 10.0]),
        "sim2": _row(True, None, 0.3),
        "sim3": _row(False, 15.3, 1.2, [15.1]),
        "sim4": _row(True, None, 1.0, [24.0]),
        "sim4_auto": _row(True, None, 1.1),
    }


def test_objective_is_zero_when_the_five_outcomes_hold():
    f, terms = identify.objective(_paper())
    assert f == 0.0 and set(terms) >= {"sim1.time", "sim3.crossing", "sim4_auto.deflection"}


@pytest.mark.parametrize(
    "name, row, term, expected",
    [
        ("sim1", _row(False, 4.0, 0.1, [3.9]), "sim1.time", 5.0),  # fails 6 s early
        ("sim1", _row(False, 10.0, 0.1, [2.0]), "sim1.crossing", 7.5),  # not at a crossing
        ("sim1", _row(True, None, 0.1, [12.0]), "sim1.time", 29.0),  # does not fail
        ("sim1", _row(True, None, 0.1, [12.0]), "sim1.crossing", 2.0),
        ("sim2", _row(False, 30.0, 0.3), "sim2.complete", 10.0),
        ("sim2", _row(True, None, 0.75), "sim2.deflection", 0.5),
        ("sim3", _row(False, 17.5, 1.2, [17.4]), "sim3.time", 1.5),
        ("sim4", _row(True, None, 1.8), "sim4.deflection", 0.5),  # 1.8 against Sim 3's 1.2
        ("sim4_auto", _row(False, 12.0, 0.5), "sim4_auto.complete", 28.0),
    ],
)
def test_each_statement_has_its_smooth_term(name, row, term, expected):
    rows = _paper()
    rows[name] = row
    f, terms = identify.objective(rows)
    assert terms[term] == pytest.approx(expected)
    assert f == pytest.approx(sum(terms.values())) and f >= expected


def test_a_failure_at_the_runs_singular_measure_is_at_the_singularity():
    # A vsc singular at det A = 0 blows up while det A approaches zero: no sign change is
    # recorded, but the run's lowest switching measure is at its end (docs, section 2).
    rows = _paper()
    rows["sim3"] = _row(False, 15.3, 1.2, [10.0])
    assert identify.objective(rows)[1]["sim3.crossing"] == pytest.approx(4.8)
    rows["sim3"].update(min_measure=2e-4, min_measure_t_s=15.29)
    f, terms = identify.objective(rows)
    assert terms["sim3.crossing"] == 0.0 and f == 0.0
    # Not credited: a measure that is not singular, or one reached long before the failure.
    rows["sim3"].update(min_measure=5e-3)
    assert identify.objective(rows)[1]["sim3.crossing"] == pytest.approx(4.8)
    rows["sim3"].update(min_measure=2e-4, min_measure_t_s=13.3)
    assert identify.objective(rows)[1]["sim3.crossing"] == pytest.approx(1.5)


def test_a_completed_run_is_scored_by_how_near_singular_it_comes_near_its_target():
    rows = _paper()
    by_s = [1e-1] * 25
    rows["sim3"] = _row(True, None, 1.2, end=25.0)  # no crossing, no measure: flat
    assert identify.objective(rows)[1]["sim3.crossing"] == identify.NO_CROSSING_S
    rows["sim3"]["measure_min_by_s"] = by_s  # 2 decades above singular everywhere
    assert identify.objective(rows)[1]["sim3.crossing"] == pytest.approx(10.0)
    by_s[14] = 1e-2  # one decade, in [14, 15) s: inside 15 s +- 1 s
    assert identify.objective(rows)[1]["sim3.crossing"] == pytest.approx(5.0)
    by_s[14], by_s[3] = 1e-1, 1e-4  # lower, but far from 15 s: not counted
    assert identify.objective(rows)[1]["sim3.crossing"] == pytest.approx(10.0)
    by_s[15] = 5e-4  # below singular near 15 s; it still completes, so it does not hold
    terms = identify.objective(rows)[1]
    assert terms["sim3.crossing"] == 0.0 and terms["sim3.time"] == pytest.approx(9.0)


def test_status_measures_gives_the_lowest_measure_of_each_second():
    from types import SimpleNamespace

    from jem_msgs_py import status as st

    t = np.arange(0.0, 2.5, 0.001)
    rows = np.zeros((len(t), st.SIZE))
    rows[:, st.SIM_TIME] = t
    rows[:, st.DET_A] = np.cos(t)  # one sign change, at pi/2 s
    rows[:, st.MEASURE] = 0.5 + 0.4 * np.sin(3 * t)
    rows[t > 2.2, st.MEASURE] = np.nan  # not finite: left out
    got = identify.status_measures(SimpleNamespace(status_rows=rows[::-1].ravel().tolist()))
    assert got["det_a_crossings_s"] == [pytest.approx(np.pi / 2, abs=1e-3)]
    want = [rows[(t >= k) & (t < k + 1) & (t <= 2.2), st.MEASURE].min() for k in range(3)]
    assert got["measure_min_by_s"] == pytest.approx(want)
    assert got["min_measure"] == pytest.approx(min(want))
    assert got["min_measure_t_s"] == pytest.approx(t[np.nanargmin(rows[:, st.MEASURE])])


def test_samples_carry_the_torque_limit_and_sim4_autos_thresholds():
    x = geometry.nominal()
    auto = {"switching.enter_below": 1e-3, "switching.exit_above": 3e-3}
    plain = {s["id"]: s.get("controller") for s in identify.samples_of("e", x, SCENARIOS, 1.0)}
    assert plain == {f"e/{n}": (auto if n == "sim4_auto" else None) for n in identify.SCENARIOS}
    lifted = identify.samples_of("e", x, SCENARIOS, 1.0, tau_limit=5000)
    for s in lifted:
        extra = auto if s["id"] == "e/sim4_auto" else {}
        assert s["controller"] == {"divergence.tau_limit": 5000.0, **extra}
    merged = identify.with_model(lifted[0], "m.urdf")
    assert merged["controller"]["divergence.tau_limit"] == 5000.0
    assert merged["controller"]["urdf_path"] == "m.urdf"


def test_controller_overrides_are_set_last_in_every_sample():
    x = geometry.nominal()
    overrides = identify.controller_overrides(
        ["gains.G_M=[2000, 2000, 2000]", "switching.exit_above=5e-3"], SCENARIOS
    )
    assert overrides == {"gains.G_M": [2000, 2000, 2000], "switching.exit_above": 5e-3}
    for s in identify.samples_of("e", x, SCENARIOS, 1.0, tau_limit=5000, controller=overrides):
        assert s["controller"]["gains.G_M"] == [2000, 2000, 2000]
        assert s["controller"]["divergence.tau_limit"] == 5000.0
        assert s["controller"]["switching.exit_above"] == 5e-3  # wins over AUTO_SWITCHING
        if s["id"] == "e/sim4_auto":
            assert s["controller"]["switching.enter_below"] == 1e-3
    assert identify.controller_overrides([], SCENARIOS) == {}


def test_a_set_null_space_wins_over_the_identifications():
    sample = identify.with_model({"controller": {"null_space": "printed"}}, "m.urdf")
    assert sample["controller"] == {"null_space": "printed", "urdf_path": "m.urdf"}
    plain = identify.with_model({}, "m.urdf")
    assert plain["controller"]["null_space"] == identify.NULL_SPACE


def test_a_set_is_checked_with_the_identifications_own_parameters(tmp_path):
    """Scenarios that switch at 1e-5 / 2e-5 accept exit_above 5e-4 in their files, but
    sim4_auto runs with AUTO_SWITCHING's enter_below 1e-3: no hysteresis there, so the
    --set is a usage error, not five error rows."""
    import yaml

    for name in identify.SCENARIOS:
        doc = yaml.safe_load((ESTIMATE_SCENARIOS / f"{name}.yaml").read_text())
        switching = {"enter_below": 1e-5, "exit_above": 2e-5}
        doc["jem_controller"]["ros__parameters"]["switching"] = {
            **doc["jem_controller"]["ros__parameters"].get("switching", {}),
            **switching,
        }
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(UserError, match=r"sim4_auto.*hysteresis"):
        identify.controller_overrides(["switching.exit_above=5e-4"], tmp_path)


def test_evaluate_runs_with_a_controller_override(tmp_path):
    # A divergence check's limit no run can meet shows that the override reaches every run.
    out = tmp_path / "tight"
    res = _cli(
        "evaluate", "--out", str(out), "--end-time", "0.05", "--scenarios", str(SCENARIOS),
        "--set", "divergence.tau_limit=1e-6",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    rec = json.loads((out / "evaluation.json").read_text())
    assert rec["controller"] == {"divergence.tau_limit": 1e-6}
    for name in identify.SCENARIOS:
        row = rec["rows"][name]
        assert row["outcome"] == "diverged" and "limit 1e-06 N m" in row["reason"], row


def test_a_run_that_raised_dominates():
    rows = _paper()
    rows["sim2"] = {"outcome": "error", "reason": "boom"}
    f, terms = identify.objective(rows)
    assert terms == {"sim2.error": identify.ERROR_PENALTY} and f == identify.ERROR_PENALTY


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "jem_bringup.identify", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
    )


def test_short_search_logs_every_evaluation_and_resumes(tmp_path):
    out = tmp_path / "search"
    common = ["--out", str(out), "--end-time", "0.2", "--popsize", "2", "--workers", "1"]
    common += ["--scenarios", str(SCENARIOS)]
    first = _cli("search", "--budget", "2", *common)
    assert first.returncode == 0, first.stderr
    log = out / identify.EVALUATIONS_FILE
    recs = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["id"] for r in recs] == ["g000c00", "g000c01"]
    for r in recs:
        assert set(r["rows"]) == set(identify.SCENARIOS)
        assert all(row["outcome"] != "error" for row in r["rows"].values()), r["rows"]
        assert r["f"] == pytest.approx(identify.objective(r["rows"])[0])
        geometry.vector(r["x"])  # inside the box
    assert "[2/2]" in first.stderr
    # Resume with a larger budget: the two logged evaluations are replayed, one new runs.
    second = _cli("search", "--budget", "3", *common)
    assert second.returncode == 0, second.stderr
    assert "2 evaluations in the log" in second.stderr
    recs2 = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["id"] for r in recs2] == ["g000c00", "g000c01", "g001c00"]
    assert recs2[:2] == recs
    assert "[3/3]" in second.stderr and "[1/3]" not in second.stderr
    best = json.loads((out / identify.BEST_FILE).read_text())
    assert best["f"] == min(r["f"] for r in recs2)
    # The same budget again: nothing left to run.
    third = _cli("search", "--budget", "3", *common)
    assert third.returncode == 0 and len(log.read_text().splitlines()) == 3
    # Other settings in the same folder are refused.
    other = _cli("search", "--budget", "3", *common, "--seed", "5")
    assert other.returncode == 2 and len(other.stderr.strip().splitlines()) == 1
    settings = json.loads((out / identify.SETTINGS_FILE).read_text())
    assert settings["objective"] == identify.OBJECTIVE_VERSION
    assert settings["x0"] == pytest.approx(list(geometry.nominal()))


def test_search_starts_from_x0_with_the_torque_limit(tmp_path):
    start = REPO / "params" / "models" / "identified_g038c11.json"
    out = tmp_path / "from_x0"
    res = _cli(
        "search", "--budget", "1", "--popsize", "2", "--sigma0", "1e-9", "--x0", str(start),
        "--tau-limit", "5000", "--out", str(out), "--end-time", "0.05",
        "--scenarios", str(SCENARIOS),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    settings = json.loads((out / identify.SETTINGS_FILE).read_text())
    x0 = identify.read_params(start)
    assert settings["x0"] == pytest.approx(list(x0)) and settings["tau_limit"] == 5000.0
    (rec,) = identify.read_log(out / identify.EVALUATIONS_FILE)
    assert np.allclose(geometry.to_unit(rec["x"]), geometry.to_unit(x0), rtol=0, atol=1e-6)
    # The same folder with the public estimate's start is another search: refused.
    other = _cli(
        "search", "--budget", "1", "--popsize", "2", "--sigma0", "1e-9", "--tau-limit", "5000",
        "--out", str(out), "--end-time", "0.05", "--scenarios", str(SCENARIOS),
    )  # fmt: skip
    assert other.returncode == 2 and "other settings" in other.stderr


def test_urdf_of_a_parameter_file_loads(tmp_path):
    params = tmp_path / "p.json"
    params.write_text(json.dumps({"params": {"z67_angle": 0.5, "boom_mass_split": 10.0}}))
    urdf = tmp_path / "m.urdf"
    res = _cli("urdf", "--params", str(params), "--out", str(urdf))
    assert res.returncode == 0, res.stderr
    model = load_model(urdf)
    assert model.inertias[2].mass == pytest.approx(200.0)


@pytest.mark.parametrize(
    "args, words",
    [
        (["search", "--out", "X", "--budget", "0"], ["--budget"]),
        (["search", "--out", "X", "--budget", "2", "--end-time", "-1"], ["--end-time"]),
        (["search", "--out", "X", "--budget", "2", "--scenarios", "nowhere"], ["--scenarios"]),
        (["urdf", "--params", "missing.json", "--out", "m.urdf"], ["missing.json"]),
        (["evaluate", "--out", "X", "--params", "BAD"], ["--params"]),
        (["search", "--out", "X", "--budget", "2", "--x0", "BAD"], ["--x0", "boom_split"]),
        (["evaluate", "--out", "X", "--tau-limit", "0"], ["--tau-limit"]),
        (["evaluate", "--out", "X", "--set", "gains.G_M"], ["--set", "NAME=VALUE"]),
        (["evaluate", "--out", "X", "--set", "gains.G_M=[1,2"], ["--set", "YAML"]),
        (["evaluate", "--out", "X", "--set", "gains.GM=[1,1,1]"], ["--set", "gains.GM"]),
        (["evaluate", "--out", "X", "--set", "gains.G_M=[1,1]"], ["--set", "gains.G_M", "3"]),
        (["search", "--out", "X", "--budget", "2", "--sigma0", "2"], ["--sigma0"]),
        (["search", "--out", "X", "--budget", "2", "--popsize", "1"], ["--popsize"]),
        (["sensitivity", "--out", "X", "--steps", "0"], ["--steps"]),
        (["sensitivity", "--out", "X", "--params", "BAD"], ["--params", "boom_split"]),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, words):
    (tmp_path / "BAD").write_text(json.dumps({"params": {"boom_split": 9.0}}))
    args = [
        a if a not in ("X", "BAD", "missing.json", "m.urdf") else str(tmp_path / a) for a in args
    ]
    res = _cli(*args)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), res.stderr
    assert not (tmp_path / "X").exists()  # refused before anything is written


def test_evaluate_writes_its_record_and_a_bag_per_scenario(tmp_path):
    out = tmp_path / "best"
    res = _cli("evaluate", "--out", str(out), "--end-time", "0.05", "--scenarios", str(SCENARIOS))
    assert res.returncode == 0, res.stderr
    rec = json.loads((out / "evaluation.json").read_text())
    assert set(rec["rows"]) == set(identify.SCENARIOS) and "f =" in res.stdout
    for name in identify.SCENARIOS:
        summary = json.loads((out / name / "summary.json").read_text())
        # The bag's summary is the run the record scored (the public estimate's parameters
        # in restricted_printed: Sim 1 diverges at 0.024 s, the others run the 0.05 s).
        assert summary["scenario"] == name and 0.0 < summary["sim_time_s"] <= 0.05
        assert summary["sim_time_s"] == rec["rows"][name]["sim_time_s"]
        assert (out / name / "metadata.yaml").is_file()


def test_sensitivity_scan_writes_every_move(tmp_path):
    out = tmp_path / "sens"
    res = _cli(
        "sensitivity", "--out", str(out), "--end-time", "0.05", "--steps", "0.5",
        "--scenarios", str(SCENARIOS),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = json.loads((out / "sensitivity.json").read_text())
    ids = {r["id"] for r in data["evaluations"]}
    # Every parameter moved half its range down and up where that stays in the box.
    for name, u in zip(geometry.NAMES, geometry.to_unit(geometry.nominal()), strict=True):
        assert (f"{name}-0.5" in ids) == (u >= 0.5) and (f"{name}+0.5" in ids) == (u <= 0.5)
    assert set(data["result"]["params"]) == set(geometry.NAMES)
    assert "| boom_split |" in res.stdout


MODELS = REPO / "params" / "models"


@pytest.mark.parametrize("path", sorted(MODELS.glob("*.json")), ids=lambda p: p.stem)
def test_model_files_are_documented_vectors_inside_the_box(path):
    """The models the docs cite (identified ones and search starts): every parameter named,
    inside its bounds (read_params refuses anything else), with where they came from."""
    data = json.loads(path.read_text())
    assert data["about"] and data["source"].startswith("jem_identify ")
    assert set(data["params"]) == set(geometry.NAMES)
    x = identify.read_params(path)
    assert not np.allclose(x, geometry.nominal())


def test_identified_model_fails_sim1_at_a_det_a_crossing_near_10_s():
    """The one statement the best model meets in the search and at 40 s alike (docs/
    identification.md): rmc diverges near 10 s, within 0.5 s of a det A sign change."""
    x = identify.read_params(MODELS / "identified_g038c11.json")
    sample = {"id": "sim1", "scenario": str(SCENARIOS / "sim1.yaml"), "end_time": 12.0}
    row = identify.scenario_task({**sample, "model": list(x)})
    assert row["outcome"] == "diverged", row.get("reason")
    assert 10.0 < row["diverged_at"] < 11.0
    assert any(0.0 < row["diverged_at"] - c < 0.5 for c in row["det_a_crossings_s"]), row


# model -> (file, horizon [s]): g003c06 meets all five to the identification's 25 s,
# g006c10 over the paper's 40 s (docs/identification.md, section 6).
IDENTIFIED = {
    "g003c06": (MODELS / "identified_g003c06.json", 25.0),
    "g006c10": (MODELS / "identified_g006c10.json", 40.0),
}


@pytest.fixture(scope="module", params=sorted(IDENTIFIED))
def identified_runs(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[dict, Path, float]:
    """The five scenarios on an identified model to its horizon, with bags."""
    name = request.param
    path, horizon = IDENTIFIED[name]
    out = tmp_path_factory.mktemp("identified")
    (rec,) = identify.evaluate_many(
        [(name, identify.read_params(path))],
        scenario_dir=SCENARIOS,
        end_time=horizon,
        workers=2,
        bag_dir=out,
    )
    return rec, out / name, horizon


def _status(bag: Path) -> np.ndarray:
    from jem_msgs_py import status as st
    from jem_msgs_py.bag import BagReader

    with BagReader(bag) as reader:
        rows = [m.message.data for m in reader.decoded(["/jem/controller/status"])]
    return np.array(rows).reshape(-1, st.SIZE)


def _modes(bag: Path) -> list[tuple[float, str]]:
    from jem_msgs_py.bag import BagReader

    with BagReader(bag) as reader:
        return [
            (m.log_time_ns * 1e-9, m.message.data) for m in reader.decoded(["/jem/controller/mode"])
        ]


def test_identified_model_meets_the_five_outcomes(identified_runs) -> None:
    """The paper's section 5 outcomes on an identified model, to its horizon, from the
    runs' summaries (the objective's terms, each zero) and their bags."""
    from jem_msgs_py import status as st

    rec, bags, horizon = identified_runs
    assert rec["f"] == 0.0 and all(identify.outcomes(rec["terms"]).values()), rec["terms"]
    summaries = {n: json.loads((bags / n / "summary.json").read_text()) for n in identify.SCENARIOS}
    # Sim 1 (rmc) fails near 10 s, just past a det A sign change (from its bag's status).
    sim1 = summaries["sim1"]
    assert 9.0 <= sim1["diverged_at"] <= 11.0
    status = _status(bags / "sim1")
    sign = np.sign(status[:, st.DET_A])
    flips = status[1:, st.SIM_TIME][sign[1:] * sign[:-1] < 0]
    assert len(flips) and 0.0 < sim1["diverged_at"] - flips[-1] <= 0.5, flips
    # Sim 2 (vsc, 1 m) completes with small deflections.
    assert summaries["sim2"]["completed"] and summaries["sim2"]["path_progress"] == 1.0
    sim2_deg = math.degrees(max(summaries["sim2"]["max_deflection_rad"]))
    assert sim2_deg < identify.SIM2_DEFLECTION_DEG
    # Sim 3 (vsc, 3 m) fails near 15 s where its switching measure is at its lowest,
    # below 1e-3: the restricted vsc blowing up at det A = 0.
    sim3 = summaries["sim3"]
    assert 14.0 <= sim3["diverged_at"] <= 16.0 and sim3["path_progress"] < 1.0
    status = _status(bags / "sim3")
    k = int(np.argmin(status[:, st.MEASURE]))
    assert status[k, st.MEASURE] < identify.MEASURE_SINGULAR
    assert 0.0 <= sim3["diverged_at"] - status[k, st.SIM_TIME] <= 0.5
    sim3_deflection = max(sim3["max_deflection_rad"])
    # Sim 4 (mcc from 8 to 15 s) and sim4_auto pass the singularity and complete the 3 m
    # path with deflections no larger than Sim 3's; each spends a stretch in mcc.
    for name in ("sim4", "sim4_auto"):
        summary = summaries[name]
        assert summary["completed"] and summary["path_progress"] == 1.0, name
        assert summary["sim_time_s"] == pytest.approx(horizon), name  # holds to the end
        assert max(summary["max_deflection_rad"]) <= sim3_deflection, name
        assert summary["switch_intervals"], name
        assert any(mode == "mcc" for _, mode in _modes(bags / name)), name
    t_in, t_out = summaries["sim4"]["switch_intervals"][0]
    assert t_in == pytest.approx(8.0) and t_out == pytest.approx(15.0, abs=2e-3)
