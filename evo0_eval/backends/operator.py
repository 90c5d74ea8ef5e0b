"""The terminal face of the operator service (`evo0_eval.service`): shows each trial to run,
takes the rollout verdict and the answers, and hands them to the service, which stores each
outcome durably before the next trial is shown. This module holds prompts only; every
action (start, record, invalid, undo, the stopping rule, finish) is the service's.

Nothing is written until the last answer of a trial is in, so Ctrl-C, EOF or a killed
process at any prompt leaves the trial pending and `run` resumes exactly there. A commit
that meets a database locked past its busy timeout is tried again by the service with the
answers kept; if it never goes through, the answers are printed in the error, not dropped.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, TypeVar

from evo0_eval.backends.cell_text import instruction_text, setup_text
from evo0_eval.backends.executor import ExecutorResult, run_executor
from evo0_eval.backends.terminal import Terminal, clip
from evo0_eval.backends.verdicts import (
    AFTER_EXEC_PROMPT,
    HELP,
    ROLLOUT_PROMPT,
    START_PROMPT,
    Command,
    Verdict,
    command_of,
    parse_after_exec,
    parse_verdict,
)
from evo0_eval.protocol.arms import Executor
from evo0_eval.protocol.schema import Cell
from evo0_eval.scoring import Outcome, ScoreSpec, describe_score, parse_tags
from evo0_eval.service import OperatorService, TrialView
from evo0_eval.service.outcomes import asks_tags, describe_outcome
from evo0_eval.service.safety import STOPPED

if TYPE_CHECKING:
    from evo0_eval.campaign import Campaign, RunResult
    from evo0_eval.store.leases.locks import Lease
    from evo0_eval.store.schema.db import Store

T = TypeVar("T")
ENDED = "Input ended; every saved trial is stored. Run again to resume."
INTERRUPTED = "Interrupted; every saved trial is stored. Run again to resume."


class OperatorSession:
    """One operator at one terminal on one campaign, through `service` (which holds the
    lease or station claim). Trial numbers shown are trial ids (what `amend` and `status
    --trials` use)."""

    def __init__(
        self,
        service: OperatorService,
        term: Terminal,
        executor: Executor | None = None,
    ):
        self.service = service
        self.term = term
        self.protocol = service.protocol
        self.station = service.station
        self.executor = executor or self.protocol.executor
        self._scored: set[int] = set()  # trials whose current outcome this session stored
        self.invalid = 0
        self._previous: dict[int, Outcome] = {}  # undone trial id -> its answers, offered again

    @classmethod
    def open(
        cls,
        store: Store,
        campaign_id: int,
        term: Terminal,
        operator: str,
        executor: Executor | None = None,
        *,
        lease: Lease | None = None,
        protocol=None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> OperatorSession:
        """A session over a new service for `campaign_id` (the terminal face)."""
        service = OperatorService(
            store,
            campaign_id,
            operator,
            lease=lease,
            face="terminal",
            protocol=protocol,
            warn=term.warn,
            sleep=sleep,
        )
        return cls(service, term, executor)

    @property
    def done(self) -> int:
        """Trials this session scored that still hold that score: one scored, undone and
        scored again counts once, one scored and undone not at all."""
        return len(self._scored)

    def run(self) -> str:
        """Loop until done or quit; returns 'finished', 'drained', 'quit'. EOF/Ctrl-C
        propagate."""
        self._say_lines(self.service.resume())
        self._say_last_saved()
        while True:
            trial = self._next_trial()
            if trial is None:
                return self._end()
            try:
                self._trial(trial)
            except Command as cmd:
                if self._command(trial, cmd.verdict) == "quit":
                    return "quit"

    def _next_trial(self) -> TrialView | None:
        """The trial to run now; a station announces with one line a cell it newly claims."""
        held = self.station.claim if self.station is not None else None
        trial = self.service.current()
        if self.station is not None and trial is not None and self.station.claim is not held:
            self.term.say(f"Station {self.station.station}: cell {self.station.cell}", style="bold")
        return trial

    def _end(self) -> str:
        """Nothing left to this session: the campaign is complete, or (a station) every
        cell it may run is scored or held by another station."""
        self.service.finish()
        if self.station is not None:
            left = self.service.pending()
            if left:
                self.term.say(
                    f"Station {self.station.station}: no free cell left for it; "
                    f"{left} trial(s) pending at other stations.",
                    style="bold",
                )
                return "drained"
        self.term.say(f"Campaign {self.service.campaign_id} is complete.", style="bold green")
        return "finished"

    def _say_lines(self, lines: list[str]) -> None:
        for line in lines:
            self.term.say(line, style="bold cyan")

    def _trial(self, trial: TrialView) -> None:
        """Show, run and score one trial; a command at any prompt raises Command."""
        self.show(trial)
        self._await_resume()
        self.service.start(trial.id)  # this face's start: the rollout's duration, the router
        self.ask(START_PROMPT if self.executor else ROLLOUT_PROMPT, parse_verdict)
        executed = None
        if self.executor is not None:
            executed = self._execute(trial)
            self.ask(AFTER_EXEC_PROMPT, parse_after_exec)
        fault = self.service.fault(trial.id)
        if fault:  # recorded by `evo0-eval route`: asked before any score is typed
            verdict = Verdict("invalid", f"the policy server failed during this trial: {fault}")
            self.term.say(verdict.reason)
            raise Command(verdict)
        stop = self.service.stop_reason(trial.id)
        if stop:  # the robot was stopped mid-rollout (a safety limit, a Stop robot button)
            verdict = Verdict("invalid", STOPPED.format(stop))
            self.term.say(verdict.reason, style="bold red")
            raise Command(verdict)
        cell = self.service.cell(trial)
        outcome = self.ask_outcome(cell, self._previous.get(trial.id))
        if executed is not None:
            outcome = replace(outcome, extra={**outcome.extra, **executed.as_extra()})
        saved = self.service.record(
            trial.id,
            outcome,
            artifact=executed.artifact if executed else None,
            answers=_answers(cell, outcome),
        )
        self._previous.pop(trial.id, None)
        self._scored.add(trial.id)
        shown = describe_outcome(cell, saved.stored.outcome)
        self.term.say(f"Saved. Trial {trial.id}: {shown}", style="green")
        self._say_lines(saved.lines)

    def _await_resume(self) -> None:
        """While the robot is stopped no trial starts: the operator types `resume` once it
        is safe (any command works here too: quit, invalid REASON)."""
        held = self.service.stopped()
        while held is not None:
            self.term.say(f"The robot is stopped: {held.reason} ({held.source}).", style="bold red")
            answer = self.ask("type resume once the robot is safe to go on >", str)
            if answer.strip().lower() == "resume":
                self.service.resume_robot()
                self.term.say("Resumed; the router forwards actions again.")
            held = self.service.stopped()

    def ask(self, prompt: str, parse: Callable[[str], T]) -> T:
        """One answer; `help` prints the commands and asks again, any other command
        (invalid REASON, undo, quit) raises Command, at every prompt."""

        def answer(text: str):
            if text.startswith("'"):
                return parse(text[1:])
            verdict = command_of(text)
            return verdict if verdict is not None else parse(text)

        while True:
            got = self.term.ask_until(prompt, answer)
            if not isinstance(got, Verdict) or got.action == "score":
                return got
            if got.action != "help":
                raise Command(got)
            self.term.say(HELP)

    def _command(self, trial: TrialView, verdict: Verdict) -> str | None:
        if verdict.action == "quit":
            return "quit"
        if verdict.action == "undo":
            self._undo()
        elif verdict.action == "invalid":
            done = self.service.invalid(trial.id, verdict.reason)
            self.invalid += 1
            self.term.say(
                f"Trial {trial.id} marked invalid; a replacement (trial {done.replacement}) "
                "runs at the end of this cell."
            )
            self._say_lines(done.lines)
        return None

    def _say_last_saved(self) -> None:
        last = self.service.last_saved()
        if last is not None:
            cell = self.service.cell(last.trial)
            self.term.say(
                f"last saved: trial {last.trial.id}, {describe_outcome(cell, last.outcome)}"
            )

    def _execute(self, trial: TrialView) -> ExecutorResult:
        self.term.say("Running the executor...")
        # the launcher runs the trial's policy even while blinded; its output is not shown
        armed = replace(trial, policy=self.service.arm(trial.id))
        result = run_executor(self.executor, armed)  # type: ignore[arg-type]  # only with one
        if result.error:
            self.term.error(result.error)
        else:
            # The output tail is stored, not shown: it may name the policy.
            self.term.say(
                f"Executor finished: exit code {result.exit_code} in {result.duration_s:.1f} s"
            )
        return result

    def _undo(self) -> None:
        """Reopen the last saved trial; its answers are offered again (Enter keeps each)."""
        from evo0_eval.service import Conflict

        try:
            undone = self.service.undo()
        except Conflict as exc:
            if str(exc) != "nothing to undo yet":
                raise
            self.term.error("nothing to undo yet")
            return
        trial = undone.trial
        self._scored.discard(trial.id)
        what = ""
        if undone.previous is not None:
            self._previous[trial.id] = undone.previous.outcome
            cell = self.service.cell(trial)
            shown = describe_outcome(cell, undone.previous.outcome)
            what = f" (was: {shown}; Enter keeps each answer)"
        self.term.say(f"Undone: trial {trial.id} ({trial.code}) is pending again{what}.")
        self._say_lines(undone.lines)

    def show(self, trial: TrialView) -> None:
        cell = self.service.cell(trial)
        p = self.service.progress(trial)
        self.term.rule(f"Trial {trial.id} · code {trial.code}")
        self.term.say(f"Progress: {p.done}/{p.valid} scored, {p.invalid} invalid")
        self.term.say(f"This cell: {p.cell_done}/{p.cell_valid} scored")
        self.term.say(f"Task: {cell.task.title}", style="bold")
        if cell.condition is not None:
            # a cell has a level exactly when it has a condition
            level = "" if cell.level.id == cell.condition.id else f" / {cell.level.title}"  # type: ignore[union-attr]
            self.term.say(f"Condition: {cell.condition.title}{level}")
        self.term.say(f"Instruction: {instruction_text(cell)}")
        self.term.say(f"Setup: {setup_text(cell, trial.initial)}")
        if self.protocol.blinding or trial.policy is None:
            self.term.say(f"Policy code: {trial.code}", style="bold magenta")
        else:
            self.term.say(f"Policy: {trial.policy}", style="bold magenta")

    def ask_outcome(self, cell: Cell, previous: Outcome | None = None) -> Outcome:
        """Score, then failure tags (only after a trial that was not a full success, unless
        the protocol says `ask_tags: always`), then notes; `previous` answers are defaults."""
        fields = ask_score(self.term, cell.score, previous, ask=self.ask)
        tags: tuple[str, ...] = ()
        if asks_tags(self.protocol, cell.score, fields):
            tags = self._ask_tags(previous)
        keep = (
            f" (Enter keeps {clip(previous.notes, 40)!r}; - = none)"
            if previous and previous.notes
            else ""
        )
        notes = self.ask(f"notes{keep or ' (empty = none)'} >", str).strip()
        if keep:
            notes = previous.notes if notes == "" else ("" if notes == "-" else notes)  # type: ignore[union-attr]  # keep: previous
        return Outcome(
            success=fields.success, score=fields.score, stages=fields.stages, tags=tags, notes=notes
        )

    def _ask_tags(self, previous: Outcome | None) -> tuple[str, ...]:
        allowed = list(self.protocol.failure_tags)
        if previous is not None and previous.tags:
            prompt = (
                f"failure tags ({', '.join(allowed)}; Enter keeps "
                f"{','.join(previous.tags)}; none = no tags) >"
            )
            return self.ask(
                prompt,
                lambda t: (
                    previous.tags
                    if t.strip() == ""
                    else (() if t.strip().lower() == "none" else parse_tags(allowed, t))
                ),
            )
        return self.ask(
            f"failure tags (comma separated; {', '.join(allowed) or 'none defined'}; empty = none) >",
            lambda t: parse_tags(allowed, t),
        )


def _answers(cell: Cell, outcome: Outcome) -> str:
    """What was typed for a trial, short, for an error that must not lose it."""
    tags = ",".join(outcome.tags) or "no tags"
    notes = f", notes {clip(outcome.notes)!r}" if outcome.notes else ""
    return f"answers: {describe_score(cell.score, outcome)}, {tags}{notes}"


@dataclass
class OperatorBackend:
    """The operator session as a campaign Backend: prompts on `term` (the process's
    terminal when None), runs `executor` per trial when given."""

    operator: str
    term: Terminal | None = None
    executor: Executor | None = None
    name: str = field(default="operator", init=False)

    def run(self, store: Store, campaign: Campaign, lease: Lease) -> RunResult:
        from evo0_eval.campaign import RunResult

        term = self.term or Terminal()
        sess = OperatorSession.open(
            store,
            campaign.id,
            term,
            self.operator,
            self.executor,
            lease=lease,
            protocol=campaign.protocol,
        )
        closing = None
        try:
            status = sess.run()
        except EOFError:
            status, closing = "ended", ENDED
        except KeyboardInterrupt:
            term.say("")
            status, closing = "interrupted", INTERRUPTED
        remaining = sess.service.pending()
        if status not in ("finished", "drained"):
            term.say(stop_summary(sess, remaining, campaign.row.protocol_path, store.label))
        if closing:
            term.say(closing)
        return RunResult(campaign.id, status, sess.done, sess.invalid, remaining)


def stop_summary(sess: OperatorSession, remaining: int, protocol_path: str, db_label: str) -> str:
    """The one line printed when a session stops early: what it did and how to resume."""
    import shlex

    db = "" if db_label == "trials.db" else f" --db {shlex.quote(db_label)}"
    if sess.station is not None:
        db += f" --station {shlex.quote(sess.station.station)}"  # type: ignore[arg-type]  # (named)
    return (
        f"Stopped: {sess.done} scored and {sess.invalid} invalid this session, "
        f"{remaining} pending. Resume: evo0-eval run {shlex.quote(protocol_path)}{db}"
    )


def ask_score(
    term: Terminal,
    spec: ScoreSpec,
    previous: Outcome | None = None,
    ask: Callable[[str, Callable[[str], T]], T] | None = None,
) -> Outcome:
    """The kind's own prompts (spec.ask); with `previous` (an undone trial's answers) Enter
    keeps each. `ask` is the session's prompt (commands work there); plain `term.ask_until`
    else."""
    return spec.ask(_Prompter(term, ask or term.ask_until), previous)


class _Prompter:
    """The Asker a score kind talks to: the terminal's `say`, the session's prompt."""

    def __init__(self, term: Terminal, ask):
        self.say, self.ask_until = term.say, ask
