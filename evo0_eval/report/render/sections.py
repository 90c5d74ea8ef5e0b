"""Grids for the statistics beside each table: comparisons vs the baseline (with the Holm
family they were adjusted in), the pooled primary endpoint, the published reference and the
provenance. Every renderer draws the same grids."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import cast

from evo0_eval.report.deviations import NONE_TEXT
from evo0_eval.report.model import Report
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.model_rows import ComparisonRow, ReferenceCheck
from evo0_eval.report.render.durations import duration_grids
from evo0_eval.report.render.layout import (
    Grid,
    GridCell,
    GridRow,
    cell_name,
    main_grid,
    num,
    pct,
    pval,
)


@dataclass
class Section:
    """One table of the report and the grids that go with it."""

    info: TableInfo
    main: Grid
    comparisons: Grid
    reference: Grid | None = None
    extra: list[Grid] = field(default_factory=list)
    deviations: Grid | None = None
    tags: Grid | None = None


def sections(report: Report) -> list[Section]:
    out = []
    for info in report.tables:
        ref = reference_grid(report, info)
        from evo0_eval.report.render.agreement import agreement_grids
        from evo0_eval.report.render.degradation import degradation_grids
        from evo0_eval.report.render.multi import multi_grids

        out.append(
            Section(
                info,
                main_grid(report, info),
                comparison_grid(report, info),
                ref,
                multi_grids(report, info)
                + degradation_grids(report, info)
                + agreement_grids(report, info),
                deviations=deviations_grid(report, info),
                tags=tags_grid(report, info),
            )
        )
        out[-1].extra[:0] = duration_grids(report, info)  # beside success (render.durations)
    return out


VERDICT_MARK = {
    "better": "BETTER",
    "worse": "WORSE",
    "not_resolved": "not resolved",
    "insufficient": "insufficient",
}


def summary_lines(report: Report) -> list[str]:
    """The report's conclusions, primary first, as `report.wording` worded them."""

    def role(scope: str) -> str:
        head = scope.split(":")[0]
        return "PRIMARY" if head == "primary" else head

    return [
        f"[{s.table}] {role(s.scope)}: {s.text}" if s.table != "*" else f"{role(s.scope)}: {s.text}"
        for s in report.summary
    ]


def deviations_grid(report: Report, info: TableInfo) -> Grid | None:
    """Deviations from the plan; None for reference data (no campaign behind it). An empty
    list is one row saying "None", so a clean campaign is visibly clean."""
    if info.campaign_id is None:
        return None
    grid = Grid(
        f"{info.name}-deviations",
        f"{info.name}: deviations from the plan",
        ("Kind", "What"),
        label_columns=2,
        text_columns=(0, 1),
    )
    rows = [d for d in report.deviations if d.table == info.name]
    for d in rows:
        grid.rows.append(GridRow((GridCell(d.kind.replace("_", " ")), GridCell(d.text))))
    if not rows:
        grid.rows.append(GridRow((GridCell("None"), GridCell(NONE_TEXT))))
    return grid


def tags_grid(report: Report, info: TableInfo) -> Grid | None:
    """The failure-tag breakdown of a table: per policy, each tag's count over the failed
    trials (and its share of them); None when no failed trial of the table is tagged."""
    rows = [r for r in report.tags if r.table == info.name]
    if not rows:
        return None
    grid = Grid(
        f"{info.name}-tags",
        f"{info.name}: failure tags",
        ("Policy", "Tag", "Failed trials with tag", "Share of failures", "Scored"),
        label_columns=2,
    )
    for r in rows:
        grid.rows.append(
            GridRow(
                (
                    GridCell(r.label),
                    GridCell(r.tag),
                    GridCell(f"{r.count}/{r.failed}"),
                    GridCell(pct(r.share)),
                    GridCell(str(r.n)),
                )
            )
        )
    grid.notes.append("A trial may carry several tags, so shares may sum above 100%.")
    return grid


def _diff_text(c: ComparisonRow) -> str:
    if c.diff is None:
        return "–"
    fmt = (lambda x: num(x)) if c.metric == "score" else (lambda x: pct(x))
    sign = "+" if c.diff > 0 else ""
    return f"{sign}{fmt(c.diff)} [{fmt(c.diff_ci_low)}, {fmt(c.diff_ci_high)}]"


def _signed(x: float | None) -> str:
    return "–" if x is None else f"{'+' if x > 0 else ''}{pct(x)}"


def _p_is(p: float | None) -> str:
    text = pval(p)
    return text.replace("<", "< ") if text.startswith("<") else f"= {text}"


def comparison_grid(report: Report, info: TableInfo) -> Grid:
    header = (
        "Cell",
        "Metric",
        "Compared",
        "Role",
        "Difference [95% CI]",
        "Test",
        "p",
        "p (Holm)",
        "P(better), unadj.",
        "McNemar p",
    )
    grid = Grid(
        f"{info.name}-comparisons",
        f"{info.name}: comparisons vs {info.baseline}",
        header,
        label_columns=4,
        text_columns=(5,),
    )
    alpha = float(info.analysis.get("alpha", 0.05))
    comps = report.comparisons_of(info.name)
    for c in comps:
        vs = f"{info.labels.get(c.policy, c.policy)} vs {info.labels.get(c.baseline, c.baseline)}"
        paired = (
            pval(c.paired_p)
            + (f" (n={c.paired_n})" if c.paired_n else "")
            + (
                f" [{_signed(c.paired_ci_low)}, {_signed(c.paired_ci_high)}]"
                if c.paired_ci_low is not None
                else ""
            )
        )
        grid.rows.append(
            GridRow(
                (
                    GridCell(cell_name(info, c.task, c.condition, c.level)),
                    GridCell(c.metric),
                    GridCell(vs),
                    GridCell(c.role),
                    GridCell(_diff_text(c)),
                    GridCell(c.test),
                    GridCell(pval(c.p_value)),
                    GridCell(
                        pval(c.p_adjusted), bold=c.p_adjusted is not None and c.p_adjusted < alpha
                    ),
                    GridCell(pct(c.prob_better) if c.prob_better is not None else "–"),
                    GridCell(paired if c.paired_p is not None else "–"),
                )
            )
        )
    fam = info.holm_family
    members = [f"{c} (p {pval(p)}, {src})" for c, p, src in info.family_members]
    grid.notes.append(
        (info.family_why or f"Holm adjustment over {len(fam)} comparison(s).")
        + (" Family: " + "; ".join(members or fam) + "." if fam else "")
    )
    grid.notes.append(
        "Role: primary = the pre-registered endpoint (analysis.primary); every "
        "other p-value is secondary. P(better): posterior probability that the "
        "policy beats the reference under independent Beta(1,1) priors, "
        "unadjusted, shown only from 5 trials per arm. McNemar: exact test over "
        "pairs that share a recorded initial condition. Ring scores are never "
        "pooled with rates."
    )
    for o in (o for o in report.omnibus if o["table"] == info.name):
        grid.notes.append(
            f"Secondary omnibus, {cell_name(info, o['task'], o['condition'], o['level'])}: "
            f"Cochran's Q over {o['blocks']} block(s) of {len(o['policies'])} policies: "
            f"p {_p_is(o['p_value'])} ({o['test']}); pairwise exact McNemar p-values are "
            "Holm-adjusted in the JSON (paired_p_adjusted)."
        )
    for p in (p for p in report.pooled if p.table == info.name):
        odds = f", pooled odds ratio {num(p.odds_ratio)}" if p.odds_ratio is not None else ""
        mark = "PRIMARY" if p.role == "primary" else "Secondary"
        adj = (
            f", Holm over compared policies p {_p_is(p.p_adjusted)}"
            if p.p_adjusted is not None and p.p_adjusted != p.p_value
            else ""
        )
        interval = (
            f", {'repeated CI' if p.p_source == 'sequential' else 'paired difference'} "
            f"{_signed(p.diff)} [{_signed(p.diff_ci_low)}, {_signed(p.diff_ci_high)}]"
            if p.diff_ci_low is not None and p.diff_ci_high is not None
            else ""
        )
        over = f" ({p.pairs} pairs)" if p.pairs is not None else ""
        grid.notes.append(
            f"{mark}: pooled endpoint, {info.labels.get(p.policy, p.policy)} vs "
            f"{info.labels.get(p.baseline, p.baseline)} over {p.strata} binary cell(s){over}: "
            f"p {_p_is(p.p_value)} ({p.test}){odds}{interval}{adj}."
            + (f" Warning: {p.warning}." if p.warning else "")
        )
    if info.exploratory_baseline:
        grid.notes.append(
            f"Exploratory (--baseline {info.exploratory_baseline}): rows with role "
            f"exploratory compare against {info.exploratory_baseline}, unadjusted and outside "
            f"the pre-registered analysis; the PRIMARY comparison is vs {info.baseline}."
        )
    return grid


def reference_grid(report: Report, info: TableInfo) -> Grid | None:
    # every row has a reference (the filter): the ignores and the cast below say so
    rows = [c for c in report.cells_of(info.name) if c.reference is not None]
    if not rows:
        return None
    header = (
        "Cell",
        "Metric",
        "Policy",
        "This campaign",
        "Published",
        "Difference [95% CI]",
        "TOST p (Holm)",
        "Verdict",
        "p (consistency)",
        "Test",
    )
    grid = Grid(
        f"{info.name}-reference",
        f"{info.name}: reproduction check against {rows[0].reference.source}",  # type: ignore[union-attr]  # (filtered)
        header,
        label_columns=3,
        text_columns=(7, 9),
    )
    for c in rows:
        r = cast(ReferenceCheck, c.reference)
        assumed = ", assumed n" if r.assumed_n else ""
        if c.metric == "score":
            ours, theirs = f"{num(c.value)} (n={c.n})", f"{num(r.value)} (n={r.n}{assumed})"
            diff = f"{num(r.diff)}" if r.diff is not None else "–"
        else:
            ours = f"{pct(c.value)} ({c.k}/{c.n})"
            theirs = f"{pct(r.value)} ({r.k}/{r.n}{assumed})"
            diff = (
                "–"
                if r.diff is None
                else f"{'+' if r.diff > 0 else ''}{pct(r.diff)} "
                f"[{pct(r.diff_ci_low)}, {pct(r.diff_ci_high)}]"
            )
        grid.rows.append(
            GridRow(
                tuple(
                    GridCell(x)
                    for x in (
                        cell_name(info, c.task, c.condition, c.level),
                        c.metric,
                        c.label,
                        ours,
                        theirs,
                        diff,
                        pval(r.tost_p_adjusted),
                        r.verdict or "no test",
                        pval(r.p_value),
                        r.test,
                    )
                )
            )
        )
    margin = next((c.reference.margin for c in rows if c.reference.margin), None)  # type: ignore[union-attr]  # (filtered)
    grid.notes.append(
        "Difference: this campaign minus the published rate, Newcombe 95% interval. "
        + (
            f"Equivalent: TOST (two one-sided exact unconditional score tests) shows the "
            f"difference within ±{margin * 100:.0f} points (the protocol's "
            "analysis.equivalence_margin), Holm-adjusted across this table's checked cells. "
            if margin
            else ""
        )
        + "A non-significant consistency p (two-sided exact test, unadjusted) is not evidence "
        "of reproduction: 'not shown equivalent' means the data cannot tell."
    )
    if any(c.reference.assumed_n for c in rows):  # type: ignore[union-attr]  # (filtered)
        grid.notes.append(
            "assumed n: the source does not publish these trial counts; the "
            "reference file assumes them, so the published side's intervals "
            "and tests rest on that assumption."
        )
    return grid


def provenance_grid(report: Report) -> Grid:
    prov = report.provenance
    if "reference" in prov:  # published data, not campaigns
        grid = Grid("provenance", "Source", ("Field", "Value"), label_columns=2)
        for key in ("reference", "title", "citation", "url", "locator"):
            grid.rows.append(GridRow((GridCell(key), GridCell(str(prov.get(key) or "–")))))
        return grid
    grid = Grid(
        "provenance",
        "Provenance",
        (
            "Campaign",
            "Protocol",
            "Version",
            "sha256",
            "Recorded with",
            "Trials",
            "Span",
            "Operators",
        ),
        label_columns=8,
    )
    for p in prov.get("protocols", []):
        t = p["trials"]
        grid.rows.append(
            GridRow(
                tuple(
                    GridCell(str(x))
                    for x in (
                        p["campaign_id"],
                        p["name"],
                        p["version"],
                        p["sha256"][:12],
                        f"evo0-eval {p['app_version']} ({p['backend']}, seed {p['seed']})",
                        f"{t['done']} done, {t['invalid']} invalid, {t['pending']} pending",
                        f"{p['first_trial_at'] or '–'} → {p['last_trial_at'] or '–'}",
                        ", ".join(p["operators"]) or "–",
                    )
                )
            )
        )
        for policy, uris in p.get("bindings", {}).items():
            grid.notes.append(f"Campaign {p['campaign_id']}: {policy} bound to {', '.join(uris)}")
    grid.notes.append(f"Report by evo0-eval {prov.get('app_version', '?')}.")
    return grid
