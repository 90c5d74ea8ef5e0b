"""Sequential inference for cells a stopping rule stopped (see evo0_eval.stopping).

A fixed-n p-value computed on a cell that stopped because the data looked decisive is not
valid (optional stopping inflates its error rate), so for every stopped comparison the
report's primary p-value becomes the rule's own: the anytime rule's sequential p (the
null probability, exact for n_max, of an e-value as large as the one that stopped it; Ville's
min(1, 1/E) only where the rule decides at 1/alpha), or the group-sequential stage-wise p with its repeated
confidence interval. `p_adjusted` multiplies by the Bonferroni family the rule was run
under. The fixed-n p is kept only in a note, marked not primary. Skipped trials are listed
in the deviations section from the store's trial statuses.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any


def stopping_results(source: Any, ids: list[int]) -> tuple[dict[int, list], dict[int, list]]:
    """Per campaign: its standing decisions and its withdrawn ones. A source without
    `decisions` (an older or imported store view) has neither."""
    read = getattr(source, "decisions", None)
    if read is None or not ids:
        return {}, {}
    withdrawn: dict[int, list] = getattr(source, "withdrawals", lambda ids: {})(ids)
    return read(ids), withdrawn


def apply_sequential(report: Any, table: str, decisions: Any, withdrawals: Any) -> None:
    """Replace one table's stopped comparisons' inference in `report` and add one note per
    decision and per withdrawal. Called by `build_report` before the summary is written, so
    every sentence about a stopped cell comes from its sequential result."""
    for d in decisions:
        _apply(report, table, d)
    for w in withdrawals:
        report.notes.append(_withdrawn_note(table, w))


def _withdrawn_note(table: str, w: dict) -> str:
    """A decision taken and later withdrawn (the outcomes it rested on were undone or
    amended): said, since trials were skipped and reopened, but it gives no inference."""
    old = w.get("withdrawn") or {}
    return (
        f"{table} {w.get('unit')} ({w.get('policy')} vs {old.get('baseline')}): the "
        f"sequential decision {old.get('decision')!s} after {old.get('pairs')} pairs was "
        f"withdrawn{' at ' + w['at'][:19] + ' UTC' if w.get('at') else ''} when the outcomes "
        "it rested on were undone or amended; its skipped trials were reopened, and only "
        "the decisions above (if any) stand"
    )


def _apply(report, table: str, d: dict) -> None:
    cells = {tuple(c) for c in d.get("cells", [])}
    family = max(1, round(d.get("alpha_nominal", d["alpha"]) / d["alpha"])) if d["alpha"] else 1
    p = d.get("p_value")
    test = (
        f"sequential {d['rule']} (mixture e-value, exact for n_max)"
        if d["rule"] == "anytime"
        else f"sequential {d['rule']} (Lan-DeMets, stage-wise p)"
    )
    old: list[str] = []
    out = []
    for row in report.comparisons:
        hit = (
            row.table == table
            and (row.task, row.condition, row.level) in cells
            and row.policy == d["policy"]
            and row.baseline == d["baseline"]
            and d.get("unit") != "primary"
        )
        if hit:
            if row.p_value is not None:
                old.append(f"{row.metric} {row.p_value:.3g}")
            ci = d.get("ci") or (None, None)
            row = replace(
                row,
                p_value=p,
                p_adjusted=None if p is None else min(1.0, p * family),
                test=test,
                diff_ci_low=ci[0],
                diff_ci_high=ci[1],
            )
        out.append(row)
    report.comparisons[:] = out
    report.notes.append(_note(table, d, old, family))


def _note(table: str, d: dict, old: list[str], family: int) -> str:
    what = {
        "better": f"{d['policy']} better than {d['baseline']}",
        "worse": f"{d['policy']} worse than {d['baseline']}",
        "futile": "futile (could not be decided by n_max)",
        # a payload's decision is text (the dict's keys), its value shown as is otherwise
        "not_resolved": "not resolved at n_max",
    }.get(d.get("decision"), d.get("decision"))  # type: ignore[arg-type]  # decision is text
    p = d.get("p_value")
    bound = "unreachable" if d.get("boundary") is None else f"{d['boundary']:.3g}"
    ville = "" if d.get("ville_p") is None else f", Ville p {d['ville_p']:.3g}"
    stat = (
        f"e-value {d['statistic']:.3g} vs threshold {bound}{ville}"
        if d["rule"] == "anytime"
        else f"McNemar z {d['statistic']:.3g} vs boundary {bound}"
    )
    ci = d.get("ci")
    interval = f", repeated CI {ci[0]:+.3f} to {ci[1]:+.3f}" if ci else ""
    fixed = (
        (
            f"; the fixed-n p ({', '.join(old)}) is not valid after sequential stopping and is "
            "not the primary result"
        )
        if old
        else ""
    )
    return (
        f"{table} {d['unit']} ({d['policy']} vs {d['baseline']}): {d.get('method', '')}: "
        f"after {d['pairs']} of {d['n_max']} pairs, {what}; sequential p "
        f"{'-' if p is None else f'{p:.3g}'} at alpha {d['alpha']:.3g} per comparison "
        f"(Bonferroni over {family}){interval}; {stat}{fixed}"
    )
