"""Smoke runs of every bench and study script: a refactor must not break them unnoticed.

Each script runs as a subprocess in its short mode (``--smoke`` or a short duration) and
writes only into the test's tmp dir (never ``bench/results.json`` or ``docs/figures``).
The checks are that it exits 0 and produced its output; the figures of a smoke run mean
nothing, so no timing is asserted.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import REPO_ROOT, ros_env

BENCH = REPO_ROOT / "bench"
STUDY = REPO_ROOT / "docs" / "scripts"
NUMBER = r"-?\d+(\.\d+)?"


def _run(
    script: Path, *args: str, env: dict[str, str] | None = None, timeout: float = 120.0
) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(
        [sys.executable, str(script), *args],
        env=env,
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    print(proc.stdout)  # the figures, for `pytest -s`
    assert proc.returncode == 0, f"{script.name} exited {proc.returncode}:\n{proc.stderr[-2000:]}"
    return proc


@pytest.mark.parametrize(
    "name,figure",
    [
        ("bench_offline", rf"^vsc: +{NUMBER} steps/s \(51 steps\)$"),
        ("bench_plant", rf"^plant steps/s \(RK4, 1 sub-step\): +{NUMBER}$"),
        ("bench_controller", rf"^mcc +median +{NUMBER} us +p95 +{NUMBER} us +\(20 steps\)$"),
        ("bench_bag", rf"^write_msgs_per_s +{NUMBER}$"),
        ("bench_host_jitter", rf"^\| plant_step \| 200 \| {NUMBER} \| {NUMBER} \|"),
    ],
    ids=lambda v: v if v.startswith("bench_") else "",
)
def test_offline_bench_smoke(name: str, figure: str) -> None:
    out = _run(BENCH / f"{name}.py", "--smoke").stdout
    assert re.search(figure, out, re.M), out


def test_bench_sweep_smoke() -> None:
    """bench_sweep: two local Dask clusters (1 and 2 workers) over a few 0.2 s runs."""
    out = _run(BENCH / "bench_sweep.py", "--smoke", timeout=300.0).stdout
    for name in ("scaling_2_vs_1", "runs_per_10_min", "engine_overhead"):
        assert re.search(rf"^{name} +{NUMBER}$", out, re.M), out
    assert re.search(r"^outcomes +completed$", out, re.M), out


def test_sweep_demo_spec_runs_and_reports(tmp_path: Path) -> None:
    """make sweep-demo's spec, cut to 0.2 s runs: the table and the figures."""
    import yaml

    spec = yaml.safe_load((REPO_ROOT / "params" / "sweeps" / "demo.yaml").read_text())
    spec["end_time"] = 0.2
    spec["scenario"] = str(REPO_ROOT / "params" / "sweeps" / spec["scenario"])
    path = tmp_path / "demo.yaml"
    path.write_text(yaml.safe_dump(spec))
    exe = Path(sys.executable).parent / "jem_sweep"
    out = tmp_path / "demo"
    stdout = []
    for args in (["run", str(path), "--out", str(out), "--quiet"], ["report", str(out)]):
        proc = subprocess.run(
            [str(exe), *args], capture_output=True, text=True, timeout=300, check=False
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        stdout.append(proc.stdout)
    assert "demo: 8 samples (8 completed)" in stdout[0], stdout[0]
    assert (out / "table.parquet").is_file()
    assert (out / "report" / "success_rate.png").stat().st_size > 1000


@pytest.mark.ros
def test_run_all_smoke_writes_every_figure(tmp_path: Path, ros_domain: int) -> None:
    """``make bench`` end to end: every bench loads and runs, every figure is filled."""
    committed = BENCH / "results.json"  # the committed figures of the last real run
    before = committed.read_bytes() if committed.exists() else None
    out = tmp_path / "results.json"
    _run(BENCH / "run_all.py", "--smoke", "--out", str(out), env=ros_env(ros_domain))
    results = json.loads(out.read_text())
    assert results["smoke"] is True
    errors = {k: v["error"] for k, v in results.items() if isinstance(v, dict) and "error" in v}
    assert not errors
    # Every target has its figure; the others are context: the Python reference's step
    # times measured beside the compiled ones, the jitter maximum, the recorder's rate.
    assert set(results["figures"]) == set(results["targets"]) | {
        "realtime_jitter_max_us",
        "recorder_msgs_per_s",
        "controller_step_us_reference",
        "plant_step_us_reference",
        "host_jitter_p99_us",
    }
    assert all(v is not None for v in results["figures"].values()), results["figures"]
    assert (committed.read_bytes() if committed.exists() else None) == before


@pytest.mark.ros
def test_bench_plant_node_smoke(ros_domain: int) -> None:
    out = _run(BENCH / "bench_plant_node.py", "--smoke", env=ros_env(ros_domain)).stdout
    assert re.search(rf"^  lockstep_steps_per_s +{NUMBER}$", out, re.M), out
    assert re.search(r"^  realtime_steps +[1-9]\d*$", out, re.M), out


def test_bench_graph_cli_smoke_arguments(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    """``bench_graph.py --smoke`` hands SMOKE to the runs (run_all's smoke run covers the
    runs themselves) and passes the argument checks a 2 s realtime run would fail."""
    monkeypatch.syspath_prepend(str(BENCH))
    import bench_graph

    calls: list[tuple[str, tuple, dict]] = []
    monkeypatch.setattr(bench_graph, "run", lambda *a, **k: calls.append(("run", a, k)) or {})
    monkeypatch.setattr(
        bench_graph, "realtime", lambda *a, **k: calls.append(("realtime", a, k)) or {"x": 1}
    )
    assert bench_graph.main(["--smoke"]) == 0
    assert bench_graph.main(["--smoke", "--realtime-only"]) == 0
    assert bench_graph.main(["--realtime-s", "2"]) == 2  # without --smoke: too short
    assert bench_graph.main(["--smoke", "--realtime-only", "--rt-priority", "7"]) == 0
    assert bench_graph.main(["--smoke", "--rt-priority", "100"]) == 2  # SCHED_FIFO is 1..99
    assert bench_graph.main(["--smoke", "--rt-priority", "7"]) == 2  # realtime runs only
    assert bench_graph.main(["--smoke", "--pin-cpus"]) == 2  # realtime runs only
    assert bench_graph.main(["--smoke", "--realtime-only", "--pin-cpus"]) == 0
    smoke = dict(bench_graph.SMOKE)
    seconds = smoke.pop("realtime_s")
    assert calls[0] == ("run", (seconds,), smoke)
    smoke.pop("lockstep_s")
    assert calls[1][0] == "realtime" and calls[1][1][1:] == (seconds,)
    assert calls[1][2] == {**smoke, "rt_priority": 0, "pin_cpus": False}
    assert calls[2][2] == {**smoke, "rt_priority": 7, "pin_cpus": False}
    assert calls[3][2] == {**smoke, "rt_priority": 0, "pin_cpus": True}
    assert len(calls) == 4
    assert re.search(r"^x +1$", capsys.readouterr().out, re.M)


@pytest.mark.ros
def test_soak_smoke(tmp_path: Path, ros_domain: int) -> None:
    # The soft tuning tolerates a loaded host: the run itself must pass.
    out = tmp_path / "soak.json"
    args = ("--smoke", "--gains", "soft", "--json", str(out))
    _run(BENCH / "soak.py", *args, env=ros_env(ros_domain))
    fig = json.loads(out.read_text())
    assert fig["problems"] == [] and fig["states_published"] > 0
    assert set(fig["memory"]) == {"jem_recorder", "jem_controller", "jem_plant"}
    assert fig["gains"] == "soft" and fig["completed"] is None


@pytest.mark.ros
def test_soak_smoke_with_the_papers_gains(tmp_path: Path, ros_domain: int) -> None:
    # With the paper's gains, 2 s of realtime on a busy host may diverge (exit 1, the soak
    # then says why); what is checked is that the run's summary reached the verdict.
    out = tmp_path / "soak.json"
    cmd = [sys.executable, str(BENCH / "soak.py"), "--smoke", "--json", str(out)]
    proc = subprocess.run(cmd, env=ros_env(ros_domain), capture_output=True, text=True)
    fig = json.loads(out.read_text())
    assert fig["gains"] == "paper" and isinstance(fig["completed"], bool)
    assert 0.0 <= fig["answered_in_cycle_fraction"] <= 1.0
    assert proc.returncode == (1 if fig["problems"] else 0), proc.stderr
    if fig["diverged_at"] is not None:
        assert f"the controller diverged at {fig['diverged_at']:.3f} s" in fig["problems"]


def test_soak_verdict_fails_a_diverged_or_safe_state_run(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(BENCH))
    import soak

    fig = {
        "gains": "paper",
        "completed": True,
        "diverged_at": None,
        "died": {},
        "exit_codes": {"jem_plant": 0},
        "bag_lost_states": {"/jem/joint_states": 0},
        "efforts_in_bag": 10,
        "efforts_received_by_plant": 10,
        "plant_counters": {"safe_state_entries": "0"},
        "memory": {"jem_plant": {"growth_mb": 0.5}},
    }
    assert soak.verdict(fig, 5.0) == []
    assert soak.verdict({**fig, "completed": False, "diverged_at": 3.25}, 5.0) == [
        "the controller diverged at 3.250 s"
    ]
    assert soak.verdict({**fig, "plant_counters": {"safe_state_entries": "2"}}, 5.0) == [
        "the plant entered its safe state 2 times"
    ]
    assert soak.verdict({**fig, "memory": {"jem_plant": {"growth_mb": 6.0}}}, 5.0) == [
        "jem_plant grew 6.0 MB (> 5.0 MB)"
    ]


@pytest.mark.ros
def test_bench_hil_smoke(ros_domain: int) -> None:
    out = _run(BENCH / "bench_hil.py", "--smoke", env=ros_env(ros_domain)).stdout
    assert re.search(rf"^stepped HIL loop: {NUMBER} steps/s \(101 steps", out, re.M), out
    assert "bridge latency" in out


def test_reproduce_smoke(tmp_path: Path) -> None:
    figures = tmp_path / "figures"
    out = _run(
        STUDY / "reproduce.py",
        "--end-time",
        "0.05",
        "--bags",
        str(tmp_path / "bags"),
        "--figures",
        str(figures),
    ).stdout
    assert sorted(p.name for p in figures.iterdir()) == [
        "fig4_sim1_vs_sim2.png",
        "fig5_sim3_vs_sim4.png",
        "fig5_sim3_vs_sim4_auto.png",
    ]
    for name in ("sim1", "sim2", "sim3", "sim4", "sim4_auto"):
        assert re.search(rf"^\| {name} \| \w+ \| completes \|", out, re.M), out


def test_reproduce_on_the_estimate_folder_smoke(tmp_path: Path) -> None:
    """--scenarios params/scenarios/estimate --label estimate: the public estimate's runs."""
    figures, bags = tmp_path / "figures", tmp_path / "bags"
    args = ["--scenarios", str(REPO_ROOT / "params" / "scenarios" / "estimate")]
    args += ["--label", "estimate", "--end-time", "0.05", "--bags", str(bags)]
    out = _run(STUDY / "reproduce.py", *args, "--figures", str(figures)).stdout
    assert sorted(p.name for p in figures.iterdir()) == [
        "fig4_estimate_sim1_vs_sim2.png",
        "fig5_estimate_sim3_vs_sim4.png",
        "fig5_estimate_sim3_vs_sim4_auto.png",
    ]
    for name in ("sim1", "sim2", "sim3", "sim4", "sim4_auto"):
        assert list((bags / "estimate" / name).glob("*.mcap")), name
        assert re.search(rf"^\| {name} \| \w+ \| completes \|", out, re.M), out


def test_reproduce_on_a_parameter_file_smoke(tmp_path: Path) -> None:
    """--params: the identified model's five runs, bags and figures under the label."""
    figures, bags = tmp_path / "figures", tmp_path / "bags"
    model = REPO_ROOT / "params" / "models" / "identified_g038c11.json"
    args = ["--params", str(model), "--label", "ident", "--end-time", "0.05"]
    out = _run(STUDY / "reproduce.py", *args, "--bags", str(bags), "--figures", str(figures)).stdout
    assert sorted(p.name for p in figures.iterdir()) == [
        "fig4_ident_sim1_vs_sim2.png",
        "fig5_ident_sim3_vs_sim4.png",
        "fig5_ident_sim3_vs_sim4_auto.png",
    ]
    for name in ("sim1", "sim2", "sim3", "sim4", "sim4_auto"):
        summary = json.loads((bags / "ident" / name / "summary.json").read_text())
        assert summary["sim_time_s"] == pytest.approx(0.05)
        assert list((bags / "ident" / name).glob("*.mcap")), name
        assert re.search(rf"^\| {name} \| \w+ \| completes \|", out, re.M), out
    assert "laws in restricted_printed; objective f = " in out, out
    # 0.05 s of each run: every run completes, so only the "completes" statements hold.
    assert "- sim2 completes, deflection < 0.5 deg: holds" in out, out
    assert "- sim1 fails near 10 s at a det A crossing: does not hold" in out, out


@pytest.mark.parametrize(
    ("option", "words"),
    [("--params", "boom_split"), ("--scenarios", "no sim2.yaml")],
)
def test_reproduce_refuses_bad_input_in_one_line(tmp_path: Path, option: str, words: str) -> None:
    """A parameter file out of bounds; a scenario folder without the five files."""
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"params": {"boom_split": 9.0}}))
    (tmp_path / "sim1.yaml").write_text("jem_plant:\n  ros__parameters: {}\n")
    value = bad if option == "--params" else tmp_path
    res = subprocess.run(
        [sys.executable, str(STUDY / "reproduce.py"), option, str(value)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 2 and words in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_singularity_study_smoke(tmp_path: Path) -> None:
    fig = tmp_path / "study.png"
    args = ["--end-time", "0.05", "--sample-every", "10", "--sims", "2,4", "--quiet"]
    out = _run(STUDY / "singularity_study.py", *args, "--figure", str(fig)).stdout
    assert fig.stat().st_size > 0
    assert "Sim 4 (mcc, 3 m): measures" in out
    assert re.search(rf"^vib_growth +{NUMBER}e[+-]\d+", out, re.M), out


def test_measure_study_smoke(tmp_path: Path) -> None:
    csv_dir, fig = tmp_path / "csv", tmp_path / "measures.png"
    args = ["--t-end", "0.05", "--sims", "sim2", "sim4", "--csv", str(csv_dir), "--plot", str(fig)]
    out = _run(STUDY / "measure_study.py", *args).stdout
    assert re.search(r"^== sim2: completed", out, re.M) and "== sim4: completed" in out, out
    assert fig.stat().st_size > 0
    rows = (csv_dir / "sim4.csv").read_text().splitlines()
    assert rows[0].startswith("t,mode,") and len(rows) == 1 + 6  # header, t = 0..0.05 s


def test_param_tables_regenerates_a_copy(tmp_path: Path) -> None:
    doc = tmp_path / "interfaces.md"
    current = (REPO_ROOT / "docs" / "interfaces.md").read_text()
    stale = re.sub(
        r"(<!-- BEGIN params jem_plant -->\n).*?(\n<!-- END params jem_plant -->)",
        r"\1| stale |\2",
        current,
        flags=re.S,
    )
    assert stale != current
    doc.write_text(stale)
    check = subprocess.run(
        [sys.executable, str(STUDY / "param_tables.py"), "--doc", str(doc), "--check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert check.returncode == 1 and "out of date" in check.stdout
    _run(STUDY / "param_tables.py", "--doc", str(doc))
    assert doc.read_text() == current


def test_mcc_study_smoke() -> None:
    args = ["--end-time", "0.05", "--sample-every", "10"]
    out = _run(STUDY / "mcc_study.py", *args).stdout
    assert "scenario: sim4.yaml, 0.05 s" in out, out
    assert re.search(rf"over the run: median {NUMBER}", out), out
    window = r"^ +0 - +5 s +\d+\.\d{3} +\d+\.\d{3} +0 +[-+.e\d]+ +[-+.e\d]+ +[-+.e\d]+$"
    assert re.search(window, out, re.M), out


def test_mcc_study_on_a_parameter_file_smoke() -> None:
    """--params: the identified model, restricted_printed; its own line and the windows."""
    model = REPO_ROOT / "params" / "models" / "identified_g038c11.json"
    args = ["--params", str(model), "--end-time", "0.05", "--sample-every", "10"]
    out = _run(STUDY / "mcc_study.py", *args).stdout
    assert "scenario: sim4.yaml, 0.05 s" in out, out
    assert f"model: {model}, null_space restricted_printed" in out, out
    assert re.search(rf"over the run: median {NUMBER}", out), out
    window = r"^ +0 - +5 s +\d+\.\d{3} +\d+\.\d{3} +0 +[-+.e\d]+ +[-+.e\d]+ +[-+.e\d]+$"
    assert re.search(window, out, re.M), out
    assert re.search(rf"^last sample 0.04 s: det A {NUMBER}", out, re.M), out


def test_mcc_study_power_balance_closes() -> None:
    """The power into the macro vibration: measured = commanded + D_mc + coupling, and with
    restricted_printed (which meets (22) for the null-space motion) commanded = vsc's
    damping + the end-effector reaction. A term missed or mis-signed breaks one of the two."""
    model = REPO_ROOT / "params" / "models" / "identified_g003c06.json"
    args = ["--params", str(model), "--end-time", "1", "--sample-every", "1"]
    out = _run(STUDY / "mcc_study.py", *args).stdout
    cell = r"-?\d+(?:\.\d+)?(?:e[-+]\d+)?"
    assert "   measured  commanded" in out, out
    table = out.split("   measured  commanded", 1)[1]  # the power table, after its header
    row = re.search(rf"^ +0 - +5 s((?: +{cell}){{6}})$", table, re.M)
    assert row, out
    measured, commanded, vsc, ee, d_mc, coupling = (float(c) for c in row.group(1).split())
    assert abs(measured) > 1e-4 and abs(ee) > 1e-4, out  # not a balance of zeros
    assert measured == pytest.approx(commanded + d_mc + coupling, rel=0.03), out
    assert commanded == pytest.approx(vsc + ee, rel=0.03), out


def test_mcc_study_tau_limit_lets_the_run_go_on_to_the_plant_bound() -> None:
    """--tau-limit: the restricted Sim 2 on the public estimate diverges at 0.023 s on the
    100 N m check; lifted, it runs on until the plant refuses an effort beyond 10 kN m."""
    scenario = REPO_ROOT / "params" / "scenarios" / "estimate" / "sim2_restricted.yaml"
    args = ["--scenario", str(scenario)]
    args += ["--end-time", "0.1"]
    checked = _run(STUDY / "mcc_study.py", *args).stdout
    assert re.search(r"^diverged: t=0\.0\d\d s: torque", checked, re.M), checked
    assert checked.index("model:") < checked.index("diverged:"), checked  # after the header
    lifted = _run(STUDY / "mcc_study.py", *args, "--tau-limit", "1e6").stdout
    assert "diverged:" not in lifted, lifted
    assert re.search(r"^plant refuses the effort at 0\.0\d\d s: effort of joint", lifted, re.M)
    assert re.search(r"^det A sign changes \(sampled\) \[s\]: ", lifted, re.M), lifted


def test_foxglove_layout_is_the_committed_one(tmp_path: Path) -> None:
    """The layout script writes the file the README points to, with the panels it names."""
    out = tmp_path / "layout.json"
    _run(STUDY / "foxglove_layout.py", "-o", str(out))
    committed = REPO_ROOT / "docs" / "foxglove" / "jem_layout.json"
    assert out.read_text() == committed.read_text(), "run docs/scripts/foxglove_layout.py"
    text = out.read_text()
    layout = json.loads(text)
    assert set(layout["userScripts"]) == {"deflection", "paths"}
    for needle in ('"/robot_description"', "/jem/controller/status.data[2]", ".data[1]"):
        assert needle in text, needle
    assert "/jem/controller/mode.data" in text
    kinds = sorted(re.findall(r'"panelType": "(\w+)"', text))
    assert kinds == ["Plot", "Plot", "Plot", "StateTransitions", "ThreeDee"]
