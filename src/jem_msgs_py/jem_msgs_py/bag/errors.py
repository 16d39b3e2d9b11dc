"""The one error type of the bag tools."""

from __future__ import annotations


class BagError(RuntimeError):
    """A bag cannot be written or read; the message is one line naming the file and the problem."""
