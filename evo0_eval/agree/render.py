"""`agree` as text: one line per task and pooled, one per matched cell, then what is unmatched.

Undefined metrics print as "undefined" (JSON: null plus the reason under `undefined`).
"""

from __future__ import annotations

from evo0_eval.agree.match import Agreement, TaskAgreement
from evo0_eval.protocol.cellkey import CellKey
from evo0_eval.textsafe import visible


def _num(value: float | None, digits: int = 3) -> str:
    return "undefined" if value is None else f"{value:.{digits}f}"


def _rank_line(name: str, t: TaskAgreement) -> str:
    r = t.ranks
    return (
        f"  {name:<24} policies {r.n_policies}  pearson {_num(r.pearson)}  "
        f"mmrv {_num(r.mmrv)}  spearman {_num(r.spearman)}  kendall {_num(r.kendall)}"
    )


def _where(cell: CellKey) -> str:
    parts = [cell.task] + ([cell.condition] if cell.condition else [])
    if cell.level and cell.level != cell.condition:
        parts.append(cell.level)
    return visible("/".join(parts))


def render_table(a: Agreement) -> str:
    lines = [
        f"sim {visible(a.sim_label)} vs real {visible(a.real_label)}",
        "",
        "rank agreement (success rate per policy; mmrv: lower is better)",
    ]
    lines += [_rank_line(visible(t.task or ""), t) for t in a.tasks]
    if a.pooled:
        lines.append(_rank_line("pooled", a.pooled))
    reasons = sorted(
        {why for t in [*a.tasks, *([a.pooled] if a.pooled else [])] for why in t.ranks.undefined}
    )
    lines += [f"  undefined: {why}" for why in reasons]
    if a.cells:
        lines += ["", "cells (sim - real, 95% Newcombe interval)"]
    for c in a.cells:
        lines.append(
            f"  {_where(CellKey.of(c)):<32} {visible(c.policy):<14} "
            f"sim {c.sim_k}/{c.sim_n} ({c.sim:.0%})  real {c.real_k}/{c.real_n} "
            f"({c.real:.0%})  diff {c.sim - c.real:+.2f} "
            f"[{c.diff_ci[0]:+.2f}, {c.diff_ci[1]:+.2f}]"
        )
    lines += _unmatched_lines(a)
    lines += [f"note: {visible(n)}" for n in a.notes]
    return "\n".join(lines)


def _unmatched_lines(a: Agreement) -> list[str]:
    """Cells on one side only; a task the other side lacks altogether is one line, not one
    per cell (a campaign of one table against a whole paper would otherwise list them all)."""
    if not a.unmatched:
        return []
    compared = {c.task for c in a.cells}
    whole: dict[tuple[str, str], int] = {}
    lines = ["", "unmatched (on one side only)"]
    for u in a.unmatched:
        if u.task not in compared:
            whole[(u.side, u.task)] = whole.get((u.side, u.task), 0) + 1
            continue
        lines.append(f"  {u.side:<5} {_where(CellKey.of(u)):<32} {visible(u.policy)}")
    lines += [
        f"  {side:<5} {visible(task):<32} the whole task ({n} cell-policy pairs)"
        for (side, task), n in whole.items()
    ]
    return lines
