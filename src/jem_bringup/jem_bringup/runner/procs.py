"""Child processes in their own process groups, stopped politely then firmly.

Each node runs in a new session (``start_new_session=True``), so a Ctrl-C on the
terminal reaches only ``jem_sim``, which then stops the nodes in a chosen order
(plant, controller, then the recorder last so it flushes the bag). Stopping a
group sends SIGINT, then SIGTERM, then SIGKILL, each after a timeout, to the
whole group: a node's own children cannot outlive it. On Linux each node also
gets SIGTERM from the kernel if the runner itself dies without stopping it
(``PR_SET_PDEATHSIG``, e.g. ``jem_sim`` killed with SIGKILL): no orphans then
either, and the nodes still shut down cleanly (the recorder closes its bag).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

# Seconds granted after SIGINT and after SIGTERM before the next signal.
DEFAULT_STOP_TIMEOUTS_S = (5.0, 2.0)


def console_command(script: str, module: str) -> list[str]:
    """Command that runs console script ``script`` (entry point ``module:main``).

    The script installed beside the running interpreter is preferred (a venv or
    a colcon install puts it there or in ``lib/<pkg>``); otherwise the entry point
    is called through this interpreter, which works in both layouts.
    """
    beside = Path(sys.executable).parent / script
    if beside.is_file() and os.access(beside, os.X_OK):
        return [str(beside)]
    return [sys.executable, "-c", f"import sys; from {module} import main; sys.exit(main())"]


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _child_setup() -> None:
    """In the child, before exec: SIGINT back to its default, and SIGTERM when the runner
    dies (Linux; a no-op elsewhere).

    A runner started in the background by a shell without job control (``nohup jem_sim
    ... &`` in a script) inherits SIGINT ignored, and so would every node: a Python node
    then never sees the polite first signal of :meth:`ManagedProcess.stop`.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class ManagedProcess:
    """One node process in its own process group."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        env: Mapping[str, str] | None = None,
        stdout: int | None = None,
        stderr: int | None = None,
    ) -> None:
        self.name = name
        self.argv = list(argv)
        self._env = dict(env) if env is not None else None
        self._stdout = stdout
        self._stderr = stderr
        self.popen: subprocess.Popen[bytes] | None = None
        # The last signal stop() sent (None: it had exited by itself).
        self.stopped_by: signal.Signals | None = None

    def start(self) -> None:
        self.popen = subprocess.Popen(
            self.argv,
            env=self._env,
            stdin=subprocess.DEVNULL,
            stdout=self._stdout,
            stderr=self._stderr,
            start_new_session=True,  # own session and group: no terminal SIGINT, killable as one
            preexec_fn=_child_setup,
        )

    @property
    def pid(self) -> int:
        if self.popen is None:
            raise RuntimeError(f"{self.name} was not started")
        return self.popen.pid

    def poll(self) -> int | None:
        return None if self.popen is None else self.popen.poll()

    @property
    def returncode(self) -> int | None:
        return None if self.popen is None else self.popen.returncode

    def _signal_group(self, sig: signal.Signals) -> None:
        # The group outlives its leader if the leader's children are still there.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, sig)

    def wait(self, timeout_s: float) -> int | None:
        if self.popen is None:
            return None
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeouts_s: tuple[float, float] = DEFAULT_STOP_TIMEOUTS_S) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL the group; returns the leader's exit code.

        Also reaps the group when the leader is gone already (a grandchild left
        behind is killed the same way).
        """
        if self.popen is None:
            return None
        if self.popen.poll() is None:
            for sig, timeout in zip((signal.SIGINT, signal.SIGTERM), timeouts_s, strict=True):
                self._signal_group(sig)
                self.stopped_by = sig
                if self.wait(timeout) is not None:
                    break
            else:
                self._signal_group(signal.SIGKILL)
                self.stopped_by = signal.SIGKILL
                self.popen.wait()
        # Whatever is left in the group (the leader is gone): no orphans.
        self._signal_group(signal.SIGKILL)
        return self.popen.returncode


def wait_any(procs: Sequence[ManagedProcess], timeout_s: float, poll_s: float = 0.02) -> None:
    """Return when one of ``procs`` has exited or ``timeout_s`` passed."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if any(p.poll() is not None for p in procs):
            return
        time.sleep(poll_s)
