"""Property tests of every entry point a user reaches with files or datagrams.

Random and mutated params files (each node), scenario files (``jem_sim``), bag
folders (``jem_bag info``/``reindex``, ``jem_plot``, ``jem_replay``) and HIL
datagrams. Each run ends either in the documented safe behaviour (a valid input
runs; a damaged bag is exit 1) or in exit code 2, always with at most one line on
stderr, never a traceback or an internal error, and no process left behind.
Bounded in examples so the whole file takes seconds (docs/reliability.md).
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bag_fixtures import write_run_bag
from helpers import PARAMS_DIR, ros_env, script
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jem_dynamics_sim import hil_protocol as hp

SIM2 = PARAMS_DIR / "scenarios" / "sim2.yaml"
FEW = settings(
    max_examples=20,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def assert_clean(rc: int, err: str, prog: str, allowed: tuple[int, ...]) -> None:
    """``rc`` allowed; stderr at most one line naming ``prog``; no traceback, no bug."""
    assert rc in allowed, (rc, err)
    assert "Traceback" not in err and "internal error" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith(f"{prog}: "), err


# -- mutations of a text file --------------------------------------------------------------------

_edit = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 10_000), st.integers(1, 255)),
    st.tuples(st.just("cut"), st.integers(0, 10_000), st.integers(1, 200)),
    st.tuples(st.just("insert"), st.integers(0, 10_000), st.binary(min_size=1, max_size=8)),
    st.tuples(
        st.just("insert"),
        st.integers(0, 10_000),
        st.sampled_from([b"\xb0", b": ", b"\n  x: 1\n", b"[", b"- ", b"\t", b"ros__parameters"]),
    ),
)


def mutate(data: bytes, edits: list[tuple[Any, ...]]) -> bytes:
    out = bytearray(data)
    for kind, at, arg in edits:
        at = at % (len(out) + 1)
        if kind == "flip" and at < len(out):
            out[at] ^= arg
        elif kind == "cut":
            del out[at : at + arg]
        elif kind == "insert":
            out[at:at] = arg
    return bytes(out)


_scalar = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
_doc = st.recursive(
    _scalar,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=16), inner, max_size=3)
    ),
    max_leaves=10,
)


def _node_doc(node: str) -> st.SearchStrategy[Any]:
    """A document shaped like a params file for ``node`` with random content."""
    return st.one_of(
        _doc,
        st.dictionaries(
            st.sampled_from([node, "jem_recordr", "/**", "/jem/" + node, "other"]),
            st.one_of(_doc, st.fixed_dictionaries({"ros__parameters": _doc})),
            max_size=2,
        ),
    )


def _tweak(base: Path, index: int, value: Any) -> bytes:
    """``base`` with one parameter (the ``index``-th leaf) set to ``value``."""
    doc = yaml.safe_load(base.read_text())
    leaves: list[tuple[dict[str, Any], str]] = []

    def walk(node: Any) -> None:
        for key, child in node.items():
            if isinstance(child, dict):
                walk(child)
            else:
                leaves.append((node, key))

    walk(doc)
    parent, key = leaves[index % len(leaves)]
    parent[key] = value
    return yaml.safe_dump(doc, sort_keys=False).encode("utf-8")


def _file_bytes(base: Path, node: str) -> st.SearchStrategy[bytes]:
    mutated = st.lists(_edit, min_size=1, max_size=4).map(lambda e: mutate(base.read_bytes(), e))
    random_doc = _node_doc(node).map(lambda d: yaml.safe_dump(d).encode("utf-8"))
    tweaked = st.tuples(st.integers(0, 500), _doc).map(lambda t: _tweak(base, *t))
    return st.one_of(mutated, tweaked, random_doc, st.binary(max_size=64))


# -- scenario files (jem_sim) --------------------------------------------------------------------


@FEW
@given(data=_file_bytes(SIM2, "jem_plant"))
def test_jem_sim_scenario_files(data: bytes, capsys: pytest.CaptureFixture[str]) -> None:
    from jem_bringup import sim_cli

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.yaml"
        path.write_bytes(data)
        argv = ["run", str(path), "--offline", "--quiet", "--end-time", "0.002", "--out"]
        rc = sim_cli.main([*argv, str(Path(tmp) / "bag")])
        err = capsys.readouterr().err
        # 0/3: a valid scenario ran (completed or diverged) as documented; 2: refused.
        assert_clean(rc, err, "jem_sim", (0, 2, 3))


# -- sweep specs (jem_sweep) ---------------------------------------------------------------------

DEMO_SPEC = PARAMS_DIR / "sweeps" / "demo.yaml"


@FEW
@given(
    data=st.one_of(
        st.lists(_edit, min_size=1, max_size=4).map(lambda e: mutate(DEMO_SPEC.read_bytes(), e)),
        st.binary(max_size=64),
    )
)
def test_jem_sweep_specs(data: bytes) -> None:
    """What ``jem_sweep run`` does with the file before the engine starts: a spec that
    loads expands to samples; anything else is one ``SpecError`` line (exit 2)."""
    from jem_bringup.sweep.spec import SpecError, expand, load_spec

    with tempfile.TemporaryDirectory() as tmp:
        # The spec names its scenario relative to itself (../scenarios/sim2.yaml).
        (Path(tmp) / "scenarios").symlink_to(PARAMS_DIR / "scenarios")
        (Path(tmp) / "sweeps").mkdir()
        path = Path(tmp) / "sweeps" / "fuzz.yaml"
        path.write_bytes(data)
        try:
            samples = expand(load_spec(path), Path(tmp) / "out")
        except SpecError as exc:
            assert len(str(exc).splitlines()) == 1, str(exc)
        else:
            assert isinstance(samples, list)


@settings(max_examples=3, deadline=None)
@given(edits=st.lists(_edit, min_size=1, max_size=3))
def test_jem_sim_graph_refuses_in_one_line_and_leaves_no_process(edits) -> None:
    """Through the ROS graph: a refused scenario starts no node (no process in its group)."""
    from jem_bringup.runner.scenario import load_scenario

    data = mutate(SIM2.read_bytes(), edits) + b"\njem_recordr: {ros__parameters: {}}\n"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.yaml"
        path.write_bytes(data)
        with pytest.raises(Exception):  # noqa: B017 (any refusal; the CLI line is checked)
            load_scenario(path)
        proc = subprocess.Popen(
            [script("jem_sim"), "run", str(path), "--out", str(Path(tmp) / "bag")],
            env=ros_env(random.randrange(1, 200)),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        _, err = proc.communicate(timeout=60)
        assert_clean(proc.returncode, err, "jem_sim", (2,))
        with pytest.raises(ProcessLookupError):
            os.killpg(proc.pid, 0)  # nothing of its group runs on
        assert not (Path(tmp) / "bag").exists()


# -- params files (every node) -------------------------------------------------------------------


def _nodes() -> list[tuple[str, Any, Path]]:
    from jem_controller.controller_params import SPECS as CONTROLLER_SPECS
    from jem_dynamics_sim.hil_config import BRIDGE_SPECS, TARGET_SPECS
    from jem_dynamics_sim.plant_config import PLANT_SPECS
    from jem_msgs_py.recorder_node import SPECS as RECORDER_SPECS
    from jem_msgs_py.replay_node import SPECS as REPLAY_SPECS
    from jem_msgs_py.view_node import SPECS as VIEW_SPECS

    return [
        ("jem_plant", PLANT_SPECS, PARAMS_DIR / "plant.yaml"),
        ("jem_controller", CONTROLLER_SPECS, PARAMS_DIR / "controller.yaml"),
        ("jem_recorder", RECORDER_SPECS, PARAMS_DIR / "recorder.yaml"),
        ("jem_replay", REPLAY_SPECS, PARAMS_DIR / "replay.yaml"),
        ("jem_hil_bridge", BRIDGE_SPECS, PARAMS_DIR / "hil_bridge.yaml"),
        ("jem_hil_target", TARGET_SPECS, PARAMS_DIR / "hil_target.yaml"),
        ("jem_view", VIEW_SPECS, PARAMS_DIR / "view.yaml"),
    ]


@pytest.mark.parametrize("index", range(len(_nodes())), ids=[n for n, _, _ in _nodes()])
def test_node_params_files(index: int, capsys: pytest.CaptureFixture[str], ros_domain) -> None:
    """The real ``node_main`` of each node (checks, rclpy.init with the file, declaration)."""
    import rclpy

    from jem_msgs_py.params import declare_parameters, node_main

    node_name, specs, base = _nodes()[index]

    def declare_only(_options: Any, _argv: list[str]) -> int:
        node = rclpy.create_node(node_name, namespace="/jem")
        try:
            declare_parameters(node, specs)
        finally:
            node.destroy_node()
        return 0

    @FEW
    @given(data=_file_bytes(base, node_name))
    def check(data: bytes) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "fuzz.yaml"
            path.write_bytes(data)
            argv = [node_name, "--ros-args", "--params-file", str(path)]
            rc = node_main(node_name, specs, "fuzz", declare_only, argv)
            err = capsys.readouterr().err
            assert_clean(rc, err, node_name, (0, 2))

    check()


# -- bag folders ---------------------------------------------------------------------------------

_bag_edit = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip"), st.floats(0.0, 1.0), st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("random"), st.binary(max_size=256)),
    st.tuples(st.just("meta"), st.binary(max_size=64)),
    st.tuples(st.just("meta_doc"), _doc),
    st.tuples(st.just("no_meta")),
    st.tuples(st.just("no_mcap")),
    st.tuples(st.just("second_mcap")),
)


def _damage(bag: Path, edit: tuple[Any, ...]) -> None:
    mcap, meta = bag / "run_0.mcap", bag / "metadata.yaml"
    kind = edit[0]
    if kind in ("truncate", "flip", "random") and not mcap.exists():
        return
    if kind == "truncate":
        data = mcap.read_bytes()
        mcap.write_bytes(data[: int(len(data) * edit[1])])
    elif kind == "flip":
        data = bytearray(mcap.read_bytes())
        at = int(len(data) * edit[1])
        data[at : at + len(edit[2])] = bytes(
            a ^ b for a, b in zip(data[at:], edit[2], strict=False)
        )
        mcap.write_bytes(bytes(data))
    elif kind == "random":
        mcap.write_bytes(edit[1])
    elif kind == "meta":
        meta.write_bytes(edit[1])
    elif kind == "meta_doc":
        meta.write_text(yaml.safe_dump({"rosbag2_bagfile_information": edit[1]}))
    elif kind == "no_meta":
        meta.unlink(missing_ok=True)
    elif kind == "no_mcap":
        mcap.unlink(missing_ok=True)
    elif kind == "second_mcap":
        (bag / "other.mcap").write_bytes(b"")


@pytest.fixture(scope="module")
def good_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run_bag(tmp_path_factory.mktemp("fuzzbag"), "run", steps=120, chunk_size=4096)


@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
@given(edits=st.lists(_bag_edit, min_size=1, max_size=3))
def test_bag_folders(edits, good_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """info, plot, reindex: exit 0/1/2 with one line; where reindex is advised, it works."""
    from jem_msgs_py import bag_cli, plot_cli

    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "run"
        shutil.copytree(good_bag, bag)
        for edit in edits:
            _damage(bag, edit)
        rc = bag_cli.main(["info", str(bag)])
        info_err = capsys.readouterr().err
        assert_clean(rc, info_err, "jem_bag", (0, 1, 2))
        if rc == 1:
            assert len(info_err.strip().splitlines()) == 1, info_err
        plot_err = ""
        if rc != 0:  # plotting a sound bag is slow and not what is fuzzed here
            rc_plot = plot_cli.main([str(bag), "-o", str(Path(tmp) / "fig.png")])
            plot_err = capsys.readouterr().err
            assert_clean(rc_plot, plot_err, "jem_plot", (0, 1, 2))
        rc_re = bag_cli.main(["reindex", str(bag)])
        re_err = capsys.readouterr().err
        assert_clean(rc_re, re_err, "jem_bag", (0, 1, 2))
        if "jem_bag reindex" in info_err + plot_err:
            assert rc_re == 0, (info_err, plot_err, re_err)  # advised where it works
            assert bag_cli.main(["info", str(bag)]) == 0, capsys.readouterr().err
        capsys.readouterr()


@settings(max_examples=4, deadline=None, suppress_health_check=list(HealthCheck))
@given(edit=_bag_edit)
def test_replay_of_damaged_bag_folders(edit, good_bag: Path) -> None:
    """``jem_replay`` on a damaged folder: refused in one line (or played), no process left."""
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "run"
        shutil.copytree(good_bag, bag)
        _damage(bag, edit)
        argv = [script("jem_replay"), str(bag), "--ros-args", "-p", "wait_for_subscribers_s:=0.0"]
        proc = subprocess.Popen(
            [*argv, "-p", "rate:=1000.0"],
            env=ros_env(random.randrange(1, 200)),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        try:
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
        assert_clean(proc.returncode, err, "jem_replay", (0, 1, 2))
        if proc.returncode:
            assert len(err.strip().splitlines()) == 1, err
        with pytest.raises(ProcessLookupError):
            os.killpg(proc.pid, 0)


# -- HIL datagrams -------------------------------------------------------------------------------


def _state(seq: int) -> bytes:
    q = np.zeros(12)
    return hp.encode_state(
        hp.StatePacket(
            seq=seq,
            time_ns=seq % 2**63,
            output_position=q,
            output_velocity=q,
            motor_position=q,
            motor_velocity=q,
            joint_effort=q,
        )
    )


_datagram = st.one_of(
    st.binary(max_size=600),
    st.integers(1, 2**64 - 1).map(_state),  # valid CRC, any sequence (forged)
    st.tuples(st.integers(1, 2**64 - 1), st.integers(0, 543), st.integers(1, 255)).map(
        lambda t: bytes(b ^ t[2] if i == t[1] else b for i, b in enumerate(_state(t[0])))
    ),
)


@settings(max_examples=200, deadline=None)
@given(
    genuine_start=st.integers(1, 2**40),
    hostile=st.lists(_datagram, max_size=30),
)
def test_no_run_of_hostile_datagrams_locks_the_link_out(genuine_start: int, hostile) -> None:
    """Whatever arrives in between, a genuine sender is followed again within a bounded
    number of packets, and the lost counter stays bounded by the window."""
    check = hp.SequenceCheck()
    seq = genuine_start
    assert check.check(seq) is None
    for data in hostile:
        try:
            packet = hp.decode_state(data)
        except hp.ProtocolError as exc:
            assert exc.reason in hp.DECODE_REASONS
            continue
        check.check(packet.seq)
    lost_before = check.lost
    accepted = []
    for _ in range(2 * hp.SEQ_RESYNC_AFTER):
        seq += 1
        accepted.append(check.check(hp.decode_state(_state(seq)).seq) is None)
    assert all(accepted[hp.SEQ_RESYNC_AFTER :]), accepted
    assert check.last == seq
    assert check.lost - lost_before <= hp.SEQ_WINDOW
