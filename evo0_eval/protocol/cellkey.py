"""A cell's typed identity, in a module of its own: the readers that only name cells (a
status count, a stored row) import it without the pydantic schema."""

from __future__ import annotations

from typing import Any, NamedTuple


class CellKey(NamedTuple):
    """A cell's identity: (task, condition, level) ids; condition and level are None for a
    protocol without conditions. A tuple, so it compares and hashes like the rows it keys."""

    task: str
    condition: str | None
    level: str | None

    @classmethod
    def of(cls, obj: Any) -> CellKey:
        """The key of anything with task, condition and level attributes (a trial, a row)."""
        return cls(obj.task, obj.condition, obj.level)
