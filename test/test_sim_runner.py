"""jem_sim's parts that need no long run: scenarios, process groups, the CLI's errors,
the summary from synthetic records, the launch file; and Ctrl-C of a ROS-graph run."""

from __future__ import annotations

import ast
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from helpers import PARAMS_DIR, REPO_ROOT, ros_env, run_cli, script

from jem_bringup.runner import summary as sm
from jem_bringup.runner.plant_setup import plant_setup
from jem_bringup.runner.procs import ManagedProcess
from jem_bringup.runner.recording import recorded_topics
from jem_bringup.runner.scenario import ScenarioError, load_scenario
from jem_controller.controller_params import SPECS as CONTROLLER_SPECS
from jem_controller.controller_params import build_config, resolve_values
from jem_dynamics_sim.plant_config import PLANT_SPECS
from jem_msgs_py import status as st
from jem_msgs_py import topics
from jem_msgs_py.convert import make_joint_state, make_status
from jem_msgs_py.params import check_params_file
from jem_msgs_py.recorder_node import SPECS as RECORDER_SPECS

SCENARIOS = PARAMS_DIR / "scenarios"
# Section 5.1 of the paper: law, path length [m], switching.
PAPER = {
    "sim1": ("rmc", 1.0, "none"),
    "sim2": ("vsc", 1.0, "none"),
    "sim3": ("vsc", 3.0, "none"),
    "sim4": ("mcc", 3.0, "manual"),
    "sim4_auto": ("mcc", 3.0, "auto"),
}


# -- scenarios ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(PAPER))
def test_scenario_is_a_params_file_for_every_node(name: str) -> None:
    path = SCENARIOS / f"{name}.yaml"
    for node, specs in (
        (topics.PLANT_NODE, PLANT_SPECS),
        (topics.CONTROLLER_NODE, CONTROLLER_SPECS),
        (topics.RECORDER_NODE, RECORDER_SPECS),
    ):
        check_params_file(str(path), node, specs, topics.DEFAULT_NAMESPACE)  # raises if wrong
    sc = load_scenario(path)
    cfg = build_config(resolve_values(sc.controller))
    law, length, switching = PAPER[name]
    assert (cfg.law, cfg.path.length_m, cfg.switching.mode) == (law, length, switching)
    assert np.array_equal(cfg.path.direction, [0.0, 0.0, 1.0]) and cfg.path.duration_s == 20.0
    if switching == "manual":
        assert (cfg.switching.t_in, cfg.switching.t_out) == (8.0, 15.0)
    setup = plant_setup(sc.plant)
    assert setup.end_time_s == 40.0 and setup.dt_ns == 1_000_000 and setup.n_states == 40_001
    assert sc.plant["lockstep_min_subscribers"] == 2
    # The plant's bound is above the controller's: a divergence, not a rejection, ends a run.
    assert np.all(setup.config.plant.torque_limit > cfg.divergence.tau_limit)
    assert set(recorded_topics(sc.recorder)) >= {
        topics.resolve(topics.JOINT_STATES),
        topics.resolve(topics.MOTOR_STATES),
        topics.resolve(topics.STATUS),
        topics.DIAGNOSTICS,
    }


def test_scenario_errors_are_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("jem_plant:\n  ros__parameters: {end_time: 1.0}\n")
    with pytest.raises(ScenarioError, match="missing section 'jem_controller'"):
        load_scenario(bad)
    bad.write_text("jem_plant: [1, 2\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.yaml")


# -- process groups ---------------------------------------------------------------------------

_IGNORE = "import signal, time; {sigs}print('ready', flush=True); time.sleep(60)"


def _child(tmp_path: Path, code: str) -> ManagedProcess:
    out = open(tmp_path / "child.out", "wb")  # noqa: SIM115 (the child owns it)
    proc = ManagedProcess("child", [sys.executable, "-c", code], stdout=out.fileno())
    proc.start()
    out.close()
    deadline = time.monotonic() + 10
    while b"ready" not in (tmp_path / "child.out").read_bytes():
        assert time.monotonic() < deadline
        time.sleep(0.02)
    return proc


@pytest.mark.parametrize(
    ("ignored", "expected"),
    [
        ("", -signal.SIGINT),
        ("signal.signal(signal.SIGINT, signal.SIG_IGN); ", -signal.SIGTERM),
        (
            "signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "signal.signal(signal.SIGTERM, signal.SIG_IGN); ",
            -signal.SIGKILL,
        ),
    ],
)
def test_stop_escalates_sigint_sigterm_sigkill(tmp_path: Path, ignored: str, expected: int) -> None:
    proc = _child(tmp_path, _IGNORE.format(sigs=ignored))
    assert proc.stop((0.5, 0.5)) == expected


def test_a_node_gets_sigint_even_if_the_runner_ignores_it(tmp_path: Path) -> None:
    """A runner started with SIGINT ignored (``nohup jem_sim ... &`` from a script) must
    not pass that on: the node still stops on the first, polite signal."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        proc = _child(tmp_path, _IGNORE.format(sigs=""))
    finally:
        signal.signal(signal.SIGINT, previous)
    assert proc.stop((0.5, 0.5)) == -signal.SIGINT


def test_stop_leaves_no_grandchild(tmp_path: Path) -> None:
    pid_file = tmp_path / "grandchild.pid"
    code = (
        "import subprocess, sys, time, signal; "
        "signal.signal(signal.SIGINT, lambda *a: sys.exit(0)); "
        "p = subprocess.Popen(['sleep', '60']); "
        f"open({str(pid_file)!r}, 'w').write(str(p.pid)); "
        "print('ready', flush=True); time.sleep(60)"
    )
    proc = _child(tmp_path, code)
    grandchild = int(pid_file.read_text())
    assert proc.stop((2.0, 2.0)) == 0  # the leader exits on SIGINT, its child would stay
    deadline = time.monotonic() + 5
    while Path(f"/proc/{grandchild}").exists():
        status = Path(f"/proc/{grandchild}/stat").read_text().split()[2]
        if status == "Z":  # killed, waiting to be reaped by init
            break
        assert time.monotonic() < deadline, "grandchild survived"
        time.sleep(0.05)


def test_nodes_die_with_a_killed_runner(tmp_path: Path) -> None:
    pid_file = tmp_path / "child.pid"
    runner = (
        "import sys, time; from jem_bringup.runner.procs import ManagedProcess; "
        "p = ManagedProcess('child', ['sleep', '60']); p.start(); "
        f"open({str(pid_file)!r}, 'w').write(str(p.pid)); time.sleep(60)"
    )
    parent = subprocess.Popen([sys.executable, "-c", runner])
    try:
        deadline = time.monotonic() + 20
        while not pid_file.exists() or not pid_file.read_text():
            assert time.monotonic() < deadline and parent.poll() is None
            time.sleep(0.05)
        child = int(pid_file.read_text())
        parent.kill()  # SIGKILL: the runner cannot stop anything itself
        parent.wait(timeout=10)
        deadline = time.monotonic() + 5
        while Path(f"/proc/{child}").exists():
            if Path(f"/proc/{child}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                break
            assert time.monotonic() < deadline, "the node outlived its runner"
            time.sleep(0.05)
    finally:
        if parent.poll() is None:
            parent.kill()


# -- the CLI's errors ---------------------------------------------------------------------------


def _one_line_exit_2(res: subprocess.CompletedProcess[str], needle: str) -> None:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert len(lines) == 1 and needle in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_cli_bad_input(tmp_path: Path) -> None:
    out = str(tmp_path / "out")
    sim2 = str(SCENARIOS / "sim2.yaml")
    _one_line_exit_2(run_cli("jem_sim", "run", str(tmp_path / "x.yaml"), "--out", out), "not found")
    hil_offline = run_cli("jem_sim", "run", sim2, "--out", out, "--plant", "hil", "--offline")
    _one_line_exit_2(hil_offline, "hil")
    _one_line_exit_2(run_cli("jem_sim", "run", sim2, "--out", out, "--end-time", "-1"), "end-time")
    doc = yaml.safe_load(Path(sim2).read_text())
    doc["jem_controller"]["ros__parameters"]["gains"] = {"K_p": [1.0]}
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    _one_line_exit_2(run_cli("jem_sim", "run", str(bad), "--out", out), "gains.K_p")
    doc["jem_controller"]["ros__parameters"] = {"lawn": "vsc"}
    bad.write_text(yaml.safe_dump(doc))
    _one_line_exit_2(run_cli("jem_sim", "run", str(bad), "--out", out), "lawn")
    res = run_cli("jem_sim", "--help")
    assert res.returncode == 0 and "run" in res.stdout


# -- the summary ----------------------------------------------------------------------------------


def _records(modes: list[int], diverge_at: int | None, reason: str = "torque beyond the limit"):
    """Synthetic bag records: states with a deflection ramp, a status per step."""
    recs = []
    for k, mode in enumerate(modes):
        ns = k * 1_000_000
        q = np.zeros(12)
        q[:3] = [0.0, -1e-4 * k, 2e-4 * k]  # output side [rad]; motor side held at 0
        recs.append((sm.T_JOINT_STATES, make_joint_state(ns, topics.JOINT_NAMES, q, q, q)))
        zeros = np.zeros(12)
        recs.append((sm.T_MOTOR_STATES, make_joint_state(ns, topics.JOINT_NAMES, zeros, q, q)))
        row = np.zeros(st.SIZE)
        row[st.MODE], row[st.SIM_TIME] = mode, k * 1e-3
        row[st.EE_POS_ERROR], row[st.EE_ORI_ERROR] = 1e-6 * k, 1e-5 * k
        row[st.PATH_PROGRESS] = k / 100
        if diverge_at is not None and k == diverge_at:
            row[st.DIVERGED], row[st.EE_POS_ERROR] = 1.0, 9.0
            diag = DiagnosticArray(
                status=[DiagnosticStatus(level=bytes([2]), name="jem_controller", message=reason)]
            )
            recs.append((sm.T_DIAGNOSTICS, diag))
        recs.append((sm.T_STATUS, make_status(row)))
        if diverge_at is not None and k == diverge_at:
            break
    return recs


def _summary(records, end_time_s: float = 0.009, **kw):
    return sm.summarize_messages(
        records,
        scenario="x",
        law="mcc",
        path_length_m=3.0,
        end_time_s=end_time_s,
        dt_s=1e-3,
        wall_s=0.5,
        **kw,
    )


def test_summary_of_a_completed_run_with_switches() -> None:
    v, m = int(st.Mode.VSC), int(st.Mode.MCC)
    s = _summary(_records([v, v, m, m, m, v, v, m, m, m], None))
    assert s["completed"] and s["diverged_at"] is None and s["reason"] == ""
    assert s["switch_intervals"] == [[0.002, 0.005], [0.007, None]]
    assert s["steps"] == 10 and s["sim_time_s"] == pytest.approx(0.009)
    assert s["max_ee_pos_error_m"] == pytest.approx(9e-6)
    assert s["max_deflection_rad"] == pytest.approx([0.0, 9e-4, 1.8e-3])
    assert s["path_progress"] == pytest.approx(0.09)
    assert s["realtime_factor"] == pytest.approx(0.009 / 0.5)
    assert sorted(s) == sorted(
        [
            "scenario", "law", "completed", "diverged_at", "reason", "path_length_m",
            "path_progress", "max_ee_pos_error_m", "max_ee_ori_error_rad",
            "max_deflection_rad", "switch_intervals", "steps", "sim_time_s",
            "end_time_s", "wall_s", "realtime_factor", "shutdown",
        ]
    )  # fmt: skip


def test_summary_of_a_divergence_excludes_the_divergent_step() -> None:
    s = _summary(_records([1] * 10, diverge_at=6), end_time_s=1.0)
    assert not s["completed"]
    assert s["diverged_at"] == pytest.approx(0.006)
    assert s["reason"] == "torque beyond the limit"
    assert s["max_ee_pos_error_m"] == pytest.approx(5e-6)  # not the 9 m of the divergent step
    assert s["path_progress"] == pytest.approx(0.05)


def test_summary_of_a_short_or_failed_run(tmp_path: Path) -> None:
    s = _summary(_records([1] * 5, None), end_time_s=1.0)
    assert not s["completed"] and "before the end time" in s["reason"]
    s = _summary(_records([1] * 10, None), outcome="failed", failure="jem_plant exited with 1")
    assert not s["completed"] and s["reason"] == "jem_plant exited with 1"
    path = sm.write_summary(tmp_path / "summary.json", {**s, "max_ee_pos_error_m": float("nan")})
    assert json.loads(path.read_text())["max_ee_pos_error_m"] is None  # JSON has no NaN
    assert "NOT completed" in sm.format_summary(s)


@pytest.mark.parametrize("frame", ["", "j", "jem_base", "abc"])
@pytest.mark.parametrize("names", [topics.JOINT_NAMES, ("a", "bb", "ccc"), ()])
def test_fast_cdr_readers_agree_with_rclpy(frame: str, names: tuple[str, ...]) -> None:
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(len(frame) + len(names))
    n = len(names)
    msg = make_joint_state(123_456_789_012, names, rng.normal(size=n), rng.normal(size=n))
    msg.header.frame_id = frame
    stamp, pos = sm.joint_state_head(serialize_message(msg))
    assert stamp == 123_456_789_012
    assert np.array_equal(pos, np.array(msg.position[:3]))
    row = make_status(rng.normal(size=st.SIZE))
    row.layout.dim[0].label = frame
    assert np.array_equal(sm.float64_array_data(serialize_message(row)), np.array(row.data))


# -- the launch file ------------------------------------------------------------------------------


def test_launch_file_parses_and_starts_the_three_nodes() -> None:
    path = REPO_ROOT / "src" / "jem_bringup" / "launch" / "jem_sim.launch.py"
    tree = ast.parse(path.read_text())
    funcs = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert "generate_launch_description" in funcs
    nodes = {}
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Node":
            kw = {k.arg: k.value for k in call.keywords}
            nodes[kw["executable"].value] = kw["package"].value
    assert nodes == {
        "jem_plant": "jem_dynamics_sim",
        "jem_controller": "jem_controller",
        "jem_recorder": "jem_msgs_py",
    }
    setup_py = (REPO_ROOT / "src" / "jem_bringup" / "setup.py").read_text()
    assert 'glob("launch/*.launch.py")' in setup_py  # installed to share/jem_bringup/launch


# -- Ctrl-C of a ROS-graph run --------------------------------------------------------------------


def _processes_mentioning(text: str) -> list[int]:
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in cmdline and state != "Z":
            found.append(int(proc.name))
    return found


@pytest.mark.ros
def test_ctrl_c_stops_every_node_and_still_summarises(tmp_path: Path, ros_domain: int) -> None:
    scenario = tmp_path / "ctrlc_sim2.yaml"
    scenario.write_text((SCENARIOS / "sim2.yaml").read_text())
    out = tmp_path / "ctrlc"
    err_path = tmp_path / "jem_sim.err"
    with open(err_path, "w") as err:
        proc = subprocess.Popen(
            [script("jem_sim"), "run", str(scenario), "--out", str(out), "--end-time", "30"],
            env=ros_env(ros_domain),
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    try:
        # Interrupt once the run is under way: progress past its first 10 % (the first
        # figure, sim 0, shows as soon as the plant published state 0, possibly before
        # the controller answered it).
        deadline = time.monotonic() + 180
        while err_path.read_text().split("->", 1)[-1].count("  sim ") < 2:
            assert proc.poll() is None and time.monotonic() < deadline, err_path.read_text()
            time.sleep(0.1)
        assert len(_processes_mentioning(str(scenario))) == 4  # jem_sim and its three nodes
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()  # its nodes get SIGTERM from the kernel (PR_SET_PDEATHSIG)
    assert rc == 130, err_path.read_text()
    assert _processes_mentioning(str(scenario)) == []
    assert _processes_mentioning(str(out)) == []  # the recorder
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is False and summary["reason"] == "interrupted"
    assert 0 < summary["steps"] < 30_000
    assert (out / "metadata.yaml").exists() and (out / "ctrlc_0.mcap").exists()


@pytest.mark.ros
def test_ctrl_c_is_a_flag_that_the_run_loop_polls(tmp_path: Path, ros_domain: int) -> None:
    """A Ctrl-C must not raise wherever the runner happens to be: raised inside rclpy's
    message conversion it became an unrelated RuntimeError and a traceback."""
    from jem_bringup.runner.graph import run_graph

    finished: list[float] = []

    def progress(sim_time_s: float, end_time_s: float) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # a handler that raises would interrupt this sleep
        finished.append(sim_time_s)

    before = signal.getsignal(signal.SIGINT)
    result = run_graph(
        load_scenario(SCENARIOS / "sim2.yaml"),
        tmp_path / "bag",
        end_time_s=5.0,
        end_time_override=5.0,
        progress=progress,
    )
    assert result.outcome == "interrupted"
    assert len(finished) == 1  # the callback ran to its end, then the loop stopped the run
    assert signal.getsignal(signal.SIGINT) is before
    assert all(code is not None for code in result.exit_codes.values())


@pytest.mark.parametrize(("asked", "expected"), [(None, 2), (1, 2), (3, 3)])
def test_the_plant_waits_for_at_least_the_runs_own_readers(
    tmp_path: Path, asked: int | None, expected: int
) -> None:
    """The runner's reader counts are minimums: a scenario may add a viewer, never drop
    the controller or the recorder."""
    from jem_bringup.runner.graph import node_argv

    text = (PARAMS_DIR / "scenarios" / "sim2.yaml").read_text(encoding="utf-8")
    if asked is None:
        text = text.replace("    lockstep_min_subscribers: 2", "")
    else:
        text = text.replace("lockstep_min_subscribers: 2", f"lockstep_min_subscribers: {asked}")
    path = tmp_path / "scenario.yaml"
    path.write_text(text, encoding="utf-8")
    argv = node_argv(topics.PLANT_NODE, load_scenario(path), tmp_path / "bag", None)
    given = [a for a in argv if a.startswith("lockstep_min_subscribers:=")]
    assert given == [f"lockstep_min_subscribers:={expected}"]
