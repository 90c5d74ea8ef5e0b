"""What the service hands its faces: plain frozen values, read inside the action's session,
so a face never holds an ORM row (or a session) past the call that produced it."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime

from evo0_eval.protocol.schema import CellKey
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema import models as m


@dataclass(frozen=True)
class TrialView:
    """A trial as a face shows it. `policy` is None while the campaign's arms are hidden
    (blinding.is_revealed decides), so a face cannot show what it must not."""

    id: int
    campaign_id: int
    seq: int
    code: str
    task: str
    condition: str | None
    level: str | None
    initial: str
    pair: int
    status: str
    invalid_reason: str | None
    policy: str | None
    artifact: str | None = None  # the kept video or episode; only once revealed (a path
    # may carry whatever an executor's template put in it)

    @property
    def key(self) -> CellKey:
        return CellKey.of(self)

    @classmethod
    def of(cls, row: m.Trial, revealed: bool) -> TrialView:
        return cls(
            id=row.id,
            campaign_id=row.campaign_id,
            seq=row.seq,
            code=row.code,
            task=row.task,
            condition=row.condition,
            level=row.level,
            initial=row.initial,
            pair=row.pair,
            status=row.status,
            invalid_reason=row.invalid_reason,
            policy=row.policy if revealed else None,
            artifact=row.artifact if revealed else None,
        )


@dataclass(frozen=True)
class Stored:
    """One stored outcome version of a trial (current, or undone and kept in the audit)."""

    trial: TrialView
    version: int
    outcome: Outcome
    operator: str
    recorded_at: datetime


@dataclass(frozen=True)
class Saved:
    """What `record` stored: the outcome, the stopping rule's lines (blinded ones never
    name a policy), whether the campaign is now finished, and whether this was a replay of
    a submission key (nothing new stored). With `record(..., with_next=True)` also the trial
    to run now after it (`next`, read in the save's session: `next_read`)."""

    stored: Stored
    lines: list[str] = field(default_factory=list)
    finished: bool = False
    replay: bool = False
    next: TrialView | None = None
    next_read: bool = False


@dataclass(frozen=True)
class Invalidated:
    trial: TrialView
    reason: str
    replacement: int  # the replacement trial's id (same cell, initial condition and policy)
    lines: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Undone:
    """The trial `undo` sent back to pending, the answers it held (offered again), and the
    stopping rule's lines: a decision the undo took away is withdrawn, and says so."""

    trial: TrialView
    previous: Stored | None
    lines: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Progress:
    done: int
    valid: int  # done + pending
    invalid: int
    cell_done: int
    cell_valid: int
