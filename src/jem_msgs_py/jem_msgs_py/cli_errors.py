"""How every command and node of the suite fails: one line, the right exit code.

The contract (docs/reliability.md): a failure the user caused (a bad argument, a
missing or unreadable file, a params file that is not UTF-8, an output path that
cannot be written) ends the process with exit code 2 and exactly one line on
stderr, ``<prog>: <argument or file>: <problem>``. A real bug ends with exit
code 1 and one line that names the exception and a log file holding the trace.
No traceback ever reaches the terminal.

Use it in a new command like this::

    from jem_msgs_py.cli_errors import (
        ArgumentParser, UserError, check_output_dir, cli_main, read_text,
    )

    parser = ArgumentParser(prog="jem_foo")             # usage errors: one line, exit 2

    def _run(argv) -> int:
        args = parser.parse_args(argv)
        text = read_text(args.config, "config file")    # UserError: missing, not UTF-8
        out = check_output_dir(args.out, "--out")       # UserError: not writable, '/', ...
        if args.count < 1:
            raise UserError(f"--count: must be at least 1, got {args.count}")
        ...
        return 0

    def main(argv=None) -> int:
        return cli_main("jem_foo", lambda: _run(argv))

Nodes get the same through :func:`jem_msgs_py.params.node_main` (``ParamError``
is a :class:`UserError`). Output that may go into a closed pipe (``| head``) is
printed with :func:`out`, which never turns the reader leaving into an error or
into a false exit code 0.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import tempfile
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path

EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

# Where internal-error traces go: $JEM_LOG_DIR, else ~/.cache/jem/logs (else the temp dir).
LOG_DIR_ENV = "JEM_LOG_DIR"


class UserError(Exception):
    """A failure the user caused; the message is one line naming the argument or file."""

    exit_code = EXIT_USAGE


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line (not usage + error), exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: {one_line(message)} (see --help)\n")


def one_line(text: object, limit: int = 300) -> str:
    """``text`` with every run of whitespace (newlines too) collapsed, at most ``limit`` chars."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def _log_dir() -> Path:
    env = os.environ.get(LOG_DIR_ENV)
    candidates = [Path(env)] if env else []
    candidates += [
        Path.home() / ".cache" / "jem" / "logs",
        Path(tempfile.gettempdir()) / "jem-logs",
    ]
    for d in candidates:
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    return Path(tempfile.gettempdir())


def log_internal_error(prog: str, exc: BaseException) -> Path | None:
    """Write ``exc``'s trace to a new log file; its path, or None if nothing could be written."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = _log_dir() / f"{prog}-{stamp}-{os.getpid()}.log"
    try:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(f"{prog} {' '.join(sys.argv[1:])}\n")
            traceback.print_exception(type(exc), exc, exc.__traceback__, file=fh)
    except OSError:
        return None
    return path


def report_internal_error(prog: str, exc: BaseException) -> int:
    """One line on stderr for a bug, the trace in a log file; returns exit code 1."""
    path = log_internal_error(prog, exc)
    where = f" (trace in {path})" if path is not None else ""
    print(
        f"{prog}: internal error: {type(exc).__name__}: {one_line(exc, 200)}{where}",
        file=sys.stderr,
    )
    return EXIT_INTERNAL


def _silence_stdout() -> None:
    """The reader of stdout left: send the rest (and the final flush) to /dev/null."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def out(text: str = "") -> None:
    """``print(text)`` to stdout that survives a closed pipe (the rest is dropped, not an error)."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        _silence_stdout()


def cli_main(prog: str, body: Callable[[], int]) -> int:
    """Run ``body`` and turn every way it can fail into one line and an exit code.

    :class:`UserError` -> its message, exit 2; ``KeyboardInterrupt`` -> 130;
    ``SystemExit`` passes (argparse); any other exception -> one line and a log
    file with the trace, exit 1.
    """
    try:
        return int(body())
    except UserError as exc:
        print(f"{prog}: {one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # stdout closed before `out` was used: the reader left
        _silence_stdout()
        return 0
    except Exception as exc:
        return report_internal_error(prog, exc)


# -------------------------------------------------------------------------------------------
# Files the user names.


def read_text(path: str | os.PathLike[str], what: str) -> str:
    """The UTF-8 text of ``path``; :class:`UserError` naming ``what`` and the problem."""
    p = Path(path)
    if str(path) == "":
        raise UserError(f"{what}: empty file name")
    if not p.exists():
        raise UserError(f"{what} '{p}': no such file")
    if p.is_dir():
        raise UserError(f"{what} '{p}': is a folder, not a file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise UserError(f"{what} '{p}': cannot read it ({exc.strerror})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise UserError(
            f"{what} '{p}': not UTF-8 text (byte 0x{data[exc.start]:02x} at line {line}, "
            f"column {column}; save the file as UTF-8)"
        ) from None


def _writable_ancestor(p: Path, what: str) -> None:
    """The nearest existing ancestor of ``p`` must be a folder we may create entries in."""
    parent = p.parent
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise UserError(f"{what} '{p}': '{parent}' is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{what} '{p}': folder '{parent}' is not writable")


def check_output_dir(path: str | os.PathLike[str], what: str) -> Path:
    """An output folder the command may create and fill; :class:`UserError` otherwise.

    Refused: an empty name, ``.``/``..``/``/`` (a folder whose files the command
    would replace is named explicitly), an existing non-folder, a folder under a
    regular file, a folder that cannot be created or written.
    """
    text = str(path)
    if text.strip() == "":
        raise UserError(f"{what}: empty path (give a folder, e.g. bags/run1)")
    p = Path(text)
    if p.name in ("", ".", "..") or text.rstrip("/").endswith(("/.", "/..")):
        raise UserError(f"{what} '{text}': name a folder of its own (e.g. bags/run1), not '{text}'")
    if p.exists():
        if not p.is_dir():
            raise UserError(f"{what} '{p}': exists and is not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise UserError(f"{what} '{p}': folder is not writable")
        return p
    _writable_ancestor(p, what)
    return p


def check_output_file(
    path: str | os.PathLike[str], what: str, suffixes: Iterable[str] | None = None
) -> Path:
    """An output file the command may write; :class:`UserError` otherwise.

    ``suffixes`` (``".png"``, ...): the file name must end in one of them
    (case-insensitive), so the file written is the file named.
    """
    text = str(path)
    if text.strip() == "":
        raise UserError(f"{what}: empty file name")
    p = Path(text)
    if p.is_dir() or text.endswith("/"):
        raise UserError(f"{what} '{text}': is a folder; give a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise UserError(f"{what} '{p}': file is not writable")
    if suffixes is not None:
        allowed = sorted({s.lower() for s in suffixes})
        if p.suffix.lower() not in allowed:
            problem = f"unknown suffix '{p.suffix}'" if p.suffix else "no suffix"
            raise UserError(f"{what} '{p}': {problem}; use one of {' '.join(allowed)}")
    _writable_ancestor(p, what)
    return p
