"""Whose scores a report analyses (`analysis.primary_rater`), and the rater agreement
section, for `report.collect`.

With `primary_rater: operator` (the default) nothing changes. With a rater's name, the
campaign's counts and paired counts come from that rater's reviews alone
(`store.reads.rated`): a trial the rater has not reviewed is left out of the analysis, and a
note says how many and which, so the operator's scores never silently stand in for missing
reviews. What only the operator's scores can give (failure tags, all-pairs blocks, Cochran's
Q, the unchanged-disturbance and station notes) is left out for such a campaign, and the
note says so; the stopping decisions were taken on the operator's scores during the run and
are reported as taken.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from evo0_eval.report.agreement import agreement_rows
from evo0_eval.store.reads.counts import Aggregates, CampaignRecord
from evo0_eval.store.reads.review_rows import Coverage

OPERATOR = "operator"


def rated_campaigns(campaigns: list[CampaignRecord]) -> dict[int, str]:
    """Campaign id -> its primary rater, for campaigns whose primary is not the operator."""
    return {
        c.id: c.protocol.analysis.primary_rater
        for c in campaigns
        if c.protocol.analysis.primary_rater != OPERATOR
    }


def primary_counts(
    source: Any,
    raters: Mapping[int, str],
    agg: Aggregates,
    *,
    stages: bool,
    paired: Mapping[int, Any],
) -> tuple[Aggregates, list[Coverage]]:
    """`agg` with each rater-primary campaign's counts from its rater's reviews."""
    coverage = []
    for cid, rater in raters.items():
        agg, cov = source.rated_counts(agg, cid, rater, stages=stages, paired=paired)
        coverage.append(cov)
    return agg, coverage


def coverage_notes(coverage: list[Coverage], names: Mapping[int, str]) -> list[str]:
    """One line per rater-primary campaign: whose scores, how many reviewed, what is left out."""
    notes = []
    for cov in coverage:
        head = (
            f"{names[cov.campaign_id]}: the analysis uses {cov.rater}'s review scores "
            f"(analysis.primary_rater), {cov.reviewed} of {cov.done} scored trials reviewed"
        )
        if cov.missing:
            listed = ", ".join(map(str, cov.unreviewed))
            more = (
                f" and {cov.missing - len(cov.unreviewed)} more"
                if cov.missing > len(cov.unreviewed)
                else ""
            )
            head += (
                f"; the {cov.missing} not reviewed (trials {listed}{more}) are left out of every "
                "count and comparison, not filled in with the operator's scores"
            )
        notes.append(
            head + "; failure tags, all-pairs blocks, Cochran's Q and the unchanged-disturbance "
            "and station notes need the operator's scores and are left out; the stopping "
            "decisions were taken on the operator's scores during the run"
        )
    return notes


def agreement(
    source: Any, campaigns: list[CampaignRecord], names: Mapping[int, str]
) -> tuple[list, list]:
    """(agreement rows, disagreement rows) of every review of the campaigns; none when the
    source has no reviews to read (a reference table)."""
    if not campaigns or not hasattr(source, "review_pairs"):
        return [], []
    pairs = source.review_pairs([c.id for c in campaigns])
    if not pairs:
        return [], []
    protocols = {c.id: c.protocol for c in campaigns}
    alphas = {c.id: c.protocol.analysis.alpha for c in campaigns}
    return agreement_rows(pairs, protocols, dict(names), alphas)
