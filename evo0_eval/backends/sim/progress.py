"""Progress for unattended runs: a rich bar on a terminal, one plain line per trial otherwise
(CI logs). Every policy is shown with its binding, and test doubles are labelled as such."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any


def binding_label(policy: str, uri: str, test_double: bool) -> str:
    from evo0_eval.textsafe import visible

    return f"{policy} ← {visible(uri)}" + (" (test double)" if test_double else "")


def throughput(per_worker: dict[str, int], wall_s: float) -> str:
    """Trials/min of each worker address over the run's wall time (a worker that joined late
    or died shows less: that is the point of showing it)."""
    minutes = max(wall_s, 1e-6) / 60
    return ", ".join(
        f"{addr} {n} trials {n / minutes:.1f}/min" for addr, n in sorted(per_worker.items())
    )


class Reporter:
    def __init__(self, console, total: int, summary):
        self.console, self.total, self.summary = console, total, summary
        self.count = 0
        self.progress: Any = None  # rich's Progress and its TaskID while a bar is shown
        self.task: Any = None

    def start(self) -> None:
        s = self.summary
        self.console.print(
            f"Sim campaign {s.campaign_id}: {self.total} pending trials",
            highlight=False,
            soft_wrap=True,
        )
        for pid, uri in s.bindings.items():
            self.console.print(
                "  " + binding_label(pid, uri, s.test_doubles.get(pid, False)),
                highlight=False,
                markup=False,
                soft_wrap=True,
            )

    def trial(self, result, specs: dict) -> None:
        self.count += 1
        spec = specs.get(result.trial_id)
        where = (
            f"{spec.task}/{spec.condition or '-'}/{spec.level or '-'} {spec.policy}" if spec else ""
        )
        from evo0_eval.textsafe import one_line

        what = one_line(f"invalid: {result.invalid}" if result.invalid else result.label)
        if self.progress is not None:  # a bar's description is Rich markup: escaped
            from rich.markup import escape

            self.progress.update(self.task, advance=1, description=escape(f"{where}: {what}"[:60]))
        else:
            self.console.print(
                f"[{self.count}/{self.total}] trial {result.trial_id} {where}: {what}",
                highlight=False,
                markup=False,
                soft_wrap=True,
            )

    def say(self, line: str) -> None:
        """A sequential-stopping line (evo0_eval.stopping), printed as it is."""
        self.console.print(line, highlight=False, markup=False, soft_wrap=True)

    def stopping(self) -> None:
        self.console.print(
            "Stopping after the current trial (Ctrl-C again aborts it; nothing partial is stored).",
            highlight=False,
            soft_wrap=True,
        )

    def finish(self, summary) -> None:
        line = (
            f"Sim campaign {summary.campaign_id}: {summary.done} scored, {summary.invalid} "
            f"invalid, {summary.remaining} pending, {summary.wall_s:.1f} s"
        )
        if summary.per_worker:
            line += "; per worker: " + throughput(summary.per_worker, summary.wall_s)
        if summary.interrupted:
            line += " (interrupted; run again to resume)"
        self.console.print(line, highlight=False, soft_wrap=True)
        from evo0_eval.textsafe import one_line

        for trial_id, reason in summary.invalid_reasons[:10]:
            self.console.print(
                f"  invalid trial {trial_id}: {one_line(reason)}",
                highlight=False,
                markup=False,
                soft_wrap=True,
            )


@contextmanager
def progress_reporter(console, total: int, summary):
    from rich.console import Console

    console = console or Console()
    rep = Reporter(console, total, summary)
    rep.start()
    if not console.is_terminal or total == 0:
        yield rep
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    ) as progress:
        rep.progress, rep.task = progress, progress.add_task("sim", total=total)
        yield rep
        rep.progress = None
