"""Counts + table layout -> a `Report`: intervals per cell, comparisons vs the baseline with
Holm within each table, one pooled stratified test per table, the descriptive Average.

Every number comes from `report.stats` (scipy, statsmodels). The Holm family of a
table is every comparison in it that has a p-value (binary, staged and ring cells alike);
`TableInfo.holm_family` names them, because whether a claim survives depends on the family.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from evo0_eval import stats
from evo0_eval.protocol.schema import CellKey
from evo0_eval.protocol.schemes import double_prefixes, is_sim_trained
from evo0_eval.report.deviations import table_deviations
from evo0_eval.report.model import (
    AverageRow,
    CellRow,
    Column,
    ComparisonRow,
    Distribution,
    Report,
    TableInfo,
)
from evo0_eval.report.tables import family, sequential
from evo0_eval.report.tables.pooled import pooled_rows
from evo0_eval.stats import rings_large
from evo0_eval.store.reads.counts import CellCounts, DeviationFacts

(DOUBLE_PREFIX,) = double_prefixes()  # the test-double scheme's (protocol.schemes)
MEAN_ONLY = "published mean only (no per-trial scores)"


@dataclass
class Part:
    """One table's inputs: its layout and counts keyed by (task, condition, level, policy)."""

    info: TableInfo
    counts: dict[tuple, CellCounts]
    pairs: dict[tuple, tuple[int, int, int, int]] = field(default_factory=dict)
    paired_skipped: bool = False
    blocks: list[tuple] | None = None  # per-initial-condition outcomes: all-pairs asked for
    sweeps: tuple = ()  # the protocol's `sweeps:` (protocol.sweeps.Sweep)
    seed: int = 0  # the campaign's seed: bootstrap streams derive from it
    unpaired_reason: str = ""  # why no paired test runs (e.g. initial conditions not recorded)
    correlated: str = ""  # why the table's strata are not independent (pooled test invalid)
    facts: DeviationFacts | None = None  # invalid trials, audit events (None: from counts)
    # cell -> success pattern across all policies -> blocks (Cochran's Q, 3+ policies)
    patterns: dict[tuple, dict[tuple[int, ...], int]] = field(default_factory=dict)
    decisions: tuple[dict, ...] = ()  # the stopping rule's standing decisions (stopping_rows)
    withdrawals: tuple[dict, ...] = ()  # decisions withdrawn after an undo or amend


def _shown_binding(uri: str) -> str:
    """A binding as a header shows it: no query or fragment (left to provenance); small
    sim-trained models say so, so none passes for Evo-0 or pi0."""
    shown = uri.split("?")[0].split("#")[0]
    return f"{shown} (sim-trained, not Evo-0 or pi0)" if is_sim_trained(shown) else shown


def policy_labels(policies: tuple[str, ...], counts: dict[tuple, CellCounts]) -> dict[str, str]:
    """`pi0 ← scripted:noisy`, `evo0 ← ws://host:8000`: every policy that was bound to a URI
    is labelled with it, so no table passes a test double or a stand-in off as the model."""
    bound: dict[str, set[str]] = {p: set() for p in policies}
    for (_t, _c, _l, policy), cell in counts.items():
        bound.setdefault(policy, set()).update(b for b in cell.bindings if b)
    return {
        p: (
            f"{p} ← {', '.join(sorted({_shown_binding(b) for b in bound[p]}))}"
            if bound.get(p)
            else p
        )
        for p in policies
    }


def build_report(parts: list[Part], *, rng: Any) -> Report:
    """`rng` only gives the report's bootstrap seed: every cell resamples from its own stream,
    derived from (that seed, campaign seed, cell, policy), so adding a campaign to the report
    leaves every other cell's interval unchanged."""
    report = Report()
    base = bootstrap_seed(rng)
    built: list[list[Any]] = []  # [part, info, cells, comparisons], adjusted in place
    fixed: dict[str, dict] = {}  # table -> the fixed-n p-values sequential ones replaced
    for part in parts:
        info = replace(part.info, labels=policy_labels(part.info.policies, part.counts))
        streams = Streams(base, part.seed)
        cells = _cells(info, part.counts, streams)
        planned = policy_pairs(replace(info, exploratory_baseline=None))
        explore = frozenset(exploratory_pairs(info, planned))
        comps = family.with_roles(info, _comparisons(info, part, cells, streams), explore)
        # the stopped cells' sequential results are in the rows before any family is formed
        comps, fixed[info.name] = sequential.onto_rows(info, comps, part.decisions)
        built.append([part, info, cells, comps])
    _adjust(built)  # the one analysis: every verdict, sentence and bold reads these rows
    for part, info, cells, comps in built:
        fam = tuple(family.comparison_id(c) for c in comps if c.in_family)
        tables = sum(1 for b in built if b[1].protocol == info.protocol)
        totals = [
            sum(getattr(c, a) for c in part.counts.values()) for a in ("n", "invalid", "pending")
        ]
        info = replace(
            info,
            holm_family=fam,
            family_why=family.family_why(info, comps, tables),
            family_members=family.members(comps),
            done=totals[0],
            invalid=totals[1],
            pending=totals[2],
        )
        report.tables.append(info)
        report.cells.extend(cells)
        report.comparisons.extend(comps)
        rows = pooled_rows(info, cells, part)
        pooled = sequential.onto_pooled(info, rows, part.decisions)
        report.pooled.extend(family.pooled_roles(info, pooled))
        report.omnibus.extend(_omnibus(info, part))
        if info.kind == "tasks":
            report.averages.extend(_averages(info, cells))
        report.distributions.extend(_distributions(info, part.counts))
        _multi(report, info, part, cells, Streams(base, part.seed))
        if part.paired_skipped:
            report.notes.append(
                f"{info.name}: paired McNemar tests skipped (campaign too large "
                "for the pairing join)"
            )
        if part.unpaired_reason:
            report.notes.append(f"{info.name}: no paired test: {part.unpaired_reason}")
        if info.exploratory_baseline:
            report.notes.append(
                f"{info.name}: --baseline {info.exploratory_baseline} adds an exploratory "
                f"view (comparisons vs {info.exploratory_baseline}, unadjusted, role "
                f"exploratory); the PRIMARY comparison stays the protocol's, vs {info.baseline}"
            )
        report.notes += sequential.notes(
            info.name, part.decisions, part.withdrawals, fixed[info.name]
        )
        if info.campaign_id is not None:
            report.deviations += table_deviations(report, info, part.facts, paired=bool(part.pairs))
            report.deviations += sequential.withdrawn_deviations(info.name, part.withdrawals)
    from evo0_eval.report.tables.degradation import attach_degradation

    attach_degradation(report, {info.name: part.pairs for part, info, _, _ in built})
    from evo0_eval.report.wording import summarize

    # written last, from the rows as they now are: a stopped cell's sentence cites the
    # sequential p its row shows, never the fixed-n one
    report.summary = summarize(report)
    return report


def _multi(
    report: Report, info: TableInfo, part: Part, cells: list[CellRow], streams: Streams
) -> None:
    """All-pairs comparisons and ranking, and sweep trends, when the protocol asks."""
    from evo0_eval.report.tables.allpairs import all_pairs
    from evo0_eval.report.tables.sweep import sweep_rows

    if part.blocks is not None:
        ranking, pairwise, notes = all_pairs(info, part.blocks, rng=streams.rng("ranking"))
        report.ranking.extend(ranking)
        report.pairwise.extend(pairwise)
        report.notes.extend(notes)
    if part.sweeps:
        report.sweeps.extend(sweep_rows(info, cells, list(part.sweeps)))


def _adjust(built: list[list[Any]]) -> None:
    """Holm per family: the table, or every table of the same protocol (`family: protocol`)."""
    groups: dict[str, list[int]] = {}
    for i, (_part, info, _cells, _comps) in enumerate(built):
        key = (
            info.name
            if info.analysis.get("family", "table") == "table"
            else f"protocol:{info.protocol}"
        )
        groups.setdefault(key, []).append(i)
    for key, members in groups.items():
        joined = [c for i in members for c in built[i][3]]
        adjusted = family.adjust({key: joined})[key]
        for i in members:
            n = len(built[i][3])
            built[i][3], adjusted = adjusted[:n], adjusted[n:]


def bootstrap_seed(rng: Any) -> int:
    """The integer a `numpy.random.default_rng(seed)` was made from (0 if unknown)."""
    entropy = getattr(
        getattr(getattr(rng, "bit_generator", None), "seed_seq", None), "entropy", None
    )
    return int(entropy) if isinstance(entropy, int) else 0


class Streams:
    """Independent bootstrap streams per (report seed, campaign seed, cell, policy, use)."""

    def __init__(self, base: int, campaign_seed: int) -> None:
        self.base, self.campaign_seed = base, campaign_seed

    def rng(self, *identity: Any) -> Any:
        import hashlib
        import json

        import numpy as np

        blob = json.dumps([self.base, self.campaign_seed, *identity], separators=(",", ":"))
        digest = hashlib.sha256(blob.encode()).digest()[:16]
        return np.random.default_rng(np.random.SeedSequence(int.from_bytes(digest, "little")))


def _cells(info: TableInfo, counts: dict[tuple, CellCounts], streams: Streams) -> list[CellRow]:
    rows = []
    for col in info.columns:
        for policy in info.policies:
            cc = counts.get((*col.key, policy)) or CellCounts(0, *col.key, policy)
            rows.extend(_cell_rows(info, col, policy, cc, streams))
    return rows


def _cell_rows(
    info: TableInfo, col: Column, policy: str, cc: CellCounts, streams: Streams
) -> list[CellRow]:
    base: dict[str, Any] = dict(
        table=info.name,
        task=col.task,
        condition=col.condition,
        level=col.level,
        policy=policy,
        label=info.labels.get(policy, policy),
        n=cc.n,
        invalid=cc.invalid,
        pending=cc.pending,
    )
    note = "no scored trials" if cc.n == 0 else ""
    if note == "" and cc.n < stats.MIN_N:
        note = f"too few trials for a test (n<{stats.MIN_N})"
    if col.ordinal and cc.published_mean is not None and not cc.ring_hist:
        return [
            CellRow(
                **base,
                metric="score",
                k=None,
                value=cc.published_mean,
                ci_low=None,
                ci_high=None,
                percent_of_max=100 * cc.published_mean / (col.max_score or 1),
                max_score=col.max_score,
                note=MEAN_ONLY,
            )
        ]
    if col.ordinal:
        mean, low, high = _ring_mean(cc.ring_hist, streams.rng("mean", *col.key, policy))
        if len(cc.ring_hist) == 1 and cc.n > 1:
            note = (note + "; " if note else "") + f"all trials scored {next(iter(cc.ring_hist))}"
        pct = 100 * mean / col.max_score if col.max_score and math.isfinite(mean) else None
        return [
            CellRow(
                **base,
                metric="score",
                k=None,
                value=_f(mean),
                ci_low=_f(low),
                ci_high=_f(high),
                percent_of_max=pct,
                max_score=col.max_score,
                note=note,
            )
        ]
    if col.per_stage:
        passes = [cc.stage_passes.get(i, (name, 0))[1] for i, name in enumerate(col.metrics)]
        passes[-1] = cc.successes  # overall success is the last stage, by definition
        return [_binary_row(base, name, k, cc.n, note) for name, k in zip(col.metrics, passes)]
    return [_binary_row(base, "success", cc.successes, cc.n, note)]


def _binary_row(base: dict, metric: str, k: int, n: int, note: str) -> CellRow:
    low, high = stats.wilson(k, n)
    return CellRow(
        **base,
        metric=metric,
        k=k,
        value=k / n if n else None,
        ci_low=_f(low),
        ci_high=_f(high),
        note=note,
    )


def _ring_mean(hist: Mapping[int, int], rng: Any) -> tuple[float, float, float]:
    n = sum(hist.values())
    if n > rings_large.BOOTSTRAP_MAX_N:
        return rings_large.mean_ci(hist)
    return stats.ring_mean_ci(_expand(hist), rng=rng)


def _expand(hist: Mapping[int, int]) -> list[int]:
    return [s for s in sorted(hist) for _ in range(hist[s])]


def policy_pairs(info: TableInfo) -> list[tuple[str, str]]:
    """(compared, reference) pairs: each compared policy vs the baseline, and with
    `comparisons: all-pairs` every pair of compared policies too (earlier listed as reference)."""
    pairs = [(p, info.baseline) for p in info.policies[1:]]
    if info.analysis.get("comparisons") == "all-pairs":
        rest = info.policies[1:]
        pairs += [(b, a) for i, a in enumerate(rest) for b in rest[i + 1 :]]
    return pairs + exploratory_pairs(info, pairs)


def exploratory_pairs(info: TableInfo, planned: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """`report --baseline X`: every other policy vs X, where the plan has no such pair."""
    x = info.exploratory_baseline
    if x is None:
        return []
    return [(p, x) for p in info.policies if p != x and (p, x) not in planned]


def _comparisons(
    info: TableInfo, part: Part, cells: list[CellRow], streams: Streams
) -> list[ComparisonRow]:
    """Every planned comparison: each stage of a staged cell (not only the last), ring
    cells by their score, binary cells by success."""
    index = {((c.task, c.condition, c.level), c.policy, c.metric): c for c in cells}
    out = []
    for col in info.columns:
        for policy, ref in policy_pairs(info):
            if col.ordinal:
                rng = streams.rng("compare", *col.key, policy, ref)
                out.append(_ring_comparison(info, col, policy, ref, part.counts, rng))
                continue
            for metric in col.metrics:
                pair = (
                    part.pairs.get((*col.key, policy, ref))
                    if metric == col.primary_metric
                    else None
                )
                out.append(
                    _binary_comparison(
                        info,
                        col,
                        metric,
                        index[(col.key, policy, metric)],
                        index[(col.key, ref, metric)],
                        pair,
                    )
                )
    return out


def _binary_comparison(
    info: TableInfo, col: Column, metric: str, cell: CellRow, base: CellRow, pair: tuple | None
) -> ComparisonRow:
    k1, n1, k0, n0 = cell.k or 0, cell.n, base.k or 0, base.n
    res = stats.compare_binary(k1, n1, k0, n0)
    # P(better) is unadjusted: shown only where the cell could be tested at all
    prob = stats.posterior_prob_better(k1, n1, k0, n0) if min(n1, n0) >= stats.MIN_N else None
    paired_p = paired_n = None
    paired_ci: tuple[float | None, float | None] = (None, None)
    if pair is not None:
        n11, n10, n01, n00 = pair
        pairs = (
            [(True, True)] * n11
            + [(True, False)] * n10
            + [(False, True)] * n01
            + [(False, False)] * n00
        )
        paired_p, paired_n = stats.mcnemar_exact(pairs), len(pairs)
        if paired_p is not None:
            from evo0_eval.stats.paired import tango_interval

            paired_ci = tango_interval(n10, n01, len(pairs))
    return ComparisonRow(
        table=info.name,
        task=col.task,
        condition=col.condition,
        level=col.level,
        metric=metric,
        policy=cell.policy,
        baseline=base.policy,
        diff=_f(res.diff),
        diff_ci_low=_f(res.diff_ci_low),
        diff_ci_high=_f(res.diff_ci_high),
        p_value=res.p_value,
        p_adjusted=None,
        test=res.test,
        prob_better=prob,
        paired_p=paired_p,
        paired_n=paired_n if paired_p is not None else None,
        paired_ci_low=paired_ci[0],
        paired_ci_high=paired_ci[1],
        k1=k1,
        n1=n1,
        k0=k0,
        n0=n0,
    )


def _ring_comparison(
    info: TableInfo, col: Column, policy: str, ref: str, counts: dict, rng: Any
) -> ComparisonRow:
    c1 = counts.get((*col.key, policy)) or CellCounts(0, *col.key, policy)
    c0 = counts.get((*col.key, ref)) or CellCounts(0, *col.key, ref)
    h1, h0 = c1.ring_hist, c0.ring_hist
    if not (h1 or h0) and c1.published_mean is not None and c0.published_mean is not None:
        res = stats.Comparison(
            c1.published_mean - c0.published_mean, math.nan, math.nan, None, "no test: " + MEAN_ONLY
        )
    elif h1 and h0 and max(c1.n, c0.n) > rings_large.BOOTSTRAP_MAX_N:
        res = rings_large.compare(h1, h0)
    else:
        res = stats.compare_rings(_expand(h1), _expand(h0), rng=rng)
    return ComparisonRow(
        table=info.name,
        task=col.task,
        condition=col.condition,
        level=col.level,
        metric="score",
        policy=policy,
        baseline=ref,
        diff=_f(res.diff),
        diff_ci_low=_f(res.diff_ci_low),
        diff_ci_high=_f(res.diff_ci_high),
        p_value=res.p_value,
        p_adjusted=None,
        test=res.test,
        n1=c1.n,
        n0=c0.n,
    )


def _omnibus(info: TableInfo, part: Part) -> list[dict]:
    """Cochran's Q per binary cell when 3+ policies ran the same initial conditions; the
    pairwise McNemar p-values are then Holm-adjusted (`paired_p_adjusted`)."""
    from evo0_eval.stats.omnibus import cochran_q

    if len(info.policies) < 3:
        return []
    out = []
    for col in info.columns:
        pats = part.patterns.get(col.key)
        if col.ordinal or not pats:
            continue
        res = cochran_q(pats)
        out.append(
            {
                "table": info.name,
                "task": col.task,
                "condition": col.condition,
                "level": col.level,
                "policies": list(info.policies),
                "blocks": res.blocks,
                "q": res.q,
                "p_value": res.p_value,
                "test": res.test,
                "role": "secondary",
            }
        )
    return out


def _averages(info: TableInfo, cells: list[CellRow]) -> list[AverageRow]:
    """Paper-style Average: mean over tasks of the rate (rings as fraction of max)."""
    out = []
    for policy in info.policies:
        values, trials = [], 0
        for col in info.columns:
            row = next(
                c
                for c in cells
                if CellKey.of(c) == col.key
                and c.policy == policy
                and c.metric == col.primary_metric
            )
            trials += row.n
            if row.value is not None:
                # an ordinal row with a value has its percent of the maximum
                values.append(row.percent_of_max / 100 if col.ordinal else row.value)  # type: ignore[operator]
        value = sum(values) / len(values) if values and len(values) == len(info.columns) else None
        out.append(
            AverageRow(
                table=info.name, policy=policy, value=value, tasks=len(info.columns), trials=trials
            )
        )
    return out


def _distributions(info: TableInfo, counts: dict[tuple, CellCounts]) -> list[Distribution]:
    out = []
    for col in info.columns:
        if not col.ordinal:
            continue
        for policy in info.policies:
            cc = counts.get((*col.key, policy))
            hist = cc.ring_hist if cc else {}
            out.append(
                Distribution(
                    table=info.name,
                    task=col.task,
                    condition=col.condition,
                    level=col.level,
                    policy=policy,
                    counts=tuple(sorted(hist.items())),
                    max_score=col.max_score or 0,
                )
            )
    return out


def _f(x: float | None) -> float | None:
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)
