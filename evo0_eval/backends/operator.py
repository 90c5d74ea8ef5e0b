"""The operator backend: shows each pending trial, takes the rollout verdict and the scores,
and commits each outcome durably before the next trial is shown.

Nothing is written until the last answer of a trial is in, so Ctrl-C, EOF or a killed
process at any prompt leaves the trial pending and `run` resumes exactly there. A commit
that meets a database locked past its busy timeout is tried again with the answers kept in
memory; if it never goes through, the answers are printed in the error, not dropped.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, TypeVar

from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session

from evo0_eval.backends.executor import ExecutorResult, run_executor
from evo0_eval.backends.terminal import Terminal, clip
from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import Cell, CellKey, Executor, Protocol
from evo0_eval.scoring import Outcome, ScoreError, ScoreSpec, describe_score, parse_tags
from evo0_eval.store import models as m
from evo0_eval.store import queries, repo, summary

if TYPE_CHECKING:
    from evo0_eval.campaign import Campaign, RunResult
    from evo0_eval.store.db import Store
    from evo0_eval.store.locks import Lease

T = TypeVar("T")
SAVE_TRIES = 5  # each one already waits out the DB's busy timeout
ENDED = "Input ended; every saved trial is stored. Run again to resume."
INTERRUPTED = "Interrupted; every saved trial is stored. Run again to resume."

ROLLOUT_PROMPT = "Enter = rollout finished | invalid REASON | undo | quit >"
START_PROMPT = "Enter = start rollout (runs the executor) | invalid REASON | undo | quit >"
AFTER_EXEC_PROMPT = "Enter = score it | invalid REASON >"


@dataclass
class Verdict:
    action: str  # "score", "invalid", "undo", "quit"
    reason: str = ""


def parse_after_exec(text: str) -> Verdict:
    verdict = parse_verdict(text)
    if verdict.action not in ("score", "invalid"):
        raise ScoreError("press Enter to score this trial, or type invalid REASON")
    return verdict


def parse_verdict(text: str) -> Verdict:
    t = text.strip()
    word, _, rest = t.partition(" ")
    if t == "":
        return Verdict("score")
    if word.lower() == "invalid":
        if not rest.strip():
            raise ScoreError("say why: invalid REASON (e.g. invalid gripper fault)")
        return Verdict("invalid", rest.strip())
    if t.lower() in ("undo", "quit"):
        return Verdict(t.lower())
    raise ScoreError(f"unknown answer {clip(t)!r}: press Enter, or type invalid REASON, "
                     "undo or quit")


class OperatorSession:
    """One operator at one terminal on one campaign. Holds the parsed protocol for its
    lifetime; every write goes through `lease` when one is given (see store/locks.py)."""

    def __init__(self, session: Session, campaign: m.Campaign, term: Terminal, operator: str,
                 executor: Executor | None = None, *, lease: Lease | None = None,
                 protocol: Protocol | None = None,
                 sleep: Callable[[float], None] = time.sleep):
        self.s = session
        self.campaign = campaign
        self.term = term
        self.operator = operator
        self.lease = lease
        self.protocol: Protocol = protocol or repo.campaign_protocol(campaign)
        self.executor = executor or self.protocol.executor
        self.sleep = sleep
        self.done = 0
        self.invalid = 0

    def run(self) -> str:
        """Loop until done or quit; returns 'finished', 'quit'. EOF/Ctrl-C propagate."""
        self._stopping(None)  # a decision a crash left unwritten is written before trial 1
        while True:
            trial = repo.next_pending(self.s, self.campaign.id)
            if trial is None:
                self._save("the campaign's finish", lambda: repo.mark_finished(
                    self.s, self.campaign, self.operator, lease=self.lease))
                self.term.say(f"Campaign {self.campaign.id} is complete.", style="bold green")
                return "finished"
            started = repo.utcnow()
            self.show(trial)
            self._save(f"trial {trial.id}'s start", lambda: repo.start_trial(  # for the router
                self.s, trial, self.operator, lease=self.lease))
            verdict = self.term.ask_until(START_PROMPT if self.executor else ROLLOUT_PROMPT,
                                          parse_verdict)
            executed = None
            if verdict.action == "score" and self.executor is not None:
                executed = self._execute(trial)
                verdict = self.term.ask_until(AFTER_EXEC_PROMPT, parse_after_exec)
            fault = queries.route_fault(self.s, self.campaign.id, trial.id)
            if verdict.action == "score" and fault:
                verdict = Verdict("invalid", f"the policy server failed during this trial: {fault}")
                self.term.say(verdict.reason)  # recorded by `evo0-eval route`
            if verdict.action == "quit":
                return "quit"
            if verdict.action == "undo":
                self._undo()
                continue
            if verdict.action == "invalid":
                repl = self._save(f"trial {trial.id} (invalid: {verdict.reason})",
                                  lambda: repo.invalidate(self.s, trial, verdict.reason,
                                                          self.operator, lease=self.lease))
                self.invalid += 1
                self.term.say(f"Trial marked invalid; a replacement (trial {repl.id}) runs at the end.")
                continue
            ended = repo.utcnow()
            outcome = self.ask_outcome(self.protocol.cell(CellKey.of(trial)))
            if executed is not None:
                outcome = replace(outcome, extra={**outcome.extra, **executed.as_extra()})
            cell = self.protocol.cell(CellKey.of(trial))
            self._save(f"trial {trial.id} ({_answers(cell, outcome)})",
                       lambda: repo.record_outcome(
                           self.s, trial, outcome, self.operator, started, ended,
                           artifact=executed.artifact if executed else None,
                           lease=self.lease, protocol=self.protocol))
            self.done += 1
            self.term.say("Saved.", style="green")
            self._stopping(((trial.task, trial.condition, trial.level), trial.pair))

    def _stopping(self, touched) -> None:
        """Evaluate the protocol's stopping rule after a stored outcome (evo0_eval.stopping):
        one line per completed pair; a stopped cell's remaining trials become skipped."""
        from evo0_eval import stopping

        for line in self._save("the stopping decision", lambda: stopping.settle(
                self.s, self.campaign.id, self.protocol, operator=self.operator,
                lease=self.lease, touched=touched)):
            self.term.say(line, style="bold cyan")

    def _save(self, what: str, write: Callable[[], T]) -> T:
        """Run one repo write; a DB locked past its busy timeout is retried (the answers are
        in `write`'s closure, so nothing typed is lost), with a one-line warning each time."""
        for attempt in range(1, SAVE_TRIES + 1):
            try:
                return write()
            except OperationalError as exc:
                self.s.rollback()
                if not _is_busy(exc):
                    raise UserError(f"could not save {what}: "
                                    f"{str(exc.orig or exc).splitlines()[0]}") from None
                if attempt == SAVE_TRIES:
                    raise UserError(f"could not save {what}: the database stayed locked by "
                                    f"another writer; run again to resume") from None
                self.term.warn(f"the database is locked by another writer; saving again "
                               f"(try {attempt + 1} of {SAVE_TRIES})")
                self.sleep(min(2.0 ** attempt, 10.0))
        raise AssertionError("unreachable")

    def _execute(self, trial: m.Trial) -> ExecutorResult:
        self.term.say("Running the executor...")
        result = run_executor(self.executor, trial)
        if result.error:
            self.term.error(result.error)
        else:
            # The output tail is stored, not shown: it may name the policy.
            self.term.say(f"Executor finished: exit code {result.exit_code} in {result.duration_s:.1f} s")
        return result

    def _undo(self) -> None:
        undone = self._save("the undo", lambda: repo.undo_last(
            self.s, self.campaign.id, self.operator, lease=self.lease))
        if undone is None:
            self.term.error("nothing to undo yet")
        else:
            self.term.say(f"Undone: trial {undone.id} ({undone.code}) is pending again.")

    def show(self, trial: m.Trial) -> None:
        cell = self.protocol.cell(CellKey.of(trial))
        overall, in_cell = self._progress(trial)
        self.term.rule(f"Trial {trial.id} · code {trial.code}")
        self.term.say(overall)
        self.term.say(in_cell)
        self.term.say(f"Task: {cell.task.title}", style="bold")
        if cell.condition is not None:
            level = "" if cell.level.id == cell.condition.id else f" / {cell.level.title}"
            self.term.say(f"Condition: {cell.condition.title}{level}")
        self.term.say(f"Instruction: {cell.task.instruction}")
        self.term.say(f"Setup: {setup_text(cell, trial.initial)}")
        if self.protocol.blinding:
            self.term.say(f"Policy code: {trial.code}", style="bold magenta")
        else:
            self.term.say(f"Policy: {trial.policy}", style="bold magenta")

    def _progress(self, trial: m.Trial) -> tuple[str, str]:
        tot, cell = summary.progress(self.s, self.campaign.id, CellKey.of(trial))
        valid = tot[m.DONE] + tot[m.PENDING]
        overall = f"Progress: {tot[m.DONE]}/{valid} scored, {tot[m.INVALID]} invalid"
        in_cell = f"This cell: {cell[m.DONE]}/{cell[m.DONE] + cell[m.PENDING]} scored"
        return overall, in_cell

    def ask_outcome(self, cell: Cell) -> Outcome:
        spec = cell.score
        fields = ask_score(self.term, spec)
        allowed = list(self.protocol.failure_tags)
        tags = self.term.ask_until(
            f"failure tags (comma separated; {', '.join(allowed) or 'none defined'}; empty = none) >",
            lambda t: parse_tags(allowed, t))
        notes = self.term.ask("notes (empty = none) >").strip()
        return Outcome(success=fields.success, score=fields.score, stages=fields.stages,
                       tags=tags, notes=notes)


def _is_busy(exc: OperationalError) -> bool:
    text = str(exc.orig or exc).lower()
    return "locked" in text or "busy" in text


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
        with store.session() as s:
            sess = OperatorSession(s, repo.get_campaign(s, campaign.id), term, self.operator,
                                   self.executor, lease=lease, protocol=campaign.protocol)
            try:
                status = sess.run()
            except EOFError:
                term.say(ENDED)
                status = "ended"
            except KeyboardInterrupt:
                term.say("")
                term.say(INTERRUPTED)
                status = "interrupted"
            s.rollback()
            remaining = repo.count_status(s, campaign.id, m.PENDING)
        return RunResult(campaign.id, status, sess.done, sess.invalid, remaining)


def ask_score(term: Terminal, spec: ScoreSpec) -> Outcome:
    """The kind's own prompts (a stage after a failed one is answered n for the operator)."""
    return spec.ask(term)


def setup_text(cell: Cell, initial: str) -> str:
    parts = [cell.task.setup]
    if cell.condition is not None:
        parts.append(cell.condition.setup if cell.level.id == cell.condition.id else cell.level.setup)
    text = " ".join(p for p in parts if p)
    return text.replace("{initial}", initial) if text else f"initial condition {initial}"
