"""Counts + table layout -> a `Report`: intervals per cell, comparisons vs the baseline with
Holm within each table, one pooled stratified test per table, the descriptive Average.

Every number comes from `report.stats` (scipy, statsmodels). The Holm family of a
table is every comparison in it that has a p-value (binary, staged and ring cells alike);
`TableInfo.holm_family` names them, because whether a claim survives depends on the family.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from evo0_eval.protocol.schemes import double_prefixes, is_sim_trained
from evo0_eval.report.deviations import table_deviations
from evo0_eval.report.model import Report
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.model_rows import CellRow
from evo0_eval.report.tables import family, sequential
from evo0_eval.report.tables.cells import average_rows, cell_rows, distribution_rows
from evo0_eval.report.tables.comparisons import (
    comparison_rows,
    exploratory_pairs,
    omnibus_rows,
    policy_pairs,
)
from evo0_eval.report.tables.pooled import pooled_rows
from evo0_eval.report.tables.streams import Streams, bootstrap_seed
from evo0_eval.store.reads.counts import CellCounts, DeviationFacts

(DOUBLE_PREFIX,) = double_prefixes()  # the test-double scheme's (protocol.schemes)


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
        cells = cell_rows(info, part.counts, streams)
        planned = policy_pairs(replace(info, exploratory_baseline=None))
        explore = frozenset(exploratory_pairs(info, planned))
        comps = family.with_roles(
            info, comparison_rows(info, part.counts, part.pairs, cells, streams), explore
        )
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
        report.omnibus.extend(omnibus_rows(info, part.patterns))
        if info.kind == "tasks":
            report.averages.extend(average_rows(info, cells))
        report.distributions.extend(distribution_rows(info, part.counts))
        _multi(report, info, part, cells, Streams(base, part.seed))
        report.notes += _table_notes(info, part, fixed[info.name])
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


def _table_notes(info: TableInfo, part: Part, fixed: dict) -> list[str]:
    """The table's notes: paired tests skipped or impossible, the exploratory baseline's
    view, and the stopping rule's (`fixed`: the fixed-n p-values sequential ones replaced)."""
    notes = []
    if part.paired_skipped:
        notes.append(
            f"{info.name}: paired McNemar tests skipped (campaign too large for the pairing join)"
        )
    if part.unpaired_reason:
        notes.append(f"{info.name}: no paired test: {part.unpaired_reason}")
    if info.exploratory_baseline:
        notes.append(
            f"{info.name}: --baseline {info.exploratory_baseline} adds an exploratory "
            f"view (comparisons vs {info.exploratory_baseline}, unadjusted, role "
            f"exploratory); the PRIMARY comparison stays the protocol's, vs {info.baseline}"
        )
    return notes + sequential.notes(info.name, part.decisions, part.withdrawals, fixed)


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
