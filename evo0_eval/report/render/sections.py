"""Grids for the statistics beside each table: comparisons vs the baseline (with the Holm
family they were adjusted in), the pooled primary endpoint, the published reference and the
provenance. Every renderer draws the same grids."""

from __future__ import annotations

from dataclasses import dataclass, field

from evo0_eval.report.model import ComparisonRow, Report, TableInfo
from evo0_eval.report.render.layout import (
    Grid, GridCell, GridRow, cell_name, main_grid, num, pct, pval,
)


@dataclass
class Section:
    """One table of the report and the grids that go with it."""

    info: TableInfo
    main: Grid
    comparisons: Grid
    reference: Grid | None = None
    extra: list[Grid] = field(default_factory=list)


def sections(report: Report) -> list[Section]:
    out = []
    for info in report.tables:
        ref = reference_grid(report, info)
        from evo0_eval.report.render.multi import multi_grids

        out.append(Section(info, main_grid(report, info), comparison_grid(report, info), ref,
                           multi_grids(report, info)))
    return out


def _diff_text(c: ComparisonRow) -> str:
    if c.diff is None:
        return "–"
    fmt = (lambda x: num(x)) if c.metric == "score" else (lambda x: pct(x))
    sign = "+" if c.diff > 0 else ""
    return f"{sign}{fmt(c.diff)} [{fmt(c.diff_ci_low)}, {fmt(c.diff_ci_high)}]"


def _p_is(p: float | None) -> str:
    text = pval(p)
    return text.replace("<", "< ") if text.startswith("<") else f"= {text}"


def comparison_grid(report: Report, info: TableInfo) -> Grid:
    header = ("Cell", "Metric", "Compared", "Difference [95% CI]", "Test", "p", "p (Holm)",
              "P(better)", "McNemar p")
    grid = Grid(f"{info.name}-comparisons", f"{info.name}: comparisons vs {info.baseline}",
                header, label_columns=3, text_columns=(4,))
    comps = report.comparisons_of(info.name)
    for c in comps:
        vs = f"{info.labels.get(c.policy, c.policy)} vs {info.labels.get(c.baseline, c.baseline)}"
        paired = pval(c.paired_p) + (f" (n={c.paired_n})" if c.paired_n else "")
        grid.rows.append(GridRow((
            GridCell(cell_name(info, c.task, c.condition, c.level)), GridCell(c.metric),
            GridCell(vs), GridCell(_diff_text(c)), GridCell(c.test), GridCell(pval(c.p_value)),
            GridCell(pval(c.p_adjusted), bold=c.p_adjusted is not None and c.p_adjusted < 0.05),
            GridCell(pct(c.prob_better) if c.prob_better is not None else "–"),
            GridCell(paired if c.paired_p is not None else "–"))))
    fam = info.holm_family
    grid.notes.append(
        f"Holm adjustment within this table over its {len(fam)} comparison(s) with a p-value"
        + (": " + "; ".join(fam) if fam else "") + ".")
    grid.notes.append("P(better): posterior probability that the policy beats the baseline "
                      "under independent Beta(1,1) priors. McNemar: exact test over pairs that "
                      "share an initial condition. Ring scores are never pooled with rates.")
    for p in (p for p in report.pooled if p.table == info.name):
        odds = f", pooled odds ratio {num(p.odds_ratio)}" if p.odds_ratio is not None else ""
        grid.notes.append(
            f"Pooled primary endpoint, {info.labels.get(p.policy, p.policy)} vs "
            f"{info.labels.get(p.baseline, p.baseline)} over {p.strata} binary cell(s): "
            f"p {_p_is(p.p_value)} ({p.test}){odds}.")
    return grid


def reference_grid(report: Report, info: TableInfo) -> Grid | None:
    rows = [c for c in report.cells_of(info.name) if c.reference is not None]
    if not rows:
        return None
    header = ("Cell", "Metric", "Policy", "This campaign", "Published", "p (consistency)", "Test")
    grid = Grid(f"{info.name}-reference", f"{info.name}: reproduction check against "
                f"{rows[0].reference.source}", header, label_columns=3, text_columns=(6,))
    for c in rows:
        r = c.reference
        if c.metric == "score":
            ours, theirs = f"{num(c.value)} (n={c.n})", f"{num(r.value)} (n={r.n})"
        else:
            ours = f"{pct(c.value)} ({c.k}/{c.n})"
            theirs = f"{pct(r.value)} ({r.k}/{r.n})"
        grid.rows.append(GridRow(tuple(GridCell(x) for x in (
            cell_name(info, c.task, c.condition, c.level), c.metric, c.label, ours, theirs,
            pval(r.p_value), r.test))))
    grid.notes.append("A small p says this campaign's rate differs from the published one "
                      "(two-sided exact test per cell, not adjusted).")
    return grid


def provenance_grid(report: Report) -> Grid:
    prov = report.provenance
    if "reference" in prov:  # published data, not campaigns
        grid = Grid("provenance", "Source", ("Field", "Value"), label_columns=2)
        for key in ("reference", "title", "citation", "url", "locator"):
            grid.rows.append(GridRow((GridCell(key), GridCell(str(prov.get(key) or "–")))))
        return grid
    grid = Grid("provenance", "Provenance", ("Campaign", "Protocol", "Version", "sha256",
                                             "Recorded with", "Trials", "Span", "Operators"),
                label_columns=8)
    for p in prov.get("protocols", []):
        t = p["trials"]
        grid.rows.append(GridRow(tuple(GridCell(str(x)) for x in (
            p["campaign_id"], p["name"], p["version"], p["sha256"][:12],
            f"evo0-eval {p['app_version']} ({p['backend']}, seed {p['seed']})",
            f"{t['done']} done, {t['invalid']} invalid, {t['pending']} pending",
            f"{p['first_trial_at'] or '–'} → {p['last_trial_at'] or '–'}",
            ", ".join(p["operators"]) or "–"))))
        for policy, uris in p.get("bindings", {}).items():
            grid.notes.append(f"Campaign {p['campaign_id']}: {policy} bound to {', '.join(uris)}")
    grid.notes.append(f"Report by evo0-eval {prov.get('app_version', '?')}.")
    return grid
