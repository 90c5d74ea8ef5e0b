"""`regress`: did the candidate campaign get worse than the baseline campaign?

Per cell and policy planned in both campaigns, a one-sided test of a drop: exact Boschloo on
success rates (`report.stats.one_sided_drop`), one-sided Brunner-Munzel on ring scores;
Holm-adjusted over every tested cell; a cell "dropped" when its adjusted p is below alpha.
A cell that could not be tested (too few trials, nothing scored) is *untested*, never "ok":
it is listed, and `--strict` makes any untested planned cell a failure. Usage mistakes (the
same campaign twice, an unknown one, no cells in common) are `RegressUsage` errors (exit 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from evo0_eval import stats
from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import CellKey
from evo0_eval.report.model_layout import Column
from evo0_eval.report.tables.build import policy_labels
from evo0_eval.report.tables.spec import column
from evo0_eval.store.reads.counts import Aggregates, CampaignRecord, CellCounts


class RegressUsage(UserError):
    """A regress call that cannot answer its question (exit 2, not 1: no drop was found)."""


@dataclass(frozen=True)
class RegressRow:
    task: str
    condition: str | None
    level: str | None
    metric: str
    policy: str
    k_base: int | None
    n_base: int
    k_cand: int | None
    n_cand: int
    p_value: float | None
    p_adjusted: float | None
    test: str
    dropped: bool
    label: str = ""  # the policy as shown; test doubles say so
    mean_base: float | None = None  # ring cells
    mean_cand: float | None = None


@dataclass
class RegressResult:
    baseline: int
    candidate: int
    alpha: float
    rows: list[RegressRow] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # cells not in both campaigns
    untested: list[str] = field(default_factory=list)  # planned in both, no test possible

    @property
    def dropped(self) -> list[RegressRow]:
        return [r for r in self.rows if r.dropped]

    def exit_code(self, strict: bool = False) -> int:
        """1 on a significant drop (or, with strict, any untested planned cell), else 0."""
        return 1 if self.dropped or (strict and self.untested) else 0


class RegressSource(Protocol):
    """The reads `regress` makes (see `store.reads.queries.ReportQueries`)."""

    def campaigns(self, ids: list[int] | None) -> list[CampaignRecord]: ...

    def counts(
        self,
        campaign_ids: list[int],
        *,
        stages: bool = True,
        paired: dict[int, tuple[str, list[str]]] | None = None,
    ) -> Aggregates: ...


def _cells(camp: CampaignRecord) -> dict[CellKey, Column]:
    return {c.key: column(c) for c in camp.protocol.cells()}


def _name(key: tuple) -> str:
    return "/".join(x for x in key if x)


def _campaigns(
    source: RegressSource, baseline_id: int, candidate_id: int
) -> tuple[CampaignRecord, CampaignRecord]:
    if baseline_id == candidate_id:
        raise RegressUsage("baseline and candidate are the same campaign", location="--candidate")
    try:
        base, cand = source.campaigns([baseline_id, candidate_id])
    except RegressUsage:
        raise
    except UserError as exc:
        raise RegressUsage(exc.message, location=exc.location) from None
    return base, cand


def regress(
    source: RegressSource,
    baseline_id: int,
    candidate_id: int,
    alpha: float = 0.05,
    *,
    rng: Any = None,
) -> RegressResult:
    if not 0 < alpha < 1:
        raise RegressUsage(f"alpha must be between 0 and 1, not {alpha}", location="--alpha")
    base, cand = _campaigns(source, baseline_id, candidate_id)
    base_cols, cand_cols = _cells(base), _cells(cand)
    common = [k for k in base_cols if k in cand_cols]
    if not common:
        raise RegressUsage(
            f"campaigns {base.id} and {cand.id} have no cells in common", location="--candidate"
        )
    agg = source.counts([base.id, cand.id], stages=False)
    counts = {cid: agg.of_campaign(cid) for cid in (base.id, cand.id)}
    result = RegressResult(base.id, cand.id, alpha)
    policies = [p for p in base.protocol.policies.all if p in cand.protocol.policies.all]
    if rng is None:
        import numpy as np

        rng = np.random.default_rng(0)
    raw: list[tuple] = []
    for key in common:
        col, rings = base_cols[key], "rings" in (base_cols[key].kind, cand_cols[key].kind)
        for policy in policies:
            b = counts[base.id].get((*key, policy)) or CellCounts(base.id, *key, policy)
            c = counts[cand.id].get((*key, policy)) or CellCounts(cand.id, *key, policy)
            p, test = _test(b, c, rings, rng)
            if p is None:
                result.untested.append(
                    f"{_name(key)} {policy}: {test} (baseline n={b.n}, candidate n={c.n})"
                )
                continue
            raw.append((key, "score" if rings else col.primary_metric, policy, b, c, p, test))
    for key in base_cols.keys() - cand_cols.keys():
        result.skipped.append(f"{_name(key)}: not in campaign {cand.id}")
    for key in cand_cols.keys() - base_cols.keys():
        result.skipped.append(f"{_name(key)}: not in campaign {base.id}")
    labels = [policy_labels(tuple(policies), counts[cid]) for cid in (base.id, cand.id)]
    adjusted = stats.holm([r[5] for r in raw])
    for (key, metric, policy, b, c, p, test), p_adj in zip(raw, adjusted):
        ring = metric == "score"
        result.rows.append(
            RegressRow(
                task=key[0],
                condition=key[1],
                level=key[2],
                metric=metric,
                policy=policy,
                k_base=None if ring else b.successes,
                n_base=b.n,
                k_cand=None if ring else c.successes,
                n_cand=c.n,
                p_value=p,
                p_adjusted=p_adj,
                test=test,
                dropped=p_adj is not None and p_adj < alpha,
                label=_label(labels[0][policy], labels[1][policy]),
                mean_base=_mean(b) if ring else None,
                mean_cand=_mean(c) if ring else None,
            )
        )
    return result


def _test(b: CellCounts, c: CellCounts, rings: bool, rng: Any) -> tuple[float | None, str]:
    if not (b.n and c.n):
        return None, "no scored trials in one campaign"
    if rings:
        return stats.one_sided_ring_drop(_expand(b.ring_hist), _expand(c.ring_hist), rng=rng)
    return stats.one_sided_drop(b.successes, b.n, c.successes, c.n)


def _expand(hist) -> list[int]:
    return [s for s in sorted(hist) for _ in range(hist[s])]


def _mean(cc: CellCounts) -> float | None:
    n = sum(cc.ring_hist.values())
    return sum(s * k for s, k in cc.ring_hist.items()) / n if n else None


def _label(base: str, cand: str) -> str:
    return cand if base == cand else f"{cand} (baseline run: {base})"
