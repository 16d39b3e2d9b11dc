"""``jem_sim run``'s progress: a tqdm bar on a terminal, plain parseable lines otherwise."""

from __future__ import annotations

import io
import re

import pytest

from jem_bringup.sim_cli import Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _drive(monkeypatch: pytest.MonkeyPatch, stream: io.StringIO) -> str:
    monkeypatch.setattr("sys.stderr", stream)
    progress = Progress(enabled=True)
    for k in range(0, 41):
        progress(k * 1.0, 40.0)
    progress.done()
    return stream.getvalue()


def test_terminal_gets_a_bar(monkeypatch: pytest.MonkeyPatch) -> None:
    text = _drive(monkeypatch, _Terminal())
    assert "\r" in text and "40.000/40.000 s" in text
    assert re.search(r"sim [#█]{10} 40", text), text[-300:]  # the full bar
    assert "  sim 40.000 / 40.000 s\n" not in text  # no plain lines on a terminal


def test_pipe_gets_a_line_every_tenth(monkeypatch: pytest.MonkeyPatch) -> None:
    text = _drive(monkeypatch, io.StringIO())
    lines = text.splitlines()
    assert lines == [f"  sim {4.0 * i:.3f} / 40.000 s" for i in range(11)]


def test_sweep_gets_a_bar_on_a_terminal_and_lines_otherwise(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from jem_bringup.sweep.engine import Progress as SweepProgress

    for stream in (_Terminal(), io.StringIO()):
        monkeypatch.setattr("sys.stderr", stream)
        progress = SweepProgress(total=4, done=1)
        for i in range(3):
            progress({"id": f"s{i}", "outcome": "completed", "wall_s": 1.0})
        progress.close()
        text = stream.getvalue()
        if isinstance(stream, _Terminal):
            assert "\r" in text and "4/4" in text and "jem_sweep: [" not in text
        else:
            assert [line.split(" | ")[0] for line in text.splitlines()] == [
                "jem_sweep: [2/4] s0 completed 1.0 s",
                "jem_sweep: [3/4] s1 completed 1.0 s",
                "jem_sweep: [4/4] s2 completed 1.0 s",
            ]
