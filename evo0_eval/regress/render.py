"""Terminal table of a `regress` result."""

from __future__ import annotations

from typing import IO

from evo0_eval.report.render.layout import pct, pval
from evo0_eval.regress.check import RegressResult


def print_regress(result: RegressResult, out: IO[str]) -> None:
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    tty = getattr(out, "isatty", lambda: False)()
    console = Console(file=out, width=None if tty else 160)
    table = Table(title=Text(f"regress: campaign {result.candidate} vs baseline campaign "
                             f"{result.baseline} (alpha {result.alpha}, Holm)"),
                  title_justify="left")
    for h in ("Cell", "Metric", "Policy", "Baseline", "Candidate", "Test", "p", "p (Holm)",
              "Verdict"):
        table.add_column(h, justify="left" if h in ("Cell", "Metric", "Policy", "Test", "Verdict")
                         else "right")
    for r in result.rows:
        cell = " / ".join(x for x in (r.task, r.condition, r.level if r.level != r.condition
                                                           else None) if x)
        verdict = Text("DROPPED", style="bold red") if r.dropped else Text("ok")
        table.add_row(Text(cell), Text(r.metric), Text(r.label or r.policy),
                      f"{pct(r.k_base / r.n_base)} ({r.k_base}/{r.n_base})",
                      f"{pct(r.k_cand / r.n_cand)} ({r.k_cand}/{r.n_cand})", Text(r.test),
                      pval(r.p_value), pval(r.p_adjusted), verdict)
    console.print(table)
    for s in result.skipped:
        console.print(Text(f"not tested: {s}", style="dim"))
    dropped = result.dropped
    if dropped:
        console.print(Text(f"{len(dropped)} cell(s) dropped significantly.", style="bold red"))
    elif result.rows:
        console.print(Text(f"No significant drop in {len(result.rows)} tested cell(s)."))
    else:
        console.print(Text("No cells in common with scored trials: nothing was tested.",
                           style="yellow"))
