"""`regress`: did the candidate campaign get worse than the baseline campaign?

Per cell and policy present in both campaigns, a one-sided exact test of a drop in success
rate (`report.stats.one_sided_drop`), Holm-adjusted over every tested cell; a cell "dropped"
when its adjusted p is below alpha. For a lab's CI of its own policies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import CellKey
from evo0_eval.report import stats
from evo0_eval.report.model import Column
from evo0_eval.report.tables.build import policy_labels
from evo0_eval.report.tables.spec import column
from evo0_eval.store.counts import Aggregates, CampaignRecord


@dataclass(frozen=True)
class RegressRow:
    task: str
    condition: str | None
    level: str | None
    metric: str
    policy: str
    k_base: int
    n_base: int
    k_cand: int
    n_cand: int
    p_value: float | None
    p_adjusted: float | None
    test: str
    dropped: bool
    label: str = ""  # the policy as shown; test doubles say so


@dataclass
class RegressResult:
    baseline: int
    candidate: int
    alpha: float
    rows: list[RegressRow] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    @property
    def dropped(self) -> list[RegressRow]:
        return [r for r in self.rows if r.dropped]


class RegressSource(Protocol):
    """The reads `regress` makes (see `store.queries.ReportQueries`)."""

    def campaigns(self, ids: list[int] | None) -> list[CampaignRecord]: ...

    def counts(self, campaign_ids: list[int], *, stages: bool = True,
               paired: dict[int, tuple[str, list[str]]] | None = None) -> Aggregates: ...


def _cells(camp: CampaignRecord) -> dict[CellKey, Column]:
    return {c.key: column(c) for c in camp.protocol.cells()}


def regress(source: RegressSource, baseline_id: int, candidate_id: int,
            alpha: float = 0.05) -> RegressResult:
    if not 0 < alpha < 1:
        raise UserError(f"alpha must be between 0 and 1, not {alpha}", location="--alpha")
    if baseline_id == candidate_id:
        raise UserError("baseline and candidate are the same campaign", location="--candidate")
    base, cand = source.campaigns([baseline_id, candidate_id])
    base_cols, cand_cols = _cells(base), _cells(cand)
    agg = source.counts([base.id, cand.id], stages=False)
    counts = {cid: agg.of_campaign(cid) for cid in (base.id, cand.id)}
    result = RegressResult(base.id, cand.id, alpha)
    policies = list(dict.fromkeys([*base.protocol.policies.all, *cand.protocol.policies.all]))
    raw: list[tuple] = []
    for key, col in base_cols.items():
        if key not in cand_cols:
            result.skipped.append(f"{'/'.join(x for x in key if x)}: not in campaign {cand.id}")
            continue
        if col.ordinal or cand_cols[key].ordinal:
            result.skipped.append(f"{'/'.join(x for x in key if x)}: ring score (the drop test "
                                  "is for success rates)")
            continue
        for policy in policies:
            b = counts.get(base.id, {}).get((*key, policy))
            c = counts.get(cand.id, {}).get((*key, policy))
            if b is None or c is None or not (b.n and c.n):
                continue
            p, test = stats.one_sided_drop(b.successes, b.n, c.successes, c.n)
            raw.append((key, col.primary_metric, policy, b, c, p, test))
    for key in cand_cols.keys() - base_cols.keys():
        result.skipped.append(f"{'/'.join(x for x in key if x)}: not in campaign {base.id}")
    labels = [policy_labels(tuple(policies), counts.get(cid, {})) for cid in (base.id, cand.id)]
    adjusted = stats.holm([p for *_, p, _test in raw])
    for (key, metric, policy, b, c, p, test), p_adj in zip(raw, adjusted):
        result.rows.append(RegressRow(
            task=key.task, condition=key.condition, level=key.level, metric=metric, policy=policy,
            k_base=b.successes, n_base=b.n, k_cand=c.successes, n_cand=c.n, p_value=p,
            p_adjusted=p_adj, test=test, dropped=p_adj is not None and p_adj < alpha,
            label=_label(labels[0][policy], labels[1][policy])))
    return result


def _label(base: str, cand: str) -> str:
    return cand if base == cand else f"{cand} (baseline run: {base})"
