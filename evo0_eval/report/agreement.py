"""Rater agreement (`evo0-eval review`): how well a second rater's blind scores agree with
the operator's, per table, rater and score scale, and every trial they disagree on.

A scale is what a kappa can be computed over: all binary cells of a table together
(Cohen's kappa on success), all ring cells with the same maximum (quadratic-weighted kappa
over 0..max), and each stage of the staged cells with the same stages (Cohen's kappa per
stage). The statistics are `stats.agreement`'s; this module only pairs the scores and
builds the rows. It reads the store through the report's source, after the report's
refusal of a hidden campaign, so agreement is never shown where the report is not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from evo0_eval.protocol.schema import CellKey
from evo0_eval.report.jsonable import clean
from evo0_eval.scores.base import Outcome
from evo0_eval.stats.agreement import Weights
from evo0_eval.store.reads.review_rows import ReviewPair

AGREEMENT_KEYS = ("table", "rater", "scale", "metric", "n", "agreement", "kappa", "ci_low")
DISAGREEMENTS_LISTED = 200  # per table; the JSON says how many more


@dataclass(frozen=True)
class AgreementRow:
    table: str
    rater: str  # the second rater (compared with the operator's scores)
    scale: str  # "binary", "rings 0..5", "stages picked, placed"
    metric: str  # "success", "ring" or the stage's name
    weights: str  # "none" | "quadratic"
    n: int
    agreement: float | None  # share of trials scored the same
    kappa: float | None
    ci_low: float | None
    ci_high: float | None
    confidence: float = 0.95  # of the interval: 1 - the protocol's analysis.alpha
    undefined: str = ""
    stale: int = 0  # reviews typed before the operator's outcome was amended

    def to_dict(self) -> dict[str, Any]:
        return clean(asdict(self))


@dataclass(frozen=True)
class DisagreementRow:
    table: str
    trial: int
    task: str
    condition: str | None
    level: str | None
    rater: str
    operator: str | None
    first: str  # the operator's score, described by its kind
    second: str  # the rater's
    stale: bool

    def to_dict(self) -> dict[str, Any]:
        return clean(asdict(self))


def _scale(spec) -> tuple[str, list[tuple[str, Any, Weights]]]:
    """(scale name, [(metric, categories, weights)]) of a score kind."""
    stages = spec.stage_names()
    if stages:
        return f"stages {', '.join(stages)}", [(s, (False, True), "none") for s in stages]
    top = spec.max_score
    if top is not None:
        return f"{spec.kind} 0..{top}", [("ring", tuple(range(top + 1)), "quadratic")]
    return spec.kind, [("success", (False, True), "none")]


def _value(metric: str, position: int, score: tuple) -> Any:
    success, ring, stages = score
    if metric == "success":
        return success
    if metric == "ring":
        return ring
    return None if stages is None or position >= len(stages) else stages[position]


def agreement_rows(
    pairs: Sequence[ReviewPair],
    protocols: dict[int, Any],
    names: dict[int, str],
    alphas: dict[int, float],
) -> tuple[list[AgreementRow], list[DisagreementRow]]:
    """Kappa rows per (table, rater, scale, metric), each interval at its protocol's
    `analysis.alpha`, and the disagreements by trial."""
    from evo0_eval.stats.agreement import cohen_kappa

    groups: dict[tuple, list[ReviewPair]] = {}
    specs: dict[tuple, Any] = {}
    disagreements: list[DisagreementRow] = []
    for p in pairs:
        spec = protocols[p.campaign_id].cell(CellKey.of(p)).score
        scale, _ = _scale(spec)
        key = (names[p.campaign_id], p.rater, scale)
        groups.setdefault(key, []).append(p)
        specs[key] = (spec, alphas[p.campaign_id])
        if _differs(p):
            disagreements.append(_disagreement(names[p.campaign_id], p, spec))
    rows = []
    for key, members in groups.items():
        table, rater, scale = key
        spec, alpha = specs[key]
        _, metrics = _scale(spec)
        for position, (metric, categories, weights) in enumerate(metrics):
            both = [
                (_value(metric, position, p.first), _value(metric, position, p.second))
                for p in members
            ]
            both = [(a, b) for a, b in both if a is not None and b is not None]
            k = cohen_kappa(
                [a for a, _ in both], [b for _, b in both], categories, weights=weights, alpha=alpha
            )
            rows.append(
                AgreementRow(
                    table, rater, scale, metric, weights, k.n, k.agreement, k.kappa,
                    k.ci_low, k.ci_high, 1 - alpha, k.undefined, sum(p.stale for p in members),
                )
            )  # fmt: skip
    return rows, disagreements


def _differs(p: ReviewPair) -> bool:
    return tuple(p.first) != tuple(p.second)


def _describe(spec, score: tuple) -> str:
    success, ring, stages = score
    return spec.describe(Outcome(success=success, score=ring, stages=stages))


def _disagreement(table: str, p: ReviewPair, spec) -> DisagreementRow:
    return DisagreementRow(
        table,
        p.trial_id,
        p.task,
        p.condition,
        p.level,
        p.rater,
        p.operator,
        _describe(spec, p.first),
        _describe(spec, p.second),
        p.stale,
    )
