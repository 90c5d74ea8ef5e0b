"""One-transaction bulk insert of an imported campaign (campaign, trials, outcomes, stages,
one audit event): all of it commits, or none of it. Beside `repo.py`, this is the store's only
other writer of trials; `transfer.importer` checks the rows and hands them here as
`ImportedTrial`s.

Rows go in through Core `executemany` with ids assigned up front (the transaction holds
SQLite's write lock, and on PostgreSQL an EXCLUSIVE lock on trials and outcomes, so no one
else can take them; the id sequences are moved past them before commit); a million trials
take tens of seconds, not the hours that one ORM commit per trial would.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select, text, update
from sqlalchemy.orm import Session

from evo0_eval.protocol.loader import LoadedProtocol
from evo0_eval.protocol.schema import CellKey
from evo0_eval.schedule.planner import CodeDrawer
from evo0_eval.scoring import Outcome
from evo0_eval.store import models as m
from evo0_eval.store.repo import pinned_campaign, utcnow

CHUNK = 50_000
DRAWN_CODES_MAX = 100_000  # blinding codes are 4 characters: enough for this many trials


@dataclass(frozen=True, slots=True)
class ImportedTrial:
    """One checked row of an import file: what a trial, its outcome and stages are made of."""

    line: int
    task: str
    condition: str | None
    level: str | None
    initial: str
    initial_index: int
    policy: str
    code: str | None
    status: str
    outcome: Outcome | None
    operator: str
    started_at: datetime | None
    ended_at: datetime | None
    binding: str | None
    artifact: str | None
    invalid_reason: str | None
    initial_given: bool = True  # False: the row named no initial condition (row order chose)


def _codes(trials: list[ImportedTrial], seed: int) -> Iterator[str]:
    drawer = CodeDrawer(random.Random(f"{seed}:import"), {t.code for t in trials if t.code})
    for seq, t in enumerate(trials):
        if t.code:
            yield t.code
        else:
            yield drawer.draw() if len(trials) <= DRAWN_CODES_MAX else f"I{seq:x}"


def _chunks(rows: Iterator[dict], size: int = CHUNK) -> Iterator[list[dict]]:
    chunk: list[dict] = []
    for row in rows:
        chunk.append(row)
        if len(chunk) >= size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def insert_campaign(session: Session, loaded: LoadedProtocol, trials: list[ImportedTrial],
                    source: str, operator: str = "import") -> m.Campaign:
    protocol = loaded.protocol
    now = utcnow()
    camp = pinned_campaign(loaded, seed=protocol.seed, backend="import", created_at=now)
    camp.finished_at = now if all(t.status != m.PENDING for t in trials) else None
    session.add(camp)
    session.flush()
    _lock_id_ranges(session)
    trial_id = (session.scalar(select(func.max(m.Trial.id))) or 0) + 1
    outcome_id = (session.scalar(select(func.max(m.Outcome.id))) or 0) + 1
    stage_names = {c.key: list(c.score.stage_names()) for c in protocol.cells()
                   if c.score.stage_names()}
    trial_rows, outcome_rows, stage_rows = _rows(camp.id, trials, trial_id, outcome_id, now,
                                                protocol.seed, stage_names)
    for table, rows in ((m.Trial.__table__, trial_rows), (m.Outcome.__table__, outcome_rows),
                        (m.OutcomeStage.__table__, stage_rows)):
        for chunk in _chunks(rows):
            session.execute(table.insert(), chunk)
    _link_outcomes(session, camp.id)
    _advance_sequences(session)
    session.add(m.Event(campaign_id=camp.id, trial_id=None, kind="import", operator=operator,
                        at=now, payload={"source": source, "trials": len(trials),
                                         "sha256": loaded.sha256,
                                         "initials_recorded": all(t.initial_given
                                                                  for t in trials)}))
    session.commit()
    return camp


_PRESET_IDS = ("trials", "outcomes")  # tables whose ids this module assigns itself


def _lock_id_ranges(session: Session) -> None:
    """PostgreSQL: until commit, nobody else inserts trials or outcomes (readers go on), so
    the max(id) read next stays the max. SQLite's write lock already guarantees that."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text(f"LOCK TABLE {', '.join(_PRESET_IDS)} IN EXCLUSIVE MODE"))


def _advance_sequences(session: Session) -> None:
    """PostgreSQL ids come from sequences, which explicit ids do not move: set each past the
    ids just inserted, or the next ordinary insert would collide with them."""
    if session.get_bind().dialect.name != "postgresql":
        return
    for table in _PRESET_IDS:  # names are ours, not user input
        session.execute(text(
            f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), "
            f"(SELECT COALESCE(MAX(id), 0) + 1 FROM {table}), false)"))


def _link_outcomes(session: Session, campaign_id: int) -> None:
    """Point each trial at its outcome in one statement. Trials go in first without it:
    with foreign keys enforced, a deferred trial -> outcome reference would make SQLite scan
    the (unindexed) trials.outcome_id for every inserted outcome."""
    t, o = m.Trial.__table__, m.Outcome.__table__
    current = select(o.c.id).where(o.c.trial_id == t.c.id).scalar_subquery()
    session.execute(update(t).where(t.c.campaign_id == campaign_id).values(outcome_id=current))


def _rows(campaign_id: int, trials: list[ImportedTrial], trial_id: int, outcome_id: int,
          now, seed: int, stage_names: dict[tuple, list[str]]):
    """Three generators (trials, outcomes, stages) over the same ids; pairs number the
    (cell, initial condition) blocks in order of first appearance; a trial after an invalid
    one of the same cell, policy and initial condition is its replacement."""
    pairs: dict[tuple, int] = {}
    ids = []
    next_outcome = outcome_id
    for seq, t in enumerate(trials):
        oid = None
        if t.outcome is not None:
            oid, next_outcome = next_outcome, next_outcome + 1
        ids.append((trial_id + seq, oid))
    codes = list(_codes(trials, seed))

    def trial_gen():
        invalid: dict[tuple, int] = {}  # the latest invalid trial per (cell, policy, initial)
        for seq, t in enumerate(trials):
            pair = pairs.setdefault((t.task, t.condition, t.level, t.initial_index), len(pairs))
            tid = ids[seq][0]
            key = (t.task, t.condition, t.level, t.policy, t.initial_index)
            replaces = invalid.pop(key, None)
            if t.status == m.INVALID:
                invalid[key] = tid
            yield dict(id=tid, campaign_id=campaign_id, seq=seq, task=t.task,
                       condition=t.condition, level=t.level, initial=t.initial,
                       initial_index=t.initial_index, policy=t.policy, code=codes[seq],
                       pair=pair, status=t.status, replaces_id=replaces, outcome_id=None,
                       binding=t.binding, artifact=t.artifact,
                       invalid_reason=t.invalid_reason if t.status == m.INVALID else None)

    def outcome_gen():
        for seq, t in enumerate(trials):
            tid, oid = ids[seq]
            if oid is None:
                continue
            o = t.outcome
            yield dict(id=oid, trial_id=tid, version=1, success=o.success, score=o.score,
                       tags=list(o.tags), notes=o.notes, operator=t.operator,
                       started_at=t.started_at, ended_at=t.ended_at, recorded_at=now,
                       reason=None, extra=dict(o.extra))

    def stage_gen():
        for seq, t in enumerate(trials):
            oid = ids[seq][1]
            if oid is None or t.outcome.stages is None:
                continue
            names = stage_names[CellKey.of(t)]
            for pos, passed in enumerate(t.outcome.stages):
                yield dict(outcome_id=oid, position=pos, stage=names[pos], passed=passed)

    return trial_gen(), outcome_gen(), stage_gen()
