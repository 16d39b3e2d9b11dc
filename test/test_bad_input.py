"""Bad input at every edge a user can reach: one line, the right exit code, nothing lost.

One test per example of the bad-input campaign (docs/reliability.md, "Bad input,
entry by entry"): output paths, config files that are not UTF-8 or have a
misspelled section, damaged bag metadata, MCAP files with nothing to recover, a
closed pipe, a forged HIL sequence number, numpy reprs in messages, a node failing
at shutdown after a completed run, a flood of efforts in the realtime plant.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_fixtures import write_run_bag
from helpers import PARAMS_DIR, ros_env, run_cli, script

from jem_bringup.runner.scenario import ScenarioError, load_scenario
from jem_dynamics_sim import hil_protocol as hp
from jem_msgs_py.params import ParamError, check_params_file

SIM2 = PARAMS_DIR / "scenarios" / "sim2.yaml"


def one_line(done: subprocess.CompletedProcess[str]) -> str:
    err = done.stderr.strip()
    assert "Traceback" not in done.stderr, done.stderr
    assert len(err.splitlines()) == 1, done.stderr
    return err


# -- output paths ------------------------------------------------------------------------------


def test_jem_sim_out_paths_are_checked_before_the_run(tmp_path: Path) -> None:
    a_file = tmp_path / "file"
    a_file.write_text("x")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    cases = {
        str(a_file / "bag"): "is a file",
        str(a_file): "not a folder",
        ".": "name a folder",
        "/": "name a folder",
        "": "empty path",
    }
    if os.geteuid() != 0:  # root may write anywhere
        cases[str(locked / "bag")] = "not writable"
    for out, problem in cases.items():
        done = run_cli("jem_sim", "run", str(SIM2), "--offline", "--out", out, cwd=tmp_path)
        assert done.returncode == 2, (out, done.stderr)
        line = one_line(done)
        assert line.startswith("jem_sim: --out") and problem in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "locked"]  # nothing written


def test_output_checks_name_the_argument() -> None:
    from jem_msgs_py.cli_errors import UserError, check_output_dir, check_output_file

    with pytest.raises(UserError, match="--out: empty path"):
        check_output_dir("", "--out")
    with pytest.raises(UserError, match=r"no suffix; use one of \.pdf \.png"):
        check_output_file("fig", "-o", [".png", ".pdf"])
    with pytest.raises(UserError, match=r"unknown suffix '\.xyz'"):
        check_output_file("fig.xyz", "-o", [".png"])
    assert check_output_file("fig.PNG", "-o", [".png"]) == Path("fig.PNG")


def test_jem_plot_writes_the_file_it_names_or_refuses(tmp_path: Path) -> None:
    bag = write_run_bag(tmp_path, "run", steps=50)
    folder = tmp_path / "figs"
    folder.mkdir()
    for output, problem in (
        (str(folder), "is a folder"),
        (str(tmp_path / "fig"), "no suffix"),
        (str(tmp_path / "fig.xyz"), "unknown suffix"),
    ):
        done = run_cli("jem_plot", str(bag), "-o", output)
        assert done.returncode == 2, done.stderr
        line = one_line(done)
        assert line.startswith("jem_plot: -o") and problem in line and "internal" not in line
    assert list(folder.iterdir()) == [] and not (tmp_path / "fig.png").exists()
    done = run_cli("jem_plot", str(bag), "-o", str(tmp_path / "fig.svg"))
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"wrote {tmp_path / 'fig.svg'} (")
    assert (tmp_path / "fig.svg").is_file()


# -- config files ------------------------------------------------------------------------------


def _latin1(path: Path, source: Path) -> Path:
    """``source`` with a Latin-1 degree sign in a comment (one byte 0xb0, not UTF-8)."""
    path.write_bytes(b"# joint limit 170\xb0\n" + source.read_bytes())
    return path


def test_config_files_that_are_not_utf8_give_one_line(tmp_path: Path) -> None:
    from jem_msgs_py.cli_errors import UserError, read_text

    scenario = _latin1(tmp_path / "latin1.yaml", SIM2)
    done = run_cli("jem_sim", "run", str(scenario), "--offline", "--out", str(tmp_path / "o"))
    assert done.returncode == 2
    assert "not UTF-8 text (byte 0xb0 at line 1, column 18" in one_line(done)
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(scenario)
    plant = _latin1(tmp_path / "plant.yaml", PARAMS_DIR / "plant.yaml")
    env = ros_env(random.randrange(1, 200))
    done = run_cli("jem_plant", "--ros-args", "--params-file", str(plant), env=env)
    assert done.returncode == 2
    assert "params file" in one_line(done) and "not UTF-8" in done.stderr
    with pytest.raises(UserError, match="no such file"):
        read_text(tmp_path / "none.yaml", "params file")
    spec = _latin1(tmp_path / "spec.yaml", PARAMS_DIR / "sweeps" / "demo.yaml")
    done = run_cli("jem_sweep", "run", str(spec), "--out", str(tmp_path / "sweep"))
    assert done.returncode == 2, done.stderr
    assert "sweep spec" in one_line(done) and "not UTF-8" in done.stderr


def _scenario_with(tmp_path: Path, edit, name: str = "edited") -> Path:
    doc = yaml.safe_load(SIM2.read_text())
    edit(doc)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_misspelled_section_and_stray_key_are_refused(tmp_path: Path) -> None:
    typo = _scenario_with(tmp_path, lambda d: d.update(jem_recordr=d.pop("jem_recorder")))
    with pytest.raises(ScenarioError, match=r"unknown section 'jem_recordr' \(did you mean"):
        load_scenario(typo)
    with pytest.raises(ParamError, match=r"section 'jem_recordr' .*did you mean 'jem_recorder'"):
        check_params_file(str(typo), "jem_recorder", [])
    stray = _scenario_with(tmp_path, lambda d: d["jem_plant"].update(mode="x"), "stray")
    with pytest.raises(ScenarioError, match="'mode' beside 'ros__parameters'"):
        load_scenario(stray)
    done = run_cli("jem_sim", "run", str(typo), "--offline", "--out", str(tmp_path / "o"))
    assert done.returncode == 2 and "jem_recordr" in one_line(done)


@pytest.mark.parametrize("offline", [True, False])
def test_unknown_recorder_key_exits_2_before_anything_runs(tmp_path: Path, offline: bool) -> None:
    bad = _scenario_with(tmp_path, lambda d: d["jem_recorder"]["ros__parameters"].update(colour=1))
    out = tmp_path / "out"
    argv = ["run", str(bad), "--out", str(out), *(["--offline"] if offline else [])]
    done = run_cli("jem_sim", *argv, env=ros_env(random.randrange(1, 200)))
    assert done.returncode == 2, done.stderr
    assert "unknown parameter 'colour' for node 'jem_recorder'" in one_line(done)
    assert not out.exists()


# -- damaged bags ------------------------------------------------------------------------------


def test_corrupt_metadata_is_reported_and_reindex_rebuilds_it(tmp_path: Path) -> None:
    bag = write_run_bag(tmp_path, "run", steps=50)
    meta = bag / "metadata.yaml"
    meta.write_text("rosbag2_bagfile_information: [unclosed\n  - : :\n")
    info = run_cli("jem_bag", "info", str(bag))
    assert info.returncode == 1
    line = one_line(info)
    assert "metadata.yaml" in line and "jem_bag reindex" in line
    assert "Messages:          " in info.stdout  # the MCAP itself is fine
    plot = run_cli("jem_plot", str(bag), "-o", str(tmp_path / "f.png"))
    assert plot.returncode == 0, plot.stderr  # reads the MCAP, not the metadata
    replay = run_cli(
        "jem_replay",
        str(bag),
        "--ros-args",
        "-p",
        "wait_for_subscribers_s:=0.0",
        "-p",
        "rate:=100.0",
        env=ros_env(random.randrange(1, 200)),
    )
    assert replay.returncode == 0, replay.stderr
    assert "Traceback" not in replay.stderr
    reindex = run_cli("jem_bag", "reindex", str(bag))
    assert reindex.returncode == 0, reindex.stderr
    assert "metadata.yaml rebuilt" in reindex.stdout
    assert yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]["message_count"] > 0
    assert run_cli("jem_bag", "info", str(bag)).returncode == 0
    meta.unlink()  # missing: the same repair
    assert run_cli("jem_bag", "info", str(bag)).returncode == 1
    assert run_cli("jem_bag", "reindex", str(bag)).returncode == 0 and meta.is_file()


@pytest.mark.parametrize(
    "content", [b"", bytes(random.Random(7).randrange(256) for _ in range(3000))]
)
def test_nothing_recoverable_is_said_plainly_and_reindex_is_not_advised(
    tmp_path: Path, content: bytes
) -> None:
    bag = tmp_path / "run"
    bag.mkdir()
    (bag / "run_0.mcap").write_bytes(content)
    plot = run_cli("jem_plot", str(bag), "-o", str(tmp_path / "f.png"))
    replay = run_cli("jem_replay", str(bag), env=ros_env(random.randrange(1, 200)))
    info = run_cli("jem_bag", "info", str(bag))
    reindex = run_cli("jem_bag", "reindex", str(bag))
    for done in (plot, replay, info, reindex):
        assert done.returncode == 1, done.stderr
        line = one_line(done)
        assert "nothing to recover" in line and "reindex" not in line.split(":", 1)[1], line


def test_reindex_is_advised_only_where_it_recovers_something(tmp_path: Path) -> None:
    bag = write_run_bag(tmp_path, "run", steps=300, chunk_size=16384)
    mcap = bag / "run_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])  # the recorder died: chunks before the cut
    plot = run_cli("jem_plot", str(bag), "-o", str(tmp_path / "f.png"))
    assert plot.returncode == 1 and "'jem_bag reindex' recovers" in one_line(plot)
    assert run_cli("jem_bag", "reindex", str(bag)).returncode == 0
    mcap.write_bytes(data[:40])  # the header and nothing else
    plot = run_cli("jem_plot", str(bag), "-o", str(tmp_path / "f.png"))
    assert plot.returncode == 1 and "nothing recoverable" in one_line(plot)
    reindex = run_cli("jem_bag", "reindex", str(bag))
    assert reindex.returncode == 1 and "nothing readable to recover" in one_line(reindex)


def test_info_of_a_damaged_bag_into_a_closed_pipe_still_exits_1(tmp_path: Path) -> None:
    bag = write_run_bag(tmp_path, "run", steps=300, chunk_size=16384)
    mcap = bag / "run_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-100])
    r, w = os.pipe()
    os.close(r)  # the reader (`| head`) is gone before the first line
    try:
        done = subprocess.run(
            [script("jem_bag"), "info", str(bag)],
            stdout=w,
            stderr=subprocess.PIPE,
            text=True,
            timeout=60,
            check=False,
        )
    finally:
        os.close(w)
    assert done.returncode == 1, done.stderr
    assert "damaged bag" in one_line(done)
    assert run_cli("jem_bag", "info", str(tmp_path / "none")).returncode == 2  # no bag there


# -- HIL ---------------------------------------------------------------------------------------


def test_a_forged_sequence_number_does_not_lock_the_link_out() -> None:
    check = hp.SequenceCheck()
    assert [check.check(s) for s in (1, 2, 3)] == [None, None, None]
    assert check.check(2**64 - 1) == "ahead"
    assert [check.check(s) for s in (4, 5, 6)] == [None, None, None]
    assert check.lost == 0
    # The forged number taken first (a fresh session): genuine packets win it back.
    check.reset()
    assert check.check(2**64 - 1) is None
    verdicts = [check.check(s) for s in range(7, 7 + hp.SEQ_RESYNC_AFTER + 2)]
    assert verdicts[: hp.SEQ_RESYNC_AFTER - 1] == ["stale"] * (hp.SEQ_RESYNC_AFTER - 1)
    assert verdicts[hp.SEQ_RESYNC_AFTER - 1 :] == [None, None, None]
    assert check.resyncs == 1 and check.lost == 0
    # Repeats of one number or random ones never resynchronise.
    newest = check.last
    assert {check.check(3) for _ in range(50)} == {"stale"}
    assert {check.check(newest) for _ in range(50)} == {"duplicate"}
    assert {check.check(s) for s in range(2**40, 2**41, 2**35)} == {"ahead"}
    assert check.last == newest and check.resyncs == 1


def test_bridge_recovers_from_a_forged_sequence_number(run_node, ros_peer, params_file) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from helpers import start_bridge_to_socket
    from sensor_msgs.msg import JointState

    from jem_msgs_py import qos
    from jem_msgs_py.convert import stamp_to_ns

    def state(seq: int, k: int) -> bytes:
        q = np.full(12, 0.001 * k)
        zero = np.zeros(12)
        return hp.encode_state(
            hp.StatePacket(
                seq=seq,
                time_ns=k * 1_000_000,
                output_position=q,
                output_velocity=zero,
                motor_position=q,
                motor_velocity=zero,
                joint_effort=zero,
                session=7,
            )
        )

    bridge, target, port = start_bridge_to_socket(run_node, params_file, state_timeout_ms=3000.0)
    states: list = ros_peer.subscribe(JointState, "/jem/joint_states", qos.STATE_QOS)
    diags: list = ros_peer.subscribe(DiagnosticArray, "/diagnostics", qos.DIAGNOSTICS_QOS)
    ros_peer.publisher(JointState, "/jem/effort_command", qos.COMMAND_QOS)  # a controller
    seq = 0
    try:

        def offer() -> bool:
            nonlocal seq
            seq += 1
            target.sendto(state(seq, seq), ("127.0.0.1", port))
            ros_peer.spin_for(0.02)
            return bool(states)

        assert ros_peer.spin_until(offer, timeout=20.0), bridge.stderr()
        target.sendto(state(2**64 - 1, seq + 1), ("127.0.0.1", port))  # forged, valid CRC
        for _ in range(20):
            offer()
        newest = max(stamp_to_ns(m.header.stamp) for m in states)
        assert newest == seq * 1_000_000, bridge.stderr()

        def counters() -> dict[str, str]:
            for msg in reversed(diags):
                for status in msg.status:
                    if status.name == "jem_hil_bridge: hil link":
                        return {kv.key: kv.value for kv in status.values}
            return {}

        assert ros_peer.spin_until(lambda: counters().get("dropped_ahead") == "1", timeout=10.0)
        assert int(counters()["states_lost"]) < 100
    finally:
        target.close()


# -- messages ----------------------------------------------------------------------------------


def test_rejections_print_nan_not_a_numpy_repr() -> None:
    from jem_msgs_py.convert import ConversionError, effort_values
    from jem_msgs_py.params import ParamSpec, validate_value
    from jem_msgs_py.topics import ACTIVE_JOINT_NAMES

    values = np.zeros(9)
    values[2] = np.nan
    with pytest.raises(ConversionError) as exc:
        effort_values(values, ACTIVE_JOINT_NAMES)
    assert str(exc.value).endswith("is nan") and "np." not in str(exc.value)
    spec = ParamSpec("x", "integer", 1, "an integer")
    with pytest.raises(ParamError) as perr:
        validate_value(spec, np.float64(np.nan))
    assert "np." not in str(perr.value) and "double nan" in str(perr.value)


# -- exit codes --------------------------------------------------------------------------------


def test_a_node_failing_at_shutdown_does_not_undo_a_completed_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The plant completed; the controller then exited 1 when stopped: exit 0, and the
    summary names the controller, its code, the signal and its last log line."""
    from jem_bringup import sim_cli
    from jem_bringup.runner import graph, offline
    from jem_controller.controller_params import build_config, resolve_values

    def fake_graph(scenario, bag_dir, *, end_time_s, **_kw):  # a real bag, a failed stop
        config = build_config(resolve_values(scenario.controller))
        offline.run_offline(scenario, bag_dir, setup=_setup(scenario, end_time_s), config=config)
        return graph.GraphResult(
            outcome="completed",
            exit_codes={"jem_plant": 0, "jem_controller": 1, "jem_recorder": 0},
            stop_failures={
                "jem_controller": "jem_controller exited with code 1 after SIGINT: boom"
            },
        )

    def _setup(scenario, end_time_s):
        from jem_bringup.runner.plant_setup import plant_setup

        return plant_setup(scenario.plant, end_time_s)

    monkeypatch.setattr(graph, "run_graph", fake_graph)
    out = tmp_path / "run"
    rc = sim_cli.main(["run", str(SIM2), "--end-time", "0.01", "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is True
    assert summary["shutdown"] == ["jem_controller exited with code 1 after SIGINT: boom"]
    assert "at shutdown: jem_controller exited with code 1 after SIGINT: boom" in captured.out


def test_stop_failure_names_the_node_the_code_the_signal_and_the_reason(tmp_path: Path) -> None:
    import signal

    from jem_bringup.runner.graph import stop_failure
    from jem_bringup.runner.procs import ManagedProcess

    log = tmp_path / "n.log"
    log.write_text("starting\nRuntimeError: the context is invalid\n")
    assert stop_failure("jem_plant", 0, signal.SIGINT, log) is None
    assert stop_failure("jem_controller", 3, None, log) is None  # a divergence, said elsewhere
    assert stop_failure("jem_recorder", -9, signal.SIGKILL, log) == (
        "jem_recorder exited with killed by SIGKILL after SIGKILL: "
        "RuntimeError: the context is invalid"
    )
    code = "import signal, sys, time; signal.signal(signal.SIGINT, lambda *a: sys.exit(1)); "
    code += "print('ready', flush=True); time.sleep(30)"
    with open(log, "wb") as fh:
        proc = ManagedProcess("child", [sys.executable, "-c", code], stdout=fh.fileno())
        proc.start()
    import time

    deadline = time.monotonic() + 20
    while b"ready" not in log.read_bytes() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.stop((5.0, 2.0)) == 1 and proc.stopped_by == signal.SIGINT
    assert stop_failure("jem_controller", 1, proc.stopped_by, log) == (
        "jem_controller exited with code 1 after SIGINT: ready"
    )


# -- the realtime plant under a flood ----------------------------------------------------------


def test_realtime_plant_takes_a_bounded_number_of_efforts_per_cycle() -> None:
    """A flood that outruns the loop must not hold it: the take is bounded per cycle."""
    from jem_dynamics_sim import plant_node

    class Handle:
        def __init__(self) -> None:
            self.taken = 0

        def __enter__(self) -> Handle:
            return self

        def __exit__(self, *exc: object) -> None:
            pass

        def take_message(self, _type: object, _raw: bool) -> tuple[object, dict]:
            self.taken += 1  # never empty: the flood refills faster than it is taken
            if self.taken > 100_000:
                raise AssertionError("the take did not stop")
            return object(), {}

    class Sub:
        handle = Handle()
        msg_type = object
        raw = False

    calls: list[object] = []

    class Fake:
        _effort_sub = Sub()

        def _on_effort(self, msg: object) -> None:
            calls.append(msg)

    plant_node.PlantNode._take_efforts(Fake())  # type: ignore[arg-type]
    assert len(calls) == plant_node.MAX_EFFORTS_PER_CYCLE


# -- the shared machinery ----------------------------------------------------------------------


def test_cli_main_turns_every_failure_into_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from jem_msgs_py.cli_errors import ArgumentParser, UserError, cli_main

    def user() -> int:
        raise UserError("--count: must be at least 1, got 0")

    def bug() -> int:
        return {}["missing"]

    monkeypatch.setenv("JEM_LOG_DIR", str(tmp_path))
    assert cli_main("jem_x", user) == 2
    assert capsys.readouterr().err == "jem_x: --count: must be at least 1, got 0\n"
    assert cli_main("jem_x", bug) == 1
    err = capsys.readouterr().err
    assert err.startswith("jem_x: internal error: KeyError: 'missing' (trace in ")
    assert len(err.splitlines()) == 1
    (log,) = tmp_path.glob("jem_x-*.log")
    assert "Traceback" in log.read_text()
    parser = ArgumentParser(prog="jem_x")
    parser.add_argument("--n", type=int)
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["--n", "x"])
    assert exc.value.code == 2
    assert capsys.readouterr().err == ("jem_x: argument --n: invalid int value: 'x' (see --help)\n")


def test_a_signal_pending_at_teardown_does_not_fail_the_node() -> None:
    """rclpy's SIGINT handler leaves Python's KeyboardInterrupt pending; raised in the
    teardown, it killed a node stopped after a completed run (exit -2, a traceback)."""
    import signal

    from jem_msgs_py.params import _teardown

    class Rclpy:
        calls = 0

        def try_shutdown(self) -> None:
            self.calls += 1
            if self.calls == 1:
                raise KeyboardInterrupt  # what the pending signal does here

    old = signal.getsignal(signal.SIGINT)
    try:
        fake = Rclpy()
        _teardown(fake)
        assert fake.calls == 2
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)
