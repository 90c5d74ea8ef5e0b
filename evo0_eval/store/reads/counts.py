"""What the store's report queries return: plain, frozen counts (no Session, no ORM row, no
SQLAlchemy import), so `report/` builds statistics from data it cannot write back through.

`queries.py` fills these; `report/` and `regress/` only read them. Reference data (published
counts) is expressed in the same types, so a paper's table and a campaign run the same code.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    from evo0_eval.protocol.schema import Protocol

Key = tuple[int, str, str | None, str | None, str]  # campaign, task, condition, level, policy
CellKeyPolicy = tuple[str, str | None, str | None, str]  # task, condition, level, policy

_EMPTY: Mapping = MappingProxyType({})


@dataclass(frozen=True)
class CellCounts:
    """One cell and policy of one campaign."""

    campaign_id: int
    task: str
    condition: str | None
    level: str | None
    policy: str
    n: int = 0  # done trials with a current outcome
    successes: int = 0
    invalid: int = 0
    pending: int = 0
    # position -> (stage, passes)
    stage_passes: Mapping[int, tuple[str, int]] = field(default_factory=lambda: _EMPTY)
    ring_hist: Mapping[int, int] = field(default_factory=lambda: _EMPTY)  # score -> trials
    bindings: frozenset[str] = frozenset()
    published_mean: float | None = None  # reference data: a ring mean without the scores

    @property
    def key(self) -> Key:
        return (self.campaign_id, self.task, self.condition, self.level, self.policy)


@dataclass(frozen=True)
class CampaignSpan:
    """Per campaign: who scored, when, and how many trials are in each state."""

    operators: frozenset[str] = frozenset()
    first: datetime | None = None
    last: datetime | None = None
    done: int = 0
    invalid: int = 0
    pending: int = 0


Pairs = tuple[int, int, int, int]  # (both, only policy, only baseline, neither)


@dataclass(frozen=True)
class Aggregates:
    cells: Mapping[Key, CellCounts] = field(default_factory=dict)
    spans: Mapping[int, CampaignSpan] = field(default_factory=dict)
    # (campaign, task, condition, level, policy, baseline) -> Pairs
    pairs: Mapping[tuple, Pairs] = field(default_factory=dict)
    paired_skipped: frozenset[int] = frozenset()
    # (campaign, policy, tag, failed trials with the tag, failed, scored): store.reads.tags
    failure_tags: tuple[tuple[int, str, str, int, int, int], ...] = ()

    def of_campaign(self, campaign_id: int) -> dict[CellKeyPolicy, CellCounts]:
        """The campaign's cell counts keyed by (task, condition, level, policy)."""
        return {k[1:]: c for k, c in self.cells.items() if k[0] == campaign_id}

    def pairs_of(self, campaign_id: int) -> dict[tuple, Pairs]:
        return {k[1:]: v for k, v in self.pairs.items() if k[0] == campaign_id}


@dataclass(frozen=True)
class CampaignRecord:
    """A campaign as reports need it: its pinned protocol and provenance fields, and whether
    an `unblind` event was recorded (with the protocol, the finish and the backend, what
    `protocol.disclosure` decides from: the report library refuses a hidden campaign)."""

    id: int
    protocol: Protocol
    protocol_name: str
    protocol_version: str
    protocol_sha256: str
    protocol_path: str | None
    app_version: str
    backend: str
    seed: int
    created_at: datetime | None
    finished_at: datetime | None
    unblinded: bool = False


class Artifact(NamedTuple):
    """A trial with a stored video or log (the HTML report links them)."""

    campaign: int
    trial: int
    task: str
    condition: str | None
    level: str | None
    policy: str
    status: str
    artifact: str


class PolicyCalls(NamedTuple):
    """Every recorded per-call latency of one policy in one campaign, in milliseconds."""

    campaign_id: int
    policy: str
    latency_ms: tuple[float, ...]


def frozen_map(d: dict[Any, Any]) -> Mapping[Any, Any]:
    return MappingProxyType(dict(d))


class InvalidTrial(NamedTuple):
    """An invalidated trial, why, and whether a replacement of it was scored."""

    trial: int
    task: str
    condition: str | None
    level: str | None
    policy: str
    reason: str | None
    replaced: bool


class AuditEvent(NamedTuple):
    """An amendment, undo, unblinding or protocol change from the append-only event log."""

    kind: str
    trial: int | None
    at: datetime | None
    reason: str | None


class SkippedTrial(NamedTuple):
    trial: int
    task: str
    condition: str | None
    level: str | None
    policy: str


@dataclass(frozen=True)
class DeviationFacts:
    """What a campaign did differently from its plan, as the deviations section needs it.
    Lists are capped (`*_total` counts all); `initials_recorded` is False for an import
    whose rows named no initial condition (row order filled them in)."""

    campaign_id: int
    invalid: tuple[InvalidTrial, ...] = ()
    invalid_total: int = 0
    events: tuple[AuditEvent, ...] = ()
    event_counts: Mapping[str, int] = field(default_factory=lambda: _EMPTY)
    last_scored: datetime | None = None
    skipped: tuple[SkippedTrial, ...] = ()
    skipped_total: int = 0
    pending_total: int = 0  # trials still to score now: an unblinding with any is early
    protocol_changes: tuple[AuditEvent, ...] = ()
    initials_recorded: bool = True
    imported: bool = False
    import_complete: bool = False  # an import whose file held every planned trial


@dataclass
class CellTally:
    """A cell's counts while rows are folded (the report's GROUP BY, or a rater's scores in
    store.reads.rated); `frozen` makes the `CellCounts` the report reads."""

    n: int = 0
    successes: int = 0
    invalid: int = 0
    pending: int = 0
    stage_passes: dict[int, tuple[str, int]] = field(default_factory=dict)
    ring_hist: dict[int, int] = field(default_factory=dict)
    bindings: set[str] = field(default_factory=set)

    def frozen(self, key: Key) -> CellCounts:
        return CellCounts(
            *key,
            n=self.n,
            successes=self.successes,
            invalid=self.invalid,
            pending=self.pending,
            stage_passes=frozen_map(self.stage_passes),
            ring_hist=frozen_map(self.ring_hist),
            bindings=frozenset(self.bindings),
        )
