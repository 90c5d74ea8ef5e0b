"""Every read the reports make, in SQL; the answers are plain frozen counts (`store.reads.counts`).

One GROUP BY over trials alone (each caches its *current* outcome, migrations 0006 and 0007)
gives, per campaign, cell and policy: scored trials, successes, invalid and pending trials,
the ring-score histogram, stage passes, bindings, operators and the failure-tag counts; the
campaign's time span is two index seeks. Python only folds the grouped
rows (tens to hundreds), never one row per trial, so a million-trial campaign reports in
about the time SQLite needs to scan it. Also here: the campaigns a report covers, artifact
links, recorded policy latencies and the paired (McNemar) counts that `regress` and the
report share. `ReportQueries` binds them to one session; `report/` sees only its answers.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime

from sqlalchemy import Integer, and_, case, cast, func, or_, select
from sqlalchemy.orm import Session, object_session

from evo0_eval.store.reads.blinding_rows import unblind_event
from evo0_eval.store.reads.counts import (
    Aggregates,
    Artifact,
    CampaignRecord,
    CampaignSpan,
    CellCounts,
    DeviationFacts,
    Key,
    PolicyCalls,
    frozen_map,
)
from evo0_eval.store.reads.review_rows import Coverage, ReviewPair
from evo0_eval.store.reads.tags import TagFold
from evo0_eval.store.reads.twin import CellTrial
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import lookups
from evo0_eval.textsafe import visible

PAIRED_MAX_TRIALS = 100_000
"""Paired (McNemar) counts cost one more GROUP BY per compared policy; above this many trials
in a campaign they are skipped (the report says so), keeping big reports near one scan."""


@dataclass
class _Cell:
    """Mutable while the grouped rows are folded; frozen into `CellCounts` at the end."""

    n: int = 0
    successes: int = 0
    invalid: int = 0
    pending: int = 0
    stage_passes: dict[int, tuple[str, int]] = field(default_factory=dict)
    ring_hist: dict[int, int] = field(default_factory=dict)
    bindings: set[str] = field(default_factory=set)


@dataclass
class _Span:
    operators: set[str] = field(default_factory=set)
    first: datetime | None = None
    last: datetime | None = None
    done: int = 0
    invalid: int = 0
    pending: int = 0


@dataclass
class _Fold:
    cells: dict[Key, _Cell] = field(default_factory=dict)
    spans: dict[int, _Span] = field(default_factory=dict)
    pairs: dict[tuple, tuple[int, int, int, int]] = field(default_factory=dict)
    paired_skipped: set[int] = field(default_factory=set)
    tags: TagFold = field(default_factory=TagFold)

    def cell(self, key: Key) -> _Cell:
        if key not in self.cells:
            self.cells[key] = _Cell()
        return self.cells[key]

    def freeze(self) -> Aggregates:
        cells = {
            k: CellCounts(
                *k,
                n=c.n,
                successes=c.successes,
                invalid=c.invalid,
                pending=c.pending,
                stage_passes=frozen_map(c.stage_passes),
                ring_hist=frozen_map(c.ring_hist),
                bindings=frozenset(c.bindings),
            )
            for k, c in self.cells.items()
        }
        spans = {
            cid: CampaignSpan(frozenset(s.operators), s.first, s.last, s.done, s.invalid, s.pending)
            for cid, s in self.spans.items()
        }
        return Aggregates(
            frozen_map(cells),
            frozen_map(spans),
            frozen_map(self.pairs),
            frozenset(self.paired_skipped),
            self.tags.rows(),
        )


def aggregate(
    session: Session,
    campaign_ids: list[int],
    *,
    stages: bool = True,
    paired: Mapping[int, tuple[str, list[str]] | list[tuple[str, str]]] | None = None,
) -> Aggregates:
    """Counts for the campaigns; `paired` maps campaign id -> (baseline, compared policies),
    or a list of (policy, reference) pairs, for the McNemar counts."""
    agg = _Fold(spans={cid: _Span() for cid in campaign_ids})
    if not campaign_ids:
        return agg.freeze()
    _fold_main(session, campaign_ids, agg, stages)
    _fold_spans(session, campaign_ids, agg)
    for cid, spec in (paired or {}).items():
        pairs = spec if isinstance(spec, list) else [(p, spec[0]) for p in spec[1]]
        if agg.spans[cid].done <= PAIRED_MAX_TRIALS:
            _fold_pairs(session, cid, pairs, agg)
        else:
            agg.paired_skipped.add(cid)
    return agg.freeze()


MAX_RING = 10  # RingsScore.max is at most 10: scores outside 0..MAX_RING are no ring score


def main_query(campaign_ids: list[int]):
    """One row per (campaign, cell, policy, status, success, score, binding, operator, tags,
    stages) with its count, from `trials` alone: migrations 0006 and 0007 cache the current
    outcome's success, score, operator, tags and stages on each trial, and `ix_trials_cell` is
    exactly these columns in this order, so SQLite aggregates while it scans the index
    alone (no sort, no table rows, no join to outcomes; at a million trials the join cost as
    much again as the scan). The few hundred grouped rows are folded in Python; grouping
    (not CASE sums per score) keeps the per-trial work to one counter."""
    t = m.Trial
    keys = (
        t.campaign_id,
        t.task,
        t.condition,
        t.level,
        t.policy,
        t.status,
        t.success,
        t.score,
        t.binding,
        t.operator,
        t.tags,
        t.stages,
    )
    return select(*keys, func.count()).where(t.campaign_id.in_(campaign_ids)).group_by(*keys)


def _fold_main(session: Session, campaign_ids: list[int], agg: _Fold, stages: bool) -> None:
    parsed: dict[str, list] = {}  # each distinct stages text is parsed once
    for row in session.execute(main_query(campaign_ids)):
        (
            cid,
            task,
            cond,
            level,
            policy,
            status,
            success,
            score,
            binding,
            operator,
            tags,
            staged,
            count,
        ) = row
        cell = agg.cell((cid, task, cond, level, policy))
        span = agg.spans[cid]
        if binding:
            cell.bindings.add(binding)
        if status == m.PENDING:
            cell.pending += count
            span.pending += count
            continue
        if status == m.INVALID:
            cell.invalid += count
            span.invalid += count
            continue
        if status != m.DONE:  # e.g. skipped by sequential stopping: neither scored nor owed
            continue
        cell.n += count
        span.done += count
        if success:
            cell.successes += count
        if score is not None and 0 <= score <= MAX_RING:
            cell.ring_hist[score] = cell.ring_hist.get(score, 0) + count
        if operator:
            span.operators.add(operator)
        agg.tags.add(cid, policy, success, tags, count)
        if stages and staged:
            if staged not in parsed:
                parsed[staged] = json.loads(staged)
            _add_stages(cell, parsed[staged], count)


def _add_stages(cell: _Cell, results: list, count: int) -> None:
    """`count` done trials whose current outcome had these [stage, passed] results."""
    for position, (stage, passed) in enumerate(results):
        _, passes = cell.stage_passes.get(position, (stage, 0))
        cell.stage_passes[position] = (stage, passes + (count if passed else 0))


def span_query(campaign_ids: list[int]):
    """Per campaign: the first start and the last end of its done trials. Each is a
    correlated min/max over one partial index (`ix_trials_started_at`, `ix_trials_ended_at`,
    migration 0007), which SQLite and PostgreSQL both answer with one index seek, not a scan
    (the times in the main GROUP BY were about half its cost)."""
    t, c = m.Trial, m.Campaign

    def edge(agg, column):
        return (
            select(agg(column))
            .where(t.campaign_id == c.id, t.status == m.DONE, column.is_not(None))
            .scalar_subquery()
        )

    return select(c.id, edge(func.min, t.started_at), edge(func.max, t.ended_at)).where(
        c.id.in_(campaign_ids)
    )


def _fold_spans(session: Session, campaign_ids: list[int], agg: _Fold) -> None:
    for cid, first, last in session.execute(span_query(campaign_ids)):
        agg.spans[cid].first, agg.spans[cid].last = first, last


def pairs_query(campaign_id: int, baseline: str, policy: str):
    """Per cell: concordance counts over initial conditions that both policies ran once.

    A GROUP BY per (cell, initial condition) then per cell, not a self-join (which SQLite
    would run as a nested loop without an index on the pairing columns)."""
    t, o = m.Trial, m.Outcome
    is_b, is_p = t.policy == baseline, t.policy == policy
    inner = (
        select(
            t.task,
            t.condition,
            t.level,
            func.max(case((is_b, cast(o.success, Integer)))).label("b"),
            func.max(case((is_p, cast(o.success, Integer)))).label("p"),
            func.sum(case((is_b, 1), else_=0)).label("nb"),
            func.sum(case((is_p, 1), else_=0)).label("np"),
        )
        .select_from(t)
        .join(o, o.id == t.outcome_id)
        .where(
            t.campaign_id == campaign_id,
            t.status == m.DONE,
            t.policy.in_([baseline, policy]),
            o.success.is_not(None),
        )
        .group_by(t.task, t.condition, t.level, t.initial_index)
        .subquery()
    )
    one = and_(inner.c.nb == 1, inner.c.np == 1)

    def count(p: int, b: int):
        return func.sum(case((and_(one, inner.c.p == p, inner.c.b == b), 1), else_=0))

    ambiguous = func.sum(case((or_(inner.c.nb > 1, inner.c.np > 1), 1), else_=0))
    return select(
        inner.c.task,
        inner.c.condition,
        inner.c.level,
        count(1, 1),
        count(1, 0),
        count(0, 1),
        count(0, 0),
        ambiguous,
    ).group_by(inner.c.task, inner.c.condition, inner.c.level)


def _fold_pairs(
    session: Session, campaign_id: int, pairs: list[tuple[str, str]], agg: _Fold
) -> None:
    """Only cells where every initial condition ran at most once per policy are paired:
    with repeats the pairing would be ambiguous."""
    for policy, baseline in pairs:
        for task, cond, level, n11, n10, n01, n00, ambiguous in session.execute(
            pairs_query(campaign_id, baseline, policy)
        ):
            if not ambiguous:
                agg.pairs[(campaign_id, task, cond, level, policy, baseline)] = (
                    int(n11),
                    int(n10),
                    int(n01),
                    int(n00),
                )


def campaign_record(camp: m.Campaign) -> CampaignRecord:
    session = object_session(camp)
    unblinded = session is not None and unblind_event(session, camp.id) is not None
    return CampaignRecord(
        id=camp.id,
        protocol=lookups.campaign_protocol(camp),
        protocol_name=camp.protocol_name,
        protocol_version=camp.protocol_version,
        protocol_sha256=camp.protocol_sha256,
        protocol_path=camp.protocol_path,
        app_version=camp.app_version,
        backend=camp.backend,
        seed=camp.seed,
        created_at=camp.created_at,
        finished_at=camp.finished_at,
        unblinded=unblinded,
    )


def campaigns(session: Session, ids: list[int] | None) -> list[CampaignRecord]:
    """The named campaigns (an unknown id is a UserError), or the latest of each protocol."""
    if ids:
        return [campaign_record(lookups.get_campaign(session, i)) for i in dict.fromkeys(ids)]
    return [campaign_record(c) for c in lookups.latest_campaigns(session)]


def artifacts(session: Session, campaign_ids: list[int], limit: int = 500) -> list[Artifact]:
    """Trials with a stored video or log, for the HTML report's links."""
    t = m.Trial
    q = (
        select(t.campaign_id, t.id, t.task, t.condition, t.level, t.policy, t.status, t.artifact)
        .where(t.campaign_id.in_(campaign_ids), t.artifact.is_not(None))
        .order_by(t.campaign_id, t.seq)
        .limit(limit)
    )
    return [Artifact._make(row) for row in session.execute(q)]


def latency_calls(
    session: Session, campaign_ids: list[int], double_prefix: str
) -> list[PolicyCalls]:
    """Recorded per-call latencies of every policy not bound to a test double (bindings
    starting with `double_prefix`), per campaign and policy, in (campaign, policy) order."""
    if not campaign_ids:
        return []
    t, o = m.Trial, m.Outcome
    rows = session.execute(
        select(t.campaign_id, t.policy, o.extra)
        .join(o, t.outcome_id == o.id)
        .where(
            t.campaign_id.in_(campaign_ids),
            t.binding.is_not(None),
            ~t.binding.startswith(double_prefix),
        )
    ).all()
    calls: dict[tuple[int, str], list[float]] = {}
    for cid, policy, extra in rows:
        calls.setdefault((cid, policy), []).extend((extra or {}).get("latency_ms", []))
    return [
        PolicyCalls(cid, policy, tuple(values)) for (cid, policy), values in sorted(calls.items())
    ]


def last_event_id(session: Session, campaign_id: int) -> int:
    """The newest event id of a campaign (0 if none): every change of its running trial
    (start, score, invalidate, undo) appends an event, so the router re-reads the current
    trial only when this moved, keeping its per-call cost to one indexed lookup."""
    # Core on the session's connection: the router asks on every call, and the ORM path
    # costs several times the indexed lookup itself.
    events = m.Event.__table__
    return (
        session.connection()
        .execute(select(func.max(events.c.id)).where(events.c.campaign_id == campaign_id))
        .scalar()
        or 0
    )


def route_stats(session: Session, campaign_id: int) -> dict[int, dict]:
    """The policy router's latest (cumulative) `route` record per trial: calls, p50_ms,
    p95_ms, faults and, after a server fault, its `fault` reason."""
    rows = session.execute(
        select(m.Event.trial_id, m.Event.payload)
        .where(m.Event.campaign_id == campaign_id, m.Event.kind == "route")
        .order_by(m.Event.id)
    ).all()
    return {trial_id: dict(payload or {}) for trial_id, payload in rows if trial_id is not None}


def route_fault(session: Session, campaign_id: int, trial_id: int) -> str | None:
    """The reason the policy server failed during `trial_id`, as the router recorded it,
    or None: the operator session invalidates such a trial at its next prompt."""
    payloads = session.scalars(
        select(m.Event.payload)
        .where(
            m.Event.campaign_id == campaign_id,
            m.Event.trial_id == trial_id,
            m.Event.kind == "route",
        )
        .order_by(m.Event.id)
    ).all()
    for payload in payloads:
        if (payload or {}).get("fault"):  # the server's words: no control character (a NUL
            return visible(str(payload["fault"]))  # could not be stored as a reason)
    return None


def unchanged_cells(
    session: Session, campaign_id: int, base_condition: str
) -> list[tuple[str, str | None, str | None, str, int]]:
    """Disturbance cells whose scored outcomes equal the base cell's trial for trial, as
    (task, condition, level, policy, trials): the same initial conditions, each scored once
    on both sides, with the same success. A disturbance that changes nothing for a policy
    says the twin's disturbance may be too weak (or the policy blind to it); the report says
    so. Two GROUP BYs (per-cell counts, and a join on the base cell's initial conditions),
    never one row per trial."""
    t, o = m.Trial, m.Outcome
    keys = (t.task, t.condition, t.level, t.policy)
    scored = and_(t.campaign_id == campaign_id, t.status == m.DONE, o.success.is_not(None))
    counts = {
        tuple(row[:4]): (int(row[4]), int(row[5]))
        for row in session.execute(
            select(*keys, func.count(), func.count(t.initial_index.distinct()))
            .select_from(t)
            .join(o, o.id == t.outcome_id)
            .where(scored)
            .group_by(*keys)
        )
    }
    # the base cell's outcomes as a derived table: the join below is then a hash (PostgreSQL)
    # or automatic-index (SQLite) lookup per trial, not a scan of the base cell per trial
    # (grouped, so SQLite materialises it instead of flattening it into a nested loop)
    base = (
        select(t.task, t.policy, t.initial_index, func.max(cast(o.success, Integer)).label("s"))
        .select_from(t)
        .join(o, o.id == t.outcome_id)
        .where(scored, t.condition == base_condition)
        .group_by(t.task, t.policy, t.initial_index)
        .subquery()
    )
    same = session.execute(
        select(
            *keys, func.count(), func.sum(case((cast(o.success, Integer) == base.c.s, 1), else_=0))
        )
        .select_from(t)
        .join(o, o.id == t.outcome_id)
        .join(
            base,
            and_(
                base.c.task == t.task,
                base.c.policy == t.policy,
                base.c.initial_index == t.initial_index,
            ),
        )
        .where(scored, t.condition != base_condition)
        .group_by(*keys)
    )
    out = []
    for task, cond, level, policy, joined, equal in same:
        n, distinct = counts.get((task, cond, level, policy), (0, 0))
        at_base = next(
            (v for k, v in counts.items() if (k[0], k[1], k[3]) == (task, base_condition, policy)),
            (0, 0),
        )
        if 0 < n == distinct == joined == int(equal or 0) == at_base[0] == at_base[1]:
            out.append((task, cond, level, policy, n))
    return sorted(out, key=lambda r: (r[0], r[1] or "", r[2] or "", r[3]))


class ReportQueries:
    """The store side of a report, bound to one open session: what `report.collect` and
    `regress` call (they see these answers, never the session)."""

    def __init__(self, session: Session) -> None:
        self._session = session

    def campaigns(self, ids: list[int] | None) -> list[CampaignRecord]:
        return campaigns(self._session, ids)

    def cell_trials(self, campaign_id: int) -> list[CellTrial]:
        """Per-trial outcomes with their cell and initial condition (report --sim-twin)."""
        from evo0_eval.store.reads.twin import cell_trials

        return cell_trials(self._session, campaign_id)

    def counts(
        self,
        campaign_ids: list[int],
        *,
        stages: bool = True,
        paired: Mapping[int, tuple[str, list[str]] | list[tuple[str, str]]] | None = None,
    ) -> Aggregates:
        return aggregate(self._session, campaign_ids, stages=stages, paired=paired)

    def artifacts(self, campaign_ids: list[int], limit: int) -> list[Artifact]:
        return artifacts(self._session, campaign_ids, limit)

    def latency_calls(self, campaign_ids: list[int], double_prefix: str) -> list[PolicyCalls]:
        return latency_calls(self._session, campaign_ids, double_prefix)

    def safety_cells(self, campaign_ids: list[int]) -> list:
        """Per cell and policy, the safety limits' counts (store.reads.safety)."""
        from evo0_eval.store.reads.safety import cell_counts

        return cell_counts(self._session, campaign_ids)

    def cell_metrics(self, campaign_ids: list[int]) -> list:
        """Per cell and policy, its done trials' execution metrics (the duration table)."""
        from evo0_eval.store.reads.execution import cell_metrics

        return cell_metrics(self._session, campaign_ids)

    def identities(self, campaign_ids: list[int]) -> dict[int, list]:
        """Per campaign, its policy servers' recorded fingerprints (store.reads.identities)."""
        from evo0_eval.store.reads.identities import identities

        return {cid: identities(self._session, cid) for cid in campaign_ids}

    def block_outcomes(self, campaign_id: int) -> list[tuple]:
        """Per (cell, initial condition, policy): scored trials and successes (all-pairs)."""
        from evo0_eval.store.reads.blocks import block_outcomes

        return block_outcomes(self._session, campaign_id)

    def decisions(self, campaign_ids: list[int]) -> dict[int, list[dict]]:
        """Sequential-stopping decisions per campaign (plain payloads; see store.reads.interim)."""
        from evo0_eval.store.reads.interim import decisions_by_campaign

        return decisions_by_campaign(self._session, campaign_ids)

    def scored_trials(self, campaign_id: int) -> list:
        """The stored current outcomes a stopping decision is replayed from (the report
        recomputes the decisions from them rather than trust a stored payload)."""
        from evo0_eval.store.reads.interim import scored_trials

        return scored_trials(self._session, campaign_id, stages=True)

    def withdrawals(self, campaign_ids: list[int]) -> dict[int, list[dict]]:
        """Decisions withdrawn per campaign (an undo or amend took their outcomes away)."""
        from evo0_eval.store.reads.interim import withdrawals_by_campaign

        return withdrawals_by_campaign(self._session, campaign_ids)

    def unchanged_cells(self, campaign_id: int, base_condition: str) -> list[tuple]:
        return unchanged_cells(self._session, campaign_id, base_condition)

    def deviations(self, campaign_ids: list[int]) -> dict[int, DeviationFacts]:
        from evo0_eval.store.reads.deviations import deviation_facts

        return deviation_facts(self._session, campaign_ids)

    def station_outcomes(self, campaign_id: int) -> list[tuple]:
        from evo0_eval.store.reads.by_station import binary_by_station

        return binary_by_station(self._session, campaign_id)

    def patterns(
        self, campaign_id: int, policies: list[str]
    ) -> dict[tuple, dict[tuple[int, ...], int]]:
        from evo0_eval.store.reads.deviations import outcome_patterns

        return outcome_patterns(self._session, campaign_id, policies)

    def review_pairs(self, campaign_ids: list[int]) -> list[ReviewPair]:
        """Every second rater's review beside the operator's current score."""
        from evo0_eval.store.reads.reviews import review_pairs

        return review_pairs(self._session, campaign_ids)

    def rated_counts(
        self,
        agg: Aggregates,
        campaign_id: int,
        rater: str,
        *,
        stages: bool = True,
        paired: Mapping[int, tuple[str, list[str]] | list[tuple[str, str]]] | None = None,
    ) -> tuple[Aggregates, Coverage]:
        """`agg` with the campaign's counts from `rater`'s reviews instead of the operator's
        scores, and how much the rater covered (store.reads.rated)."""
        from evo0_eval.store.reads.rated import rated_aggregate
        from evo0_eval.store.reads.review_rows import with_campaign

        rated, coverage = rated_aggregate(
            self._session, campaign_id, rater, stages=stages, paired=paired
        )
        return with_campaign(agg, campaign_id, rated), coverage
