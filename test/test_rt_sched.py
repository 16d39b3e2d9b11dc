"""Opt-in realtime scheduling (jem_msgs_py.rt_sched): SCHED_FIFO and CPU affinity of a
node's loop thread, one WARN line and the normal scheduler where the system refuses."""

from __future__ import annotations

import errno
import os
import threading
from collections.abc import Callable
from typing import Any

import pytest

from jem_msgs_py.params import ParamError, validate_value
from jem_msgs_py.rt_sched import RT_SPECS, RtSettings, apply, settings_from

SPEC = {s.name: s for s in RT_SPECS}
FIRST_CPU = min(os.sched_getaffinity(0))
ABSENT_CPU = 1000  # in range, but no machine here has it


class Log:
    def __init__(self) -> None:
        self.info_lines: list[str] = []
        self.warnings: list[str] = []

    def info(self, message: str) -> None:
        self.info_lines.append(message)

    def warning(self, message: str) -> None:
        self.warnings.append(message)


def _in_thread(fn: Callable[[], Any]) -> Any:
    """``fn()`` in a new thread (scheduling calls act on the calling thread only)."""
    out: dict[str, Any] = {}

    def body() -> None:
        try:
            out["value"] = fn()
        except BaseException as exc:  # re-raised in the test's thread
            out["error"] = exc

    t = threading.Thread(target=body)
    t.start()
    t.join(10.0)
    if "error" in out:
        raise out["error"]
    return out["value"]


def _values(**kw: Any) -> dict[str, Any]:
    values = {s.name: validate_value(s, s.default) for s in RT_SPECS}
    values.update({k: validate_value(SPEC[k], v) for k, v in kw.items()})
    return values


def test_defaults_request_nothing_and_touch_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    def forbidden(*_: Any) -> None:
        raise AssertionError("called with the defaults")

    monkeypatch.setattr(os, "sched_setscheduler", forbidden)
    monkeypatch.setattr(os, "sched_setaffinity", forbidden)
    settings = settings_from(_values())
    assert settings == RtSettings() and not settings.requested
    log = Log()
    assert apply(settings, log) is None
    assert log.info_lines == log.warnings == []


def test_out_of_range_values_are_parameter_errors() -> None:
    with pytest.raises(ParamError, match="'realtime_priority': 100 is out of range"):
        validate_value(SPEC["realtime_priority"], 100)
    with pytest.raises(ParamError, match=r"'cpu_affinity'\[1\]: -2 is out of range"):
        validate_value(SPEC["cpu_affinity"], [0, -2])
    for cpus in ([-1, 0], []):
        with pytest.raises(ParamError, match="'cpu_affinity'"):
            settings_from({"realtime_priority": 0, "cpu_affinity": cpus})
    assert settings_from(_values(realtime_priority=5, cpu_affinity=[1, 0, 1])) == RtSettings(
        5, (0, 1)
    )


def test_fifo_permitted(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: calls.append(a))
    log = Log()
    assert apply(RtSettings(priority=10), log) is None
    assert [(pid, policy, p.sched_priority) for pid, policy, p in calls] == [
        (0, os.SCHED_FIFO, 10)  # pid 0: the calling thread
    ]
    assert log.warnings == [] and log.info_lines == ["realtime scheduling: SCHED_FIFO priority 10"]


def test_fifo_refused_warns_once_and_goes_on(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_: Any) -> None:
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    log = Log()
    text = apply(RtSettings(priority=80), log)
    assert log.warnings == [text] and log.info_lines == []
    assert "\n" not in text
    assert text.startswith("realtime scheduling: SCHED_FIFO priority 80 refused (not permitted")
    assert "CAP_SYS_NICE" in text and "ulimit -r" in text and text.endswith("normal scheduler")


def test_real_fifo_applies_to_the_calling_thread_only() -> None:
    """The real system call, in a thread: FIFO with no warning, or a warning and no FIFO."""
    before = os.sched_getscheduler(0)
    log = Log()
    warning, policy = _in_thread(
        lambda: (apply(RtSettings(priority=1), log), os.sched_getscheduler(0))
    )
    if warning is None:
        assert policy == os.SCHED_FIFO and log.info_lines
    else:
        assert policy == before and log.warnings == [warning]
    assert os.sched_getscheduler(0) == before  # this thread is untouched


def test_affinity_applies_to_the_calling_thread_only() -> None:
    before = os.sched_getaffinity(0)
    log = Log()
    warning, cpus = _in_thread(
        lambda: (apply(RtSettings(cpus=(FIRST_CPU,)), log), os.sched_getaffinity(0))
    )
    assert warning is None and cpus == {FIRST_CPU}
    assert log.info_lines == [f"realtime scheduling: CPUs [{FIRST_CPU}]"]
    assert os.sched_getaffinity(0) == before


def test_affinity_to_an_absent_cpu_warns_once_and_keeps_the_cpus() -> None:
    before = os.sched_getaffinity(0)
    log = Log()
    warning, cpus = _in_thread(
        lambda: (apply(RtSettings(cpus=(ABSENT_CPU,)), log), os.sched_getaffinity(0))
    )
    assert cpus == before and log.warnings == [warning] and log.info_lines == []
    assert warning.startswith(
        f"realtime scheduling: CPU affinity [{ABSENT_CPU}] refused (no such CPU available"
    )
    # Partly there: the kernel keeps the CPU that exists; the one that does not is named.
    log = Log()
    warning, cpus = _in_thread(
        lambda: (apply(RtSettings(cpus=(FIRST_CPU, ABSENT_CPU)), log), os.sched_getaffinity(0))
    )
    assert cpus == {FIRST_CPU}
    assert log.warnings == [
        f"realtime scheduling: CPU(s) [{ABSENT_CPU}] not available; on [{FIRST_CPU}]"
    ]


def test_both_refused_is_still_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_: Any) -> None:
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    log = Log()
    _in_thread(lambda: apply(RtSettings(priority=5, cpus=(ABSENT_CPU,)), log))
    assert len(log.warnings) == 1 and "\n" not in log.warnings[0]
    assert "CPU affinity [1000] refused" in log.warnings[0]
    assert "SCHED_FIFO priority 5 refused" in log.warnings[0]


@pytest.mark.ros
def test_nodes_run_with_the_scheduling_parameters(run_node, params_file) -> None:
    """Controller and lockstep plant with priority 1 on one CPU: the run completes, and the
    controller's main thread is SCHED_FIFO on that CPU (or one WARN says why not)."""
    rt = {"realtime_priority": 1, "cpu_affinity": [FIRST_CPU]}
    ctl = run_node(
        "jem_controller", "--ros-args", "--params-file", str(params_file("jem_controller", rt))
    )
    plant_params = params_file("jem_plant", {"end_time": 0.05, **rt})
    plant = run_node("jem_plant", "--ros-args", "--params-file", str(plant_params))
    assert plant.wait(timeout=60) == 0, plant.stderr()
    assert ctl.alive(), ctl.stderr()

    def rt_line(node: Any) -> str:
        lines = [line for line in node.stderr().splitlines() if "realtime scheduling:" in line]
        assert len(lines) == 1, node.stderr()
        return lines[0]

    applied = f"realtime scheduling: CPUs [{FIRST_CPU}], SCHED_FIFO priority 1"
    assert applied in rt_line(plant) or "WARN" in rt_line(plant)
    if applied in rt_line(ctl):
        assert os.sched_getscheduler(ctl.pid) == os.SCHED_FIFO  # pid: its main thread
        assert os.sched_getaffinity(ctl.pid) == {FIRST_CPU}
    else:
        assert "WARN" in rt_line(ctl) and os.sched_getscheduler(ctl.pid) != os.SCHED_FIFO
    rc, _ = ctl.stop(timeout=10)
    assert rc == 0, ctl.stderr()
