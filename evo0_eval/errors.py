"""User-facing errors: one line, a location when there is one, never a traceback."""

from __future__ import annotations


class UserError(Exception):
    """A mistake the user can fix; the CLI prints it as one line and exits 1."""

    def __init__(self, message: str, location: str | None = None):
        super().__init__(message)
        self.message = message
        self.location = location

    def __str__(self) -> str:
        return f"{self.location}: {self.message}" if self.location else self.message


class ProtocolErrors(UserError):
    """Every problem found in a protocol, each already formatted as FILE:LINE:COL: message."""

    def __init__(self, lines: list[str]):
        super().__init__("\n".join(lines))
        self.lines = lines
