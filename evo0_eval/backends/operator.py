"""The operator backend: shows each pending trial, takes the rollout verdict and the scores,
and commits each outcome durably before the next trial is shown.

Nothing is written until the last answer of a trial is in, so Ctrl-C, EOF or a killed
process at any prompt leaves the trial pending and `run` resumes exactly there.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from evo0_eval.backends.executor import ExecutorResult, run_executor
from evo0_eval.backends.terminal import Terminal
from evo0_eval.protocol.schema import BinaryScore, Cell, Executor, Protocol, RingsScore
from evo0_eval.scoring import (
    Outcome, ScoreError, ScoreSpec, outcome_from_stages, parse_ring, parse_tags, parse_yes_no,
)
from evo0_eval.store import models as m
from evo0_eval.store import repo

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
    raise ScoreError(f"unknown answer {t!r}: press Enter, or type invalid REASON, undo or quit")


class OperatorSession:
    def __init__(self, session: Session, campaign: m.Campaign, term: Terminal, operator: str,
                 executor: Executor | None = None):
        self.s = session
        self.campaign = campaign
        self.term = term
        self.operator = operator
        self.protocol: Protocol = repo.campaign_protocol(campaign)
        self.cells = {c.key: c for c in self.protocol.cells()}
        self.executor = executor or self.protocol.executor

    def run(self) -> str:
        """Loop until done or quit; returns 'finished', 'quit'. EOF/Ctrl-C propagate."""
        while True:
            trial = repo.next_pending(self.s, self.campaign.id)
            if trial is None:
                repo.mark_finished(self.s, self.campaign, self.operator)
                self.term.say(f"Campaign {self.campaign.id} is complete.", style="bold green")
                return "finished"
            started = repo.utcnow()
            self.show(trial)
            verdict = self.term.ask_until(START_PROMPT if self.executor else ROLLOUT_PROMPT,
                                          parse_verdict)
            executed = None
            if verdict.action == "score" and self.executor is not None:
                executed = self._execute(trial)
                verdict = self.term.ask_until(AFTER_EXEC_PROMPT, parse_after_exec)
            if verdict.action == "quit":
                return "quit"
            if verdict.action == "undo":
                self._undo()
                continue
            if verdict.action == "invalid":
                repl = repo.invalidate(self.s, trial, verdict.reason, self.operator)
                self.term.say(f"Trial marked invalid; a replacement (trial {repl.id}) runs at the end.")
                continue
            ended = repo.utcnow()
            outcome = self.ask_outcome(self.cells[(trial.task, trial.condition, trial.level)])
            if executed is not None:
                outcome = replace(outcome, extra={**outcome.extra, **executed.as_extra()})
            repo.record_outcome(self.s, trial, outcome, self.operator, started, ended,
                                artifact=executed.artifact if executed else None)
            self.term.say("Saved.", style="green")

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
        undone = repo.undo_last(self.s, self.campaign.id, self.operator)
        if undone is None:
            self.term.error("nothing to undo yet")
        else:
            self.term.say(f"Undone: trial {undone.id} ({undone.code}) is pending again.")

    def show(self, trial: m.Trial) -> None:
        cell = self.cells[(trial.task, trial.condition, trial.level)]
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
        rows = self.s.execute(
            select(m.Trial.task, m.Trial.condition, m.Trial.level, m.Trial.status, func.count())
            .where(m.Trial.campaign_id == self.campaign.id)
            .group_by(m.Trial.task, m.Trial.condition, m.Trial.level, m.Trial.status)).all()
        tot = {m.DONE: 0, m.PENDING: 0, m.INVALID: 0}
        cell = dict(tot)
        for task, cond, level, status, n in rows:
            tot[status] += n
            if (task, cond, level) == (trial.task, trial.condition, trial.level):
                cell[status] += n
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


def ask_score(term: Terminal, spec: ScoreSpec) -> Outcome:
    if isinstance(spec, BinaryScore):
        return Outcome(success=term.ask_until("success? [y/n] >", parse_yes_no))
    if isinstance(spec, RingsScore):
        for ring in range(spec.max, -1, -1):
            if ring in spec.labels:
                term.say(f"  {ring} = {spec.labels[ring]}")
        return Outcome(score=term.ask_until(f"ring score [0-{spec.max}] >",
                                            lambda t: parse_ring(spec, t)))
    passed: list[bool] = []
    for stage in spec.stages:
        if passed and not passed[-1]:
            passed.append(False)  # a later stage cannot succeed after a failed one
            term.say(f"{stage}: n (an earlier stage failed)")
            continue
        passed.append(term.ask_until(f"{stage}? [y/n] >", parse_yes_no))
    return outcome_from_stages(spec, passed)


def setup_text(cell: Cell, initial: str) -> str:
    parts = [cell.task.setup]
    if cell.condition is not None:
        parts.append(cell.condition.setup if cell.level.id == cell.condition.id else cell.level.setup)
    text = " ".join(p for p in parts if p)
    return text.replace("{initial}", initial) if text else f"initial condition {initial}"
