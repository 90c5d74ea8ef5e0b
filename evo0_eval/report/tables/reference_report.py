"""Published results as a report (`reference show`) and next to a campaign's cells
(`report --reference`): a lab's reproduction check, one exact test per cell."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from evo0_eval import stats
from evo0_eval.protocol.schema import CellKey
from evo0_eval.report.model import Report
from evo0_eval.report.model_layout import Column, TableInfo
from evo0_eval.report.model_rows import ReferenceCheck
from evo0_eval.report.tables.build import Part, build_report
from evo0_eval.report.tables.cells import MEAN_ONLY
from evo0_eval.report.tables.reference import Reference, Table, reference_rows
from evo0_eval.stats.equivalence import DEFAULT_MARGIN, tost_p
from evo0_eval.store.reads.counts import CellCounts, frozen_map


def _columns(table: Table) -> list[Column]:
    groups: dict[tuple, list] = {}
    for e in table.entries:
        groups.setdefault(CellKey.of(e), []).append(e)
    cols = []
    for (task, cond, level), entries in groups.items():
        metrics = tuple(e.metric for e in entries)
        kind = "rings" if metrics == ("score",) else "stages" if len(metrics) > 1 else "binary"
        n = max(r.n for e in entries for r in e.results.values())
        cols.append(
            Column(
                task=task,
                condition=cond,
                level=level,
                kind=kind,
                metrics=metrics,
                trials=n,
                task_title=task,
                condition_title=cond or "",
                level_title=level if level and level != cond else "",
                max_score=entries[0].score_max,
            )
        )
    return cols


def _counts(table: Table) -> dict[tuple, CellCounts]:
    """Published counts as the store's count type (campaign 0), so they run the same code."""
    out: dict[tuple, CellCounts] = {}
    for col in _columns(table):
        entries = [x for x in table.entries if CellKey.of(x) == col.key]
        for policy in dict.fromkeys(p for e in entries for p in e.results):
            n, mean, passes = 0, None, {}
            for i, e in enumerate(entries):
                res = e.results.get(policy)
                if res is None:
                    continue
                n = n or res.n
                # a score entry holds ScoreResults, the others BinaryResults
                if e.metric == "score":
                    mean = res.mean  # type: ignore[union-attr]  # a ScoreResult
                else:
                    passes[i] = (e.metric, res.k)  # type: ignore[union-attr]  # a BinaryResult
            # the last metric of a cell is its overall success
            successes = passes[max(passes)][1] if passes else 0
            out[(*col.key, policy)] = CellCounts(
                0,
                *col.key,
                policy,
                n=n,
                successes=successes,
                stage_passes=frozen_map(passes),
                published_mean=mean,
            )
    return out


def reference_report(ref: Reference, *, rng: Any) -> Report:
    """The reference's tables with this tool's statistics (Wilson, Boschloo, Holm, CMH)."""
    parts = []
    for table in ref.tables:
        policies = list(
            dict.fromkeys([table.baseline, *(p for e in table.entries for p in e.results)])
        )
        info = TableInfo(
            name=table.id,
            kind="conditions" if any(e.condition for e in table.entries) else "tasks",
            title=f"{table.title} ({table.source.locator})",
            protocol=table.protocol or table.id,
            campaign_id=None,
            baseline=table.baseline,
            policies=tuple(policies),
            labels={p: ref.policies.get(p, p) for p in policies},
            columns=tuple(_columns(table)),
            base_condition="base" if any(e.condition == "base" for e in table.entries) else None,
        )
        parts.append(Part(info=info, counts=_counts(table)))
    report = build_report(parts, rng=rng)
    report.tables = [
        replace(t, labels={p: ref.policies.get(p, p) for p in t.policies}) for t in report.tables
    ]
    report.provenance = {
        "reference": ref.name,
        "title": ref.title,
        "citation": ref.source.citation,
        "url": ref.source.url,
        "locator": ref.source.locator,
    }
    for table in ref.tables:
        if table.assumed_n:
            ns = sorted({r.n for e in table.entries for r in e.results.values()})
            report.notes.append(
                f"{table.id}: trial counts are not published; assumed n = "
                f"{', '.join(map(str, ns))} per cell and policy"
            )
        if table.published_average:
            pub = ", ".join(
                f"{ref.policies.get(p, p)} {v}%" for p, v in table.published_average.percent.items()
            )
            report.notes.append(
                f"{table.id}: published Average {pub} ({table.published_average.note.strip()})"
            )
    from evo0_eval.report.tables.degradation import attach_degradation
    from evo0_eval.report.wording import summarize

    attach_degradation(report, {})  # worded again with the paper's names (no pairs published)
    report.summary = summarize(report)
    return report


def declared_margin(info: TableInfo) -> float:
    """The equivalence margin the protocol declares (`analysis.equivalence_margin`), fixed
    before trial 1; the default when it declares none. Never a report-time choice."""
    return float(info.analysis.get("equivalence_margin") or DEFAULT_MARGIN)


def attach_reference(
    report: Report, ref: Reference, exploratory_margin: float | None = None
) -> Report:
    """Each cell gets the published value for the same protocol, task, condition, level,
    metric and policy: the campaign-minus-paper difference with its Newcombe interval, an
    equivalence test (exact TOST) at +/- the protocol's margin (`declared_margin`),
    Holm-adjusted across the table's checked cells, and the two-sided exact consistency test
    (`stats.consistency`). `exploratory_margin` (report --margin) only adds a note labelled
    exploratory with what that margin would say; no verdict moves.

    A protocol the reference does not name (a sim twin such as `protocols/sim/*`, which
    includes the real protocols cell for cell) is matched cell by cell: each of its cells
    gets the row of the same task, condition, level, metric and policy in the reference's
    protocol tables, when exactly one table has it; the notes say so."""
    by_protocol = {t.protocol: t.id for t in ref.tables if t.protocol}
    assumed = {t.id: t.assumed_n for t in ref.tables}
    rows = {
        (r.table, r.task, r.condition, r.level, r.metric, r.policy): r for r in reference_rows(ref)
    }
    by_cell: dict[tuple, list] = {}
    for row_key, row in rows.items():
        if row.table in by_protocol.values():
            by_cell.setdefault(row_key[1:], []).append(row)
    checks: list[tuple[int, ReferenceCheck]] = []
    matched: dict[str, set[str]] = {}  # protocol not named -> reference tables its cells met
    cells = list(report.cells)
    for i, c in enumerate(cells):
        info = next(t for t in report.tables if t.name == c.table)
        margin = declared_margin(info)
        table_id = by_protocol.get(info.protocol)
        key = (c.task, c.condition, c.level, c.metric, c.policy)
        if table_id is None:
            found = by_cell.get(key, [])
            r = found[0] if len(found) == 1 else None
            if r is not None:
                matched.setdefault(info.protocol, set()).add(r.table)
        else:
            r = rows.get((table_id, *key))
        if r is not None:
            checks.append((i, _check(ref, r, c, margin, assumed.get(r.table, False))))
    for table in {report.cells[i].table for i, _ in checks}:
        mine = [(i, chk) for i, chk in checks if report.cells[i].table == table]
        adjusted = stats.holm([chk.tost_p for _, chk in mine])
        for (i, chk), p in zip(mine, adjusted):
            cells[i] = replace(
                cells[i], reference=replace(chk, tost_p_adjusted=p, verdict=_verdict(chk, p))
            )
    report.cells = cells
    if exploratory_margin is not None:
        report.notes.extend(_exploratory(report, checks, ref, exploratory_margin))
    missing = [t.protocol for t in report.tables if t.protocol not in by_protocol]
    for name in dict.fromkeys(missing):
        if name in matched:
            report.notes.append(
                f"reference {ref.name!r}: protocol {name!r} matched cell by cell (same task, "
                f"condition and level) to {', '.join(sorted(matched[name]))}"
            )
        else:
            report.notes.append(f"reference {ref.name!r} has no table for protocol {name!r}")
    return report


def _exploratory(
    report: Report, checks: list[tuple[int, ReferenceCheck]], ref: Reference, margin: float
) -> list[str]:
    """What another margin would say, per table, as a labelled note (not a verdict)."""
    out = []
    for info in report.tables:
        mine = [(i, chk) for i, chk in checks if report.cells[i].table == info.name]
        if not mine:
            continue
        ps: list[float | None] = []
        for i, chk in mine:
            k, n, k_ref, n_ref = report.cells[i].k, report.cells[i].n, chk.k, chk.n
            if k is None or k_ref is None or n_ref is None:
                ps.append(None)
            else:
                ps.append(tost_p(k, n, k_ref, n_ref, margin))
        shown = sum(1 for p in stats.holm(ps) if p is not None and p < 0.05)
        out.append(
            f"exploratory, not pre-registered (report --margin {margin:g}): at +-{margin * 100:.0f}"
            f" points {shown} of {len(mine)} checked cell(s) of {info.name} would be equivalent "
            f"to {ref.name} (exact TOST, Holm); the verdicts use the protocol's margin "
            f"+-{declared_margin(info) * 100:.0f} points (analysis.equivalence_margin)"
        )
    return out


def _check(ref: Reference, r, c, margin: float, assumed_n: bool) -> ReferenceCheck:
    source = f"{ref.name} {r.source}"
    if r.k is None or c.k is None:
        return ReferenceCheck(
            source=source,
            value=r.value,
            k=r.k,
            n=r.n,
            p_value=None,
            test="no test: " + MEAN_ONLY + " (a ring mean without scores cannot be tested)",
            margin=margin,
            assumed_n=assumed_n,
            diff=(c.value - r.value) if c.value is not None else None,
        )
    p, test = stats.consistency(c.k, c.n, r.k, r.n)
    low, high = stats.newcombe_diff_ci(c.k, c.n, r.k, r.n)
    return ReferenceCheck(
        source=source,
        value=r.value,
        k=r.k,
        n=r.n,
        p_value=p,
        test=test,
        diff=c.k / c.n - r.k / r.n if c.n else None,
        diff_ci_low=_finite(low),
        diff_ci_high=_finite(high),
        margin=margin,
        tost_p=tost_p(c.k, c.n, r.k, r.n, margin),
        assumed_n=assumed_n,
    )


def _verdict(chk: ReferenceCheck, tost_adjusted: float | None, alpha: float = 0.05) -> str:
    if tost_adjusted is None:
        return "no test"
    if tost_adjusted < alpha:
        return "equivalent"
    if chk.p_value is not None and chk.p_value < alpha:
        return "different"
    return "not shown equivalent"


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None
