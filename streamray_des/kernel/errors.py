"""Errors that the command line turns into exit status 2 (bad input)."""

from __future__ import annotations

from pathlib import Path


class BadInputError(Exception):
    """Bad user input: a file, the field within it and the reason, on one line.

    `streamray` prints ``str(error)`` alone on stderr and exits with status 2.
    """

    def __init__(self, source: str | Path | None, field: str | None, reason: str) -> None:
        self.source = None if source is None else str(source)
        self.field = field
        self.reason = reason
        super().__init__(self._line())

    def __reduce__(self) -> tuple[type[BadInputError], tuple[str | None, str | None, str]]:
        # Rebuilt from its three parts, so it survives pickling (a sweep's worker processes).
        return (type(self), (self.source, self.field, self.reason))

    def _line(self) -> str:
        where = ": ".join(part for part in (self.source, self.field) if part)
        text = f"{where}: {self.reason}" if where else self.reason
        return " ".join(text.split())  # always one line


def warn(source: str | Path | None, field: str | None, reason: str) -> None:
    """Print a one-line warning (file, field, reason, as a `BadInputError` names them) on
    stderr: for input that is accepted but probably not what the user meant."""
    import sys

    print(f"streamray: warning: {BadInputError(source, field, reason)}", file=sys.stderr)
