"""The terminal face of a blind review (`evo0-eval review`): shows each trial of the rater's
order (its fresh code, cell, instruction, set-up and stored video, never the policy or the
first score) and asks the score kind's own prompts (`backends.operator.ask_score`, the ones
`run` asks). Every action is `service.review`'s; this module holds prompts only.

Nothing of a trial is written until its last answer is in, so Ctrl-C, EOF or `quit` at any
prompt loses only that trial's unsaved answers, and the next `review` resumes at it, in the
same order under the same codes."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

from evo0_eval.backends.cell_text import instruction_text, setup_text
from evo0_eval.backends.operator import ask_score
from evo0_eval.backends.terminal import Terminal
from evo0_eval.backends.verdicts import Verdict, command_of
from evo0_eval.scoring import ScoreError, describe_score
from evo0_eval.service.review import ReviewItem, ReviewService

T = TypeVar("T")
HELP = (
    "At every prompt: quit = stop here (nothing of this trial is saved; run again to resume "
    "in the same order) | help = this. Start a note with ' to write one beginning with a "
    "command word."
)
ENDED = "Input ended; every saved review is stored. Run `evo0-eval review` again to resume."
INTERRUPTED = "Interrupted; every saved review is stored. Run `evo0-eval review` again to resume."


class Quit(Exception):
    """`quit` typed at a review prompt."""


class ReviewSession:
    def __init__(self, service: ReviewService, term: Terminal):
        self.service, self.term = service, term
        self.saved = 0

    def run(self) -> str:
        """Review until the order is done ('finished') or the rater quits ('quit'); EOF and
        Ctrl-C propagate. The order is drawn (or extended) before anything is shown."""
        left = self.service.open()
        self.term.say(
            f"Blind review of campaign {self.service.campaign_id} ({self.service.name}) by "
            f"{self.service.rater}: {left} trial(s) to review. Codes are fresh; policies and "
            "the first scores are not shown.",
            style="bold cyan",
        )
        while True:
            item = self.service.next()
            if item is None:
                self.term.say(
                    f"Review complete: every trial of the order is reviewed by "
                    f"{self.service.rater}.",
                    style="bold green",
                )
                return "finished"
            try:
                self._review(item)
            except Quit:
                return "quit"

    def _review(self, item: ReviewItem) -> None:
        self.show(item)
        spec = item.cell.score
        outcome = ask_score(self.term, spec, ask=self.ask)
        notes = self.ask("notes (empty = none) >", str).strip()
        saved = self.service.record(item.code, outcome, notes)
        self.saved += 1
        self.term.say(
            f"Saved. {item.code}: {describe_score(spec, outcome)} "
            f"({saved.reviewed}/{saved.total} reviewed)",
            style="green",
        )

    def show(self, item: ReviewItem) -> None:
        cell = item.cell
        self.term.rule(f"Review {item.code} · {item.position}/{item.total}")
        self.term.say(f"Task: {cell.task.title}", style="bold")
        if cell.condition is not None:
            level = "" if cell.level.id == cell.condition.id else f" / {cell.level.title}"  # type: ignore[union-attr]  # a level exactly when a condition
            self.term.say(f"Condition: {cell.condition.title}{level}")
        self.term.say(f"Instruction: {instruction_text(cell)}")
        self.term.say(f"Setup: {setup_text(cell, item.initial)}")
        if item.video:
            self.term.say(f"Video: {item.video}")
        else:
            self.term.say("Video: none stored (judge from the set-up and your own record)")

    def ask(self, prompt: str, parse: Callable[[str], T]) -> T:
        """One answer; `help` prints the commands, `quit` stops; other run commands (undo,
        invalid) are not review commands and are refused."""

        def answer(text: str):
            if text.startswith("'"):
                return parse(text[1:])
            verdict = command_of(text)
            if verdict is None:
                return parse(text)
            if verdict.action in ("quit", "help"):
                return verdict
            raise ScoreError(f"{verdict.action} is not a review command; type quit or help")

        while True:
            got = self.term.ask_until(prompt, answer)
            if not isinstance(got, Verdict):
                return got
            if got.action == "quit":
                raise Quit
            self.term.say(HELP)
