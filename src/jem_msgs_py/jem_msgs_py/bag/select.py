"""Topic selection shared by the recorder and the replay: names or glob-like patterns."""

from __future__ import annotations

import re
from collections.abc import Sequence


def _pattern(text: str) -> re.Pattern[str]:
    """A topic pattern as a regex: '**' any number of name tokens, '*' one token."""
    if not text.startswith("/"):
        raise ValueError(f"topic pattern {text!r} is not fully qualified (starts with /)")
    out = ""
    for token in text.strip("/").split("/"):
        if token == "**":
            out += r"(/[^/]+)*"
        else:
            out += "/" + re.escape(token).replace(r"\*", "[^/]+")
    return re.compile(out)


class TopicSelector:
    """Which topic names are recorded: ``patterns`` minus ``exclude_regex``."""

    def __init__(self, patterns: Sequence[str], exclude_regex: str = "") -> None:
        self.patterns = tuple(_pattern(p) for p in patterns)
        try:
            self.exclude = re.compile(exclude_regex) if exclude_regex else None
        except re.error as exc:
            raise ValueError(f"bad exclude regex {exclude_regex!r} ({exc})") from None

    def wants(self, name: str) -> bool:
        if self.exclude is not None and self.exclude.match(name):
            return False
        return any(p.fullmatch(name) for p in self.patterns)
