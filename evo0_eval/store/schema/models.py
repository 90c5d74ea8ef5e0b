"""SQLAlchemy 2 models. Outcomes and events are append-only; a trial row only caches
which outcome is current (and, since migrations 0006 and 0007, that outcome's success, score,
operator, times and tags, for the reports), so every report can be rebuilt from the audit."""

from __future__ import annotations

import json
from collections.abc import Sequence
from datetime import datetime
from typing import TYPE_CHECKING, Any, ClassVar

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    ForeignKey,
    Index,
    Integer,
    String,
    Table,
    Text,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

PENDING, DONE, INVALID = "pending", "done", "invalid"
SKIPPED = "skipped"  # a stopped cell's remaining trials (sequential stopping), never deleted


class Base(DeclarativeBase):
    if TYPE_CHECKING:  # every model here maps one Table (DeclarativeBase says FromClause)
        __table__: ClassVar[Table]


class Campaign(Base):
    __tablename__ = "campaigns"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    protocol_name: Mapped[str] = mapped_column(String(64), index=True)
    protocol_version: Mapped[str] = mapped_column(String(64))
    protocol_sha256: Mapped[str] = mapped_column(String(64))
    protocol_json: Mapped[str] = mapped_column(Text, doc="resolved protocol, canonical JSON")
    protocol_source: Mapped[str] = mapped_column(Text, doc="the YAML file's text as loaded")
    protocol_path: Mapped[str] = mapped_column(Text, default="")
    seed: Mapped[int] = mapped_column(Integer)
    app_version: Mapped[str] = mapped_column(String(32))
    backend: Mapped[str] = mapped_column(String(16), default="operator")
    created_at: Mapped[datetime] = mapped_column(DateTime)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    code_secret: Mapped[str | None] = mapped_column(
        String(64), nullable=True, doc="hex key of the display codes; NULL before 0004"
    )

    trials: Mapped[list[Trial]] = relationship(back_populates="campaign", order_by="Trial.seq")


class Trial(Base):
    __tablename__ = "trials"
    __table_args__ = (
        Index("ix_trials_campaign_seq", "campaign_id", "seq", unique=True),
        Index("ix_trials_campaign_status", "campaign_id", "status"),
        # Shaped for the report's GROUP BY (migration 0007): exactly the grouped columns, in
        # this order, so SQLite aggregates while it scans the index alone, with no sort.
        Index(
            "ix_trials_cell",
            "campaign_id",
            "task",
            "condition",
            "level",
            "policy",
            "status",
            "success",
            "score",
            "binding",
            "operator",
            "tags",
            "stages",
        ),
        # The campaign's span: min/max are one index seek each (0007). PostgreSQL's copy has
        # the same predicate (migration 0007 creates both); it is not declared here because a
        # `postgresql_*` option loads SQLAlchemy's PostgreSQL dialect at every import of the
        # models, SQLite runs included, and autogenerate compares no index predicate.
        *(
            Index(
                f"ix_trials_{name}",
                "campaign_id",
                "status",
                name,
                sqlite_where=text(f"{name} IS NOT NULL"),
            )
            for name in ("started_at", "ended_at")
        ),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id"))
    seq: Mapped[int] = mapped_column(Integer, doc="position in the execution order")
    task: Mapped[str] = mapped_column(String(64))
    condition: Mapped[str | None] = mapped_column(String(64), nullable=True)
    level: Mapped[str | None] = mapped_column(String(64), nullable=True)
    initial: Mapped[str] = mapped_column(String(128))
    initial_index: Mapped[int] = mapped_column(Integer)
    policy: Mapped[str] = mapped_column(String(64))
    code: Mapped[str] = mapped_column(String(16))
    pair: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(16), default=PENDING)
    replaces_id: Mapped[int | None] = mapped_column(ForeignKey("trials.id"), nullable=True)
    outcome_id: Mapped[int | None] = mapped_column(
        ForeignKey("outcomes.id", use_alter=True, name="fk_trial_outcome"), nullable=True
    )
    binding: Mapped[str | None] = mapped_column(Text, nullable=True, doc="policy URI (sim)")
    artifact: Mapped[str | None] = mapped_column(Text, nullable=True, doc="video or log path")
    invalid_reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    # A cache of the current outcome (the one `outcome_id` names; all NULL without one), so
    # that reports read trials alone. Whoever sets `outcome_id` sets these with it:
    # `set_current` below, and store/writes/bulk.py.
    success: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    score: Mapped[int | None] = mapped_column(Integer, nullable=True)
    operator: Mapped[str | None] = mapped_column(String(64), nullable=True)
    started_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    ended_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    tags: Mapped[str | None] = mapped_column(Text, nullable=True, doc="see `tags_text`")
    stages: Mapped[str | None] = mapped_column(Text, nullable=True, doc="see `stages_text`")

    campaign: Mapped[Campaign] = relationship(back_populates="trials")
    outcome: Mapped[Outcome | None] = relationship(foreign_keys=[outcome_id])

    def set_current(self, outcome: Outcome | None) -> None:
        """Make `outcome` current (None: none is), keeping the cached columns exact."""
        self.outcome = outcome
        self.success = None if outcome is None else outcome.success
        self.score = None if outcome is None else outcome.score
        self.operator = None if outcome is None else outcome.operator
        self.started_at = None if outcome is None else outcome.started_at
        self.ended_at = None if outcome is None else outcome.ended_at
        self.tags = None if outcome is None else tags_text(outcome.tags)
        self.stages = (
            None if outcome is None else stages_text([(s.stage, s.passed) for s in outcome.stages])
        )


def tags_text(tags: Sequence[Any] | None) -> str | None:
    """The trial's cached tags: the JSON text SQLAlchemy writes for the outcome's list (what
    migration 0007 copies from it), or NULL when there are none, so an untagged trial adds
    nothing to the cell index. The report groups by this text (a JSON value has no
    equality on PostgreSQL)."""
    return json.dumps(list(tags)) if tags else None


def stages_text(stages: list[tuple[str, bool]] | None) -> str | None:
    """The trial's cached stage results, (stage, passed) in position order, as compact JSON
    (`[["picked",true],["placed",false]]`, which migration 0007 builds in SQL for older
    rows), or NULL without stages. The report groups by it and folds the stage passes from
    the grouped rows: no join of outcome_stages."""
    if not stages:
        return None
    return json.dumps([[name, bool(passed)] for name, passed in stages], separators=(",", ":"))


class Outcome(Base):
    """One version of a trial's score. Never updated; an amend writes a new version."""

    __tablename__ = "outcomes"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id"), index=True)
    version: Mapped[int] = mapped_column(Integer)
    success: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    score: Mapped[int | None] = mapped_column(Integer, nullable=True)
    tags: Mapped[list] = mapped_column(JSON, default=list)
    notes: Mapped[str] = mapped_column(Text, default="")
    operator: Mapped[str] = mapped_column(String(64))
    started_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    ended_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    recorded_at: Mapped[datetime] = mapped_column(DateTime)
    reason: Mapped[str | None] = mapped_column(Text, nullable=True, doc="why it was amended")
    extra: Mapped[dict] = mapped_column(JSON, default=dict, doc="backend details, e.g. latency")
    station: Mapped[str | None] = mapped_column(
        String(64), nullable=True, doc="the station that wrote it (several-station runs)"
    )

    stages: Mapped[list[OutcomeStage]] = relationship(order_by="OutcomeStage.position")


class OutcomeStage(Base):
    __tablename__ = "outcome_stages"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    outcome_id: Mapped[int] = mapped_column(ForeignKey("outcomes.id"), index=True)
    position: Mapped[int] = mapped_column(Integer)
    stage: Mapped[str] = mapped_column(String(64))
    passed: Mapped[bool] = mapped_column(Boolean)


class Event(Base):
    """Append-only audit: created, score, undo, amend, invalidate, replace."""

    __tablename__ = "events"
    __table_args__ = (  # the operator step's reads are lookups (migration 0009)
        Index("ix_events_campaign_kind", "campaign_id", "kind"),
        Index("ix_events_campaign_trial", "campaign_id", "trial_id", "kind"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id"), index=True)
    trial_id: Mapped[int | None] = mapped_column(ForeignKey("trials.id"), nullable=True)
    kind: Mapped[str] = mapped_column(String(16))
    operator: Mapped[str] = mapped_column(String(64))
    at: Mapped[datetime] = mapped_column(DateTime)
    payload: Mapped[dict] = mapped_column(JSON, default=dict)


class Lock(Base):
    """Who is running a campaign now, as a lease: `token` names the holder's run and is the
    compare-and-set key of every takeover; `expires_at` is pushed forward by the holder's
    heartbeat and by each outcome write, so only a lease nobody refreshes expires."""

    __tablename__ = "locks"

    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id"), primary_key=True)
    holder: Mapped[str] = mapped_column(String(128))
    host: Mapped[str] = mapped_column(String(128))
    pid: Mapped[int] = mapped_column(Integer)
    heartbeat: Mapped[datetime] = mapped_column(DateTime, doc="last refresh")
    token: Mapped[str] = mapped_column(String(32), doc="random id of the holding run")
    expires_at: Mapped[datetime] = mapped_column(DateTime)
    pid_ns: Mapped[str | None] = mapped_column(
        String(64), nullable=True, doc="the holder's PID namespace and boot (0008)"
    )


class CellClaim(Base):
    """Which station holds a cell of a several-station campaign, as a lease like `Lock`'s:
    `station IS NULL` or a past `expires_at` means free; `token` is the compare-and-set key.
    One row per cell, ordered by the seq of the cell's first trial (cells stay contiguous)."""

    __tablename__ = "cell_claims"
    __table_args__ = (Index("ix_cell_claims_order", "campaign_id", "first_seq", unique=True),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id"))
    task: Mapped[str] = mapped_column(String(64))
    condition: Mapped[str | None] = mapped_column(String(64), nullable=True)
    level: Mapped[str | None] = mapped_column(String(64), nullable=True)
    first_seq: Mapped[int] = mapped_column(Integer)
    station: Mapped[str | None] = mapped_column(String(64), nullable=True)
    token: Mapped[str | None] = mapped_column(String(32), nullable=True)
    host: Mapped[str | None] = mapped_column(String(128), nullable=True)
    pid: Mapped[int | None] = mapped_column(Integer, nullable=True)
    claimed_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    expires_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    pid_ns: Mapped[str | None] = mapped_column(
        String(64), nullable=True, doc="the station's PID namespace and boot (0008)"
    )


class Review(Base):
    """A second rater's score of a completed trial (`evo0-eval review`, migration 0010): its
    own row beside the outcomes, never one of them, so no review can change what the
    operator stored. One per rater and trial; `outcome_id` is the outcome that was current
    when it was typed (an amend after it is then visible), `code` the fresh code shown."""

    __tablename__ = "reviews"
    __table_args__ = (
        Index("ix_reviews_rater_trial", "campaign_id", "rater", "trial_id", unique=True),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id"))
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id"))
    outcome_id: Mapped[int | None] = mapped_column(ForeignKey("outcomes.id"), nullable=True)
    rater: Mapped[str] = mapped_column(String(64))
    code: Mapped[str] = mapped_column(String(16))
    success: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    score: Mapped[int | None] = mapped_column(Integer, nullable=True)
    stages: Mapped[str | None] = mapped_column(Text, nullable=True, doc="see `stages_text`")
    notes: Mapped[str] = mapped_column(Text, default="")
    face: Mapped[str] = mapped_column(String(16), default="terminal")
    recorded_at: Mapped[datetime] = mapped_column(DateTime)
