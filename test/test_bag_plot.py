"""jem_plot: the paper's panels from real bags, checked by their data, and the figure file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from bag_fixtures import write_run_bag
from helpers import run_cli

from jem_msgs_py.plot import MODE_KEY, PANELS, Series, mcc_intervals, panel_data, plot_runs

STEPS = 400


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    parent = tmp_path_factory.mktemp("plot")
    return write_run_bag(parent, "sim3", STEPS, 0.01), write_run_bag(parent, "sim4", STEPS, 0.02)


def test_panel_data_matches_the_recorded_signals(bags) -> None:
    data = panel_data(bags[0])
    assert set(data) == {p.key for p in PANELS} | {MODE_KEY}
    t = np.arange(STEPS) * 1e-3
    for key, series in data.items():
        np.testing.assert_allclose(series.t, t, atol=1e-12, err_msg=key)
    amp = 0.01
    np.testing.assert_allclose(
        data["deflection_j2"].y, np.degrees(amp * np.sin(2 * math.pi * t)), atol=1e-9
    )
    np.testing.assert_allclose(data["deflection_j3"].y, np.degrees(-amp * t), atol=1e-9)
    np.testing.assert_allclose(data["det_a"].y, 1.0 - t, atol=1e-12)
    np.testing.assert_allclose(data["measure"].y, 2.0 - t, atol=1e-12)
    np.testing.assert_allclose(data["ee_z"].y, 0.1 * t, atol=1e-12)
    np.testing.assert_allclose(data["pos_error"].y, 1e-4 * t, atol=1e-15)
    np.testing.assert_allclose(data["ori_error"].y, 2e-4 * t, atol=1e-15)
    np.testing.assert_allclose(data["momentum_z"].y, 0.5 * t, atol=1e-12)


def test_two_runs_overlaid(bags, tmp_path: Path) -> None:
    out = tmp_path / "fig.png"
    runs = plot_runs(list(bags), out, labels=["Sim. 3", "Sim. 4"])
    assert list(runs) == ["Sim. 3", "Sim. 4"]
    # The second run's deflection is twice the first one's, sample by sample.
    np.testing.assert_allclose(
        runs["Sim. 4"]["deflection_j2"].y, 2 * runs["Sim. 3"]["deflection_j2"].y, atol=1e-9
    )
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_writes_the_figure(bags, tmp_path: Path) -> None:
    out = tmp_path / "fig4.png"
    done = run_cli("jem_plot", str(bags[0]), str(bags[1]), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert out.stat().st_size > 20_000  # eight panels with curves, not an empty canvas
    assert f"{STEPS} samples" in done.stdout


def test_cli_unreadable_bag_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "nobag"
    bad.mkdir()
    done = run_cli("jem_plot", str(bad), "-o", str(tmp_path / "x.png"))
    assert done.returncode == 2  # a folder with no bag in it: the user named the wrong path
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
    assert "no .mcap file" in done.stderr


def test_mcc_intervals_follow_the_status_mode() -> None:
    t = np.arange(8) * 0.5
    mode = Series(t, np.array([1, 1, 2, 2, 1, 2, 2, 2], dtype=float))
    assert mcc_intervals(mode) == [(1.0, 2.0), (2.5, 3.5)]
    assert mcc_intervals(Series(t, np.ones(8))) == []
