"""Terminal table of a `regress` result; user text (cells, labels) through the report's
literal `text` (no Rich markup, control characters visible)."""

from __future__ import annotations

from typing import IO

from evo0_eval.regress.check import RegressResult
from evo0_eval.report.render.layout import num, pct, pval
from evo0_eval.report.render.terminal import text


def _arm(k: int | None, n: int, mean: float | None) -> str:
    if k is None:
        return f"mean {num(mean)} (n={n})"
    return f"{pct(k / n)} ({k}/{n})"


def print_regress(result: RegressResult, out: IO[str], strict: bool = False) -> None:
    from rich.console import Console
    from rich.table import Table

    tty = getattr(out, "isatty", lambda: False)()
    console = Console(file=out, width=None if tty else 160)
    table = Table(
        title=text(
            f"regress: campaign {result.candidate} vs baseline campaign "
            f"{result.baseline} (alpha {result.alpha}, Holm)"
        ),
        title_justify="left",
    )
    for h in (
        "Cell",
        "Metric",
        "Policy",
        "Baseline",
        "Candidate",
        "Test",
        "p",
        "p (Holm)",
        "Verdict",
    ):
        table.add_column(
            h, justify="left" if h in ("Cell", "Metric", "Policy", "Test", "Verdict") else "right"
        )
    for r in result.rows:
        cell = " / ".join(
            x for x in (r.task, r.condition, r.level if r.level != r.condition else None) if x
        )
        verdict = text("DROPPED", style="bold red") if r.dropped else text("ok")
        table.add_row(
            text(cell),
            text(r.metric),
            text(r.label or r.policy),
            _arm(r.k_base, r.n_base, r.mean_base),
            _arm(r.k_cand, r.n_cand, r.mean_cand),
            text(r.test),
            pval(r.p_value),
            pval(r.p_adjusted),
            verdict,
        )
    console.print(table)
    for s in result.skipped:
        console.print(text(f"not compared: {s}", style="dim"))
    for s in result.untested:
        console.print(text(f"UNTESTED: {s}", style="bold yellow" if strict else "yellow"))
    dropped = result.dropped
    if dropped:
        console.print(
            text(
                f"{len(dropped)} of {len(result.rows)} tested cell(s) dropped significantly.",
                style="bold red",
            )
        )
    elif result.rows:
        console.print(text(f"No significant drop in {len(result.rows)} tested cell(s)."))
    else:
        console.print(
            text(
                "Nothing could be tested: no cell has enough scored trials in both campaigns.",
                style="yellow",
            )
        )
    if result.untested:
        console.print(
            text(
                f"{len(result.untested)} planned cell(s) untested (not counted as "
                "ok)" + ("; --strict: failing." if strict else "; --strict fails on them."),
                style="yellow",
            )
        )
