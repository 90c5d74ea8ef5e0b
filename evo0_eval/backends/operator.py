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
from typing import TYPE_CHECKING, TypeVar, cast

from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session

from evo0_eval.backends.cell_text import setup_text
from evo0_eval.backends.executor import ExecutorResult, run_executor
from evo0_eval.backends.outcomes import asks_tags, describe_outcome, stored_outcome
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
from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import Cell, CellKey, Executor, Protocol
from evo0_eval.scoring import Outcome, ScoreSpec, describe_score, parse_tags
from evo0_eval.store.reads import queries, summary
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import repo

if TYPE_CHECKING:
    from evo0_eval.campaign import Campaign, RunResult
    from evo0_eval.store.leases.claims import StationLease
    from evo0_eval.store.leases.locks import Lease
    from evo0_eval.store.schema.db import Store

T = TypeVar("T")
SAVE_TRIES = 5  # each one already waits out the DB's busy timeout
ENDED = "Input ended; every saved trial is stored. Run again to resume."
INTERRUPTED = "Interrupted; every saved trial is stored. Run again to resume."


class OperatorSession:
    """One operator at one terminal on one campaign. Holds the parsed protocol for its
    lifetime; every write goes through `lease` when one is given (see store/leases/locks.py).
    Trial numbers shown are trial ids (what `amend` and `status --trials` use)."""

    def __init__(
        self,
        session: Session,
        campaign: m.Campaign,
        term: Terminal,
        operator: str,
        executor: Executor | None = None,
        *,
        lease: Lease | None = None,
        protocol: Protocol | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ):
        self.s = session
        self.campaign = campaign
        self.term = term
        self.operator = operator
        self.lease = lease
        self.station = cast(
            "StationLease | None",  # a lease with a station is a StationLease
            lease if getattr(lease, "station", None) else None,
        )
        self.protocol: Protocol = protocol or repo.campaign_protocol(campaign)
        self.executor = executor or self.protocol.executor
        self.sleep = sleep
        self._scored: set[int] = set()  # trials whose current outcome this session stored
        self.invalid = 0
        self._previous: dict[int, Outcome] = {}  # undone trial id -> its answers, offered again

    @property
    def done(self) -> int:
        """Trials this session scored that still hold that score: one scored, undone and
        scored again counts once, one scored and undone not at all."""
        return len(self._scored)

    def run(self) -> str:
        """Loop until done or quit; returns 'finished', 'quit'. EOF/Ctrl-C propagate."""
        if self.station is None:  # a station writes only in its cell: after its own scores
            self._stopping(None)  # a decision a crash left unwritten is written before trial 1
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

    def _next_trial(self) -> m.Trial | None:
        """The next pending trial; a station's comes from the cell it holds or claims next
        (store/leases/claims.py), announced with one line when it claims a new cell."""
        if self.station is None:
            return repo.next_pending(self.s, self.campaign.id)
        station = self.station
        held = station.claim
        trial = self._save("the next cell's claim", lambda: station.next_trial(self.s))
        if trial is not None and station.claim is not held:
            self.term.say(f"Station {station.station}: cell {station.cell}", style="bold")
        return trial

    def _end(self) -> str:
        """Nothing left to this session: the campaign is complete, or (a station) every
        cell it may run is scored or held by another station."""
        from evo0_eval.store.leases import claims

        if self.station is None:
            self._save(
                "the campaign's finish",
                lambda: repo.mark_finished(self.s, self.campaign, self.operator, lease=self.lease),
            )
        else:
            self._save(
                "the campaign's finish", lambda: claims.finish(self.s, self.campaign, self.operator)
            )
            left = repo.count_status(self.s, self.campaign.id, m.PENDING)
            if left:
                self.term.say(
                    f"Station {self.station.station}: no free cell left for it; "
                    f"{left} trial(s) pending at other stations.",
                    style="bold",
                )
                return "drained"
        self.term.say(f"Campaign {self.campaign.id} is complete.", style="bold green")
        return "finished"

    def _own(self) -> dict:
        """A station's undo scope (its own scores in its cell); nothing without a station."""
        return self.station.cell_filter() if self.station is not None else {}

    def _stopping(self, touched, cell=None) -> None:
        """Recompute the protocol's stopping rule after a write that changed an outcome
        (evo0_eval.stopping.settle): one line per completed pair; a stopped cell's remaining
        trials become skipped, and a decision an undo took away is withdrawn."""
        from evo0_eval import stopping

        for line in self._save(
            "the stopping decision",
            lambda: stopping.settle(
                self.s,
                self.campaign.id,
                self.protocol,
                operator=self.operator,
                lease=self.lease,
                touched=touched,
                cell=cell,
            ),
        ):
            self.term.say(line, style="bold cyan")

    def _trial(self, trial: m.Trial) -> None:
        """Show, run and score one trial; a command at any prompt raises Command."""
        started = repo.utcnow()
        self.show(trial)
        self._save(
            f"trial {trial.id}'s start",
            lambda: repo.start_trial(  # for the router
                self.s, trial, self.operator, lease=self.lease
            ),
        )
        self.ask(START_PROMPT if self.executor else ROLLOUT_PROMPT, parse_verdict)
        executed = None
        if self.executor is not None:
            executed = self._execute(trial)
            self.ask(AFTER_EXEC_PROMPT, parse_after_exec)
        fault = queries.route_fault(self.s, self.campaign.id, trial.id)
        if fault:  # recorded by `evo0-eval route`
            verdict = Verdict("invalid", f"the policy server failed during this trial: {fault}")
            self.term.say(verdict.reason)
            raise Command(verdict)
        ended = repo.utcnow()
        cell = self.protocol.cell(CellKey.of(trial))
        outcome = self.ask_outcome(cell, self._previous.get(trial.id))
        if executed is not None:
            outcome = replace(outcome, extra={**outcome.extra, **executed.as_extra()})
        self._save(
            f"trial {trial.id} ({_answers(cell, outcome)})",
            lambda: repo.record_outcome(
                self.s,
                trial,
                outcome,
                self.operator,
                started,
                ended,
                artifact=executed.artifact if executed else None,
                lease=self.lease,
                protocol=self.protocol,
            ),
        )
        self._previous.pop(trial.id, None)
        self._scored.add(trial.id)
        self.term.say(f"Saved. Trial {trial.id}: {describe_outcome(cell, outcome)}", style="green")
        self._stopping((CellKey.of(trial), trial.pair))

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

    def _command(self, trial: m.Trial, verdict: Verdict) -> str | None:
        if verdict.action == "quit":
            return "quit"
        if verdict.action == "undo":
            self._undo()
        elif verdict.action == "invalid":
            repl = self._save(
                f"trial {trial.id} (invalid: {verdict.reason})",
                lambda: repo.invalidate(
                    self.s, trial, verdict.reason, self.operator, lease=self.lease
                ),
            )
            self.invalid += 1
            self.term.say(
                f"Trial {trial.id} marked invalid; a replacement (trial {repl.id}) "
                "runs at the end of this cell."
            )
            self._stopping(None, cell=CellKey.of(trial))
        return None

    def _say_last_saved(self) -> None:
        last = repo.last_scored(
            self.s, self.campaign.id, station=self.station.station if self.station else None
        )
        if last is not None and last.outcome is not None:
            cell = self.protocol.cell(CellKey.of(last))
            self.term.say(
                f"last saved: trial {last.id}, "
                f"{describe_outcome(cell, stored_outcome(last.outcome))}"
            )

    def _save(self, what: str, write: Callable[[], T]) -> T:
        """Run one repo write; a DB locked past its busy timeout is retried (the answers are
        in `write`'s closure, so nothing typed is lost), with a one-line warning each time."""
        for attempt in range(1, SAVE_TRIES + 1):
            try:
                return write()
            except OperationalError as exc:
                self.s.rollback()
                if not _is_busy(exc):
                    raise UserError(
                        f"could not save {what}: {str(exc.orig or exc).splitlines()[0]}"
                    ) from None
                if attempt == SAVE_TRIES:
                    raise UserError(
                        f"could not save {what}: the database stayed locked by "
                        f"another writer; run again to resume"
                    ) from None
                self.term.warn(
                    f"the database is locked by another writer; saving again "
                    f"(try {attempt + 1} of {SAVE_TRIES})"
                )
                self.sleep(min(2.0**attempt, 10.0))
        raise AssertionError("unreachable")

    def _execute(self, trial: m.Trial) -> ExecutorResult:
        self.term.say("Running the executor...")
        result = run_executor(self.executor, trial)  # type: ignore[arg-type]  # only with one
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
        last = repo.last_scored(self.s, self.campaign.id, **self._own())
        before = stored_outcome(last.outcome) if last is not None and last.outcome else None
        undone = self._save(
            "the undo",
            lambda: repo.undo_last(
                self.s, self.campaign.id, self.operator, lease=self.lease, **self._own()
            ),
        )
        if undone is None:
            self.term.error("nothing to undo yet")
            return
        self._scored.discard(undone.id)
        what = ""
        if before is not None and last.id == undone.id:  # type: ignore[union-attr]  # before: last
            self._previous[undone.id] = before
            cell = self.protocol.cell(CellKey.of(undone))
            what = f" (was: {describe_outcome(cell, before)}; Enter keeps each answer)"
        self.term.say(f"Undone: trial {undone.id} ({undone.code}) is pending again{what}.")
        self._stopping(None, cell=CellKey.of(undone))

    def show(self, trial: m.Trial) -> None:
        cell = self.protocol.cell(CellKey.of(trial))
        overall, in_cell = self._progress(trial)
        self.term.rule(f"Trial {trial.id} · code {trial.code}")
        self.term.say(overall)
        self.term.say(in_cell)
        self.term.say(f"Task: {cell.task.title}", style="bold")
        if cell.condition is not None:
            # a cell has a level exactly when it has a condition
            level = "" if cell.level.id == cell.condition.id else f" / {cell.level.title}"  # type: ignore[union-attr]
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
            sess = OperatorSession(
                s,
                repo.get_campaign(s, campaign.id),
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
            s.rollback()
            remaining = repo.count_status(s, campaign.id, m.PENDING)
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
