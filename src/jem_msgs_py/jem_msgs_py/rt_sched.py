"""Opt-in realtime scheduling of a node's loop thread: SCHED_FIFO and CPU affinity.

The plant and the controller declare :data:`RT_SPECS` beside their own parameters
and call :func:`apply` from the thread that runs their loop, once, before the loop.
Both calls act on the *calling thread* only (Linux: pid 0 of ``sched_setscheduler``
and ``sched_setaffinity`` is the caller): the DDS threads the node created before
keep the normal scheduler; a thread started later inherits the setting.

Defaults change nothing. Where the system refuses (no CAP_SYS_NICE and an
``RLIMIT_RTPRIO`` (``ulimit -r``) below the priority, a CPU that is not there or not
in the process' cpuset) the node logs one WARN line naming the reason and runs on
with the normal scheduler (or its CPUs unchanged): a realtime setting is a wish, not
a requirement. A value out of range is a parameter error (exit 2), like any other.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from .params import ParamError, ParamSpec

NO_AFFINITY = -1  # the cpu_affinity default [-1]: a ROS array parameter cannot default to []
MAX_CPU = 1023  # CPU_SETSIZE - 1 of glibc

RT_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "realtime_priority",
        "integer",
        0,
        "SCHED_FIFO priority of the loop thread, 1 (low) .. 99 (high); needs CAP_SYS_NICE or "
        "ulimit -r >= the priority, else one WARN and the normal scheduler; "
        "0: the normal scheduler",
        range=(0, 99),
    ),
    ParamSpec(
        "cpu_affinity",
        "integer_array",
        [NO_AFFINITY],
        "CPU ids the loop thread may run on, e.g. [1]; a CPU not available: one WARN; "
        "[-1]: no change",
        range=(NO_AFFINITY, MAX_CPU),
    ),
)


class _Logger(Protocol):
    def info(self, message: str) -> Any: ...

    def warning(self, message: str) -> Any: ...


@dataclass(frozen=True)
class RtSettings:
    """Validated scheduling request: ``priority`` 0 = normal, ``cpus`` empty = no change."""

    priority: int = 0
    cpus: tuple[int, ...] = ()

    @property
    def requested(self) -> bool:
        return self.priority > 0 or bool(self.cpus)


def settings_from(values: Mapping[str, Any]) -> RtSettings:
    """:class:`RtSettings` from validated parameter values (ranges checked by RT_SPECS).

    Raises:
        ParamError: ``cpu_affinity`` mixes -1 with CPU ids, or is empty.
    """
    cpus = [int(c) for c in values["cpu_affinity"]]
    if cpus == [NO_AFFINITY]:
        cpus = []
    elif not cpus or NO_AFFINITY in cpus:
        raise ParamError(
            f"parameter 'cpu_affinity': {cpus} must list CPU ids >= 0, or be [-1] (no change)"
        )
    return RtSettings(int(values["realtime_priority"]), tuple(sorted(set(cpus))))


def _why(exc: OSError, what: str) -> str:
    if isinstance(exc, PermissionError) or exc.errno == errno.EPERM:
        return "not permitted: needs CAP_SYS_NICE or ulimit -r >= the priority"
    if exc.errno == errno.EINVAL and what == "cpus":
        return f"no such CPU available (this process may use {_cpu_text(os.sched_getaffinity(0))})"
    return exc.strerror or type(exc).__name__


def _cpu_text(cpus: Sequence[int] | set[int]) -> str:
    return "[" + ", ".join(str(c) for c in sorted(cpus)) + "]"


def apply(settings: RtSettings, logger: _Logger) -> str | None:
    """Apply ``settings`` to the calling thread; return the warning logged, if any.

    Success logs one INFO line; any refusal one WARN line with every reason, and that
    part of the request is left as it was (normal scheduler, CPUs unchanged).
    """
    if not settings.requested:
        return None
    problems: list[str] = []
    done: list[str] = []
    if settings.cpus:
        cpus = _cpu_text(settings.cpus)
        try:
            os.sched_setaffinity(0, settings.cpus)
        except (OSError, AttributeError) as exc:
            reason = _why(exc, "cpus") if isinstance(exc, OSError) else "not supported here"
            problems.append(f"CPU affinity {cpus} refused ({reason}); CPUs unchanged")
        else:
            got = os.sched_getaffinity(0)
            missing = sorted(set(settings.cpus) - got)
            if missing:  # the kernel keeps the CPUs that exist and drops the others
                problems.append(f"CPU(s) {_cpu_text(missing)} not available; on {_cpu_text(got)}")
            else:
                done.append(f"CPUs {cpus}")
    if settings.priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(settings.priority))
        except (OSError, AttributeError) as exc:
            reason = _why(exc, "priority") if isinstance(exc, OSError) else "not supported here"
            problems.append(
                f"SCHED_FIFO priority {settings.priority} refused ({reason}); normal scheduler"
            )
        else:
            done.append(f"SCHED_FIFO priority {settings.priority}")
    if problems:
        text = "realtime scheduling: " + "; ".join(done + problems)
        logger.warning(text)
        return text
    logger.info("realtime scheduling: " + ", ".join(done))
    return None
