"""The reads a report makes, bound to one session: `ReportQueries` is what `report.collect`
and `regress` call (they see its plain frozen answers, never the session). The campaigns a
report covers, artifact links and recorded policy latencies are read here; the counts come
from `store.reads.report_counts`, and the other reads from their own modules.
"""

from __future__ import annotations

from collections.abc import Mapping

from sqlalchemy import select
from sqlalchemy.orm import Session, object_session

from evo0_eval.store.reads.blinding_rows import unblind_event
from evo0_eval.store.reads.counts import (
    Aggregates,
    Artifact,
    CampaignRecord,
    DeviationFacts,
    PolicyCalls,
)
from evo0_eval.store.reads.report_counts import aggregate
from evo0_eval.store.reads.review_rows import Coverage, ReviewPair
from evo0_eval.store.reads.twin import CellTrial
from evo0_eval.store.reads.unchanged import unchanged_cells
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import lookups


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
