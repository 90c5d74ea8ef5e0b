"""What an import hands the store: checked trials, column by column.

A million-row file names a few dozen cells, a couple of policies and a handful of distinct
scores, so the rows share a few `TrialShape`s (cell, policy, status, outcome, operator...)
and differ only in their initial condition, display code and times. `ImportBatch` keeps the
shapes once and, per trial, which shape it has plus the values that really vary, as plain
columns: the bulk insert (`store.writes.bulk`) ships each column to the database in one piece
instead of building, binding and inserting a 22-value tuple per trial.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime

from evo0_eval.scoring import Outcome


@dataclass(frozen=True, slots=True)
class TrialShape:
    """The part of a trial many rows share. `outcome` None: not scored (pending, or an
    invalid trial without a score); `stage_names` are its cell's stages, in order."""

    task: str
    condition: str | None
    level: str | None
    policy: str
    status: str
    outcome: Outcome | None
    operator: str
    station: str | None
    binding: str | None
    artifact: str | None
    invalid_reason: str | None
    stage_names: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class ImportBatch:
    """Checked trials in file order: trial i has shape `shapes[shape[i]]`, the initial
    condition `initial_index[i]` of its task (the label is the task's, from the protocol),
    and the optional columns; an optional column is None when no row gave it a value."""

    shapes: Sequence[TrialShape]
    shape: Sequence[int]
    initial_index: Sequence[int]
    code: Sequence[str | None] | None = None
    started_at: Sequence[datetime | None] | None = None
    ended_at: Sequence[datetime | None] | None = None
    initials_recorded: bool = True  # False: some row named no initial (row order chose it)

    def __post_init__(self) -> None:
        """An optional column with no value in it is stored as None (not shipped at all)."""
        for name in ("code", "started_at", "ended_at"):
            column = getattr(self, name)
            if column is not None and all(v is None for v in column):
                object.__setattr__(self, name, None)

    def __len__(self) -> int:
        return len(self.shape)

    @classmethod
    def joined(cls, pieces: Sequence[ImportBatch]) -> ImportBatch:
        """Consecutive pieces of one file (`transfer.columns` checks a file in chunks) as
        one batch: each piece's shapes are a prefix of the next one's."""
        if len(pieces) == 1:
            return pieces[0]

        def column(name: str) -> list | None:
            if all(getattr(p, name) is None for p in pieces):
                return None
            return [v for p in pieces for v in (getattr(p, name) or [None] * len(p))]

        return cls(
            list(pieces[-1].shapes),
            [s for p in pieces for s in p.shape],
            [i for p in pieces for i in p.initial_index],
            code=column("code"),
            started_at=column("started_at"),
            ended_at=column("ended_at"),
            initials_recorded=all(p.initials_recorded for p in pieces),
        )

    def trial_shapes(self) -> list[TrialShape]:
        """Each trial's shape, in file order (for tests and small imports)."""
        return [self.shapes[i] for i in self.shape]
