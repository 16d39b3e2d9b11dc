"""The error types of the bag tools."""

from __future__ import annotations

from jem_msgs_py.cli_errors import UserError


class BagError(RuntimeError):
    """A bag cannot be written or read; the message is one line naming the file and the problem."""

    exit_code = 1  # a damaged or unreadable bag


class BagPathError(BagError, UserError):
    """The path the user gave names no bag (missing, an empty folder, several files)."""

    exit_code = 2
