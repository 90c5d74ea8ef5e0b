"""`OperatorService`: the actions a face takes trial by trial (start, record, invalid, undo,
settle, finish), each one store transaction under the face's lease or station claim: the
write, the stopping rule recomputed from the stored outcomes, the campaign's finish, stored
whole or not at all, and retried whole while the database is busy. The reads are
`CampaignReads` (service/reads.py); the package docstring lists the API."""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from typing import Any, TypeVar

from sqlalchemy.orm import Session

from evo0_eval.protocol.schema import CellKey
from evo0_eval.scoring import Outcome, ScoreError
from evo0_eval.service.errors import Conflict
from evo0_eval.service.keys import body_digest, replayed
from evo0_eval.service.outcomes import asks_tags
from evo0_eval.service.reads import REVEALED, CampaignReads
from evo0_eval.service.safety import STOPPED, Resumed, Stopped, resume_hint
from evo0_eval.service.views import Invalidated, Saved, TrialView, Undone
from evo0_eval.store.reads import route_events, trial_state
from evo0_eval.store.reads import safety as safety_reads
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.txn import one_transaction
from evo0_eval.store.writes import (
    invalidation,
    journal,
    lifecycle,
    lookups,
    outcome_versions,
    rollouts,
)

T = TypeVar("T")
FAULT = "the policy server failed during this trial: {}"


class OperatorService(CampaignReads):
    """Every operator action on one campaign for one face (see CampaignReads)."""

    def resume(self) -> list[str]:
        """Settle a decision a crash left unwritten, before the first trial (a station writes
        only in its cell, after its own scores: nothing here)."""
        return [] if self.station is not None else self.settle()

    def start(self, trial_id: int) -> TrialView:
        """Record that the rollout of the trial to run now started here (a `start` event the
        router and this face's timer read)."""

        def act(s: Session) -> TrialView:
            trial = self._own(s, trial_id)
            if trial.status == m.PENDING:  # else start_trial says what it is
                self._refuse_other(s, trial, "started")
            held = safety_reads.stop_in_force(s, self.campaign_id)
            if held is not None:  # the next trial needs an explicit resume
                raise Conflict(
                    f"the robot is stopped ({held.reason}); "
                    f"{resume_hint(self.campaign_id)}; trial {trial_id} was not started"
                )
            rollouts.start_trial(s, trial, self.operator, lease=self.lease, face=self.face)
            return self._view(s, trial)

        return self._act(f"trial {trial_id}'s start", act)

    def record(
        self,
        trial_id: int,
        outcome: Outcome,
        *,
        key: str | None = None,
        duration_s: float | None = None,
        artifact: str | None = None,
        answers: str | None = None,
        with_next: bool = False,
    ) -> Saved:
        """Store the first outcome of the trial to run now, settle the stopping rule and
        finish the campaign when nothing is left. `key` makes it idempotent: the same key
        again returns what the first submission stored (`replay`); another body under it is
        KeyReused. Tags with a full success are a ScoreError; a trial the policy server
        failed during is invalidated instead (Conflict). `duration_s` defaults to the time
        since this face's own start. `answers` is what the operator typed, for an error
        that must not lose it. `with_next` also reads the trial to run now after it."""
        body = body_digest(outcome, duration_s)

        def act(s: Session) -> Saved | Invalidated:
            trial = self._row(s, trial_id)
            if key and (prior := trial_state.outcome_with_key(s, trial.id, key)) is not None:
                replayed(trial, prior, key, body)
                return Saved(self._stored(s, trial, prior), replay=True)
            trial = self._own(s, trial_id)
            self._refuse_tags(trial, outcome)
            if trial.status != m.PENDING:
                raise Conflict(
                    f"trial {trial.id} is {trial.status}, not pending; nothing was stored"
                )
            self._refuse_other(s, trial, "stored")
            fault = route_events.route_fault(s, self.campaign_id, trial.id)
            if fault:  # not a policy failure: invalidated, not scored
                return self._invalidate(s, trial, FAULT.format(fault)[:500])
            stop = safety_reads.stopped_during(s, self.campaign_id, trial.id)
            if stop:  # the robot was stopped mid-rollout: invalid, whatever it did
                return self._invalidate(s, trial, STOPPED.format(stop)[:500])
            started = self._own_start(s, trial.id)
            row = outcome_versions.record_outcome(
                s,
                trial,
                self._timed(s, trial, started, outcome, body if key else None, key, duration_s),
                self.operator,
                started,
                journal.utcnow(),
                artifact=artifact,
                lease=self.lease,
                protocol=self.protocol,
            )
            lines = self._settle(s, (CellKey.of(trial), trial.pair))
            stored, finished = self._stored(s, trial, row), self._mark_finished(s)
            plain = with_next and self.station is None  # a station's next may claim: below
            nxt = self._next_view(s) if plain else None
            return Saved(stored, lines, finished, next=nxt, next_read=plain)

        what = f"trial {trial_id}" + (f" ({answers})" if answers else "")
        saved = self._act(what, act)
        if isinstance(saved, Invalidated):
            raise Conflict(
                f"trial {trial_id}: {saved.reason}; it was marked invalid and a replacement "
                f"(trial {saved.replacement}) runs at the end"
            )
        if saved.replay or self.station is None:
            return saved
        # a station's finish and its next cell's claim are serialized writes of their own
        finished = self.finish()
        nxt = self.current() if with_next else None
        return Saved(saved.stored, saved.lines, finished, next=nxt, next_read=with_next)

    def invalid(self, trial_id: int, reason: str) -> Invalidated:
        """Mark the trial to run now invalid (a hardware fault, not a policy failure): a
        replacement with the same cell, initial condition and policy runs at the end of its
        cell."""
        reason = reason.strip()[:500]
        if not reason:
            raise ScoreError("a reason is required to mark a trial invalid")

        def act(s: Session) -> Invalidated:
            trial = self._own(s, trial_id)
            if trial.status != m.PENDING:
                raise Conflict(
                    f"trial {trial.id} is {trial.status}; only a pending trial can be marked invalid"
                )
            self._refuse_other(s, trial, "marked invalid")
            return self._invalidate(s, trial, reason)

        return self._act(f"trial {trial_id} (invalid: {reason})", act)

    def estop(self, reason: str, source: str | None = None) -> Stopped:
        """Stop the robot now (service.safety: the router forwards nothing more) and mark
        the running trial invalid with the reason. The stop is stored first, in its own
        commit, so it holds even when this face may not write the trial (another face's
        lease): that face then marks the trial invalid at its next action."""
        from evo0_eval.service import safety

        stopped = self._act(
            "the stop",
            lambda s: safety.record_stop(
                s, self.campaign_id, reason, self.operator, source or self.face
            ),
        )
        if stopped.trial is None or stopped.already:
            return stopped

        def act(s: Session) -> None:
            trial = self._own(s, stopped.trial)  # type: ignore[arg-type]  # checked above
            if trial.status == m.PENDING:
                self._invalidate(s, trial, STOPPED.format(stopped.reason)[:500])

        try:
            self._act(f"trial {stopped.trial} (stopped)", act)
        except Conflict:  # not this face's to write: the lease holder does it next
            pass
        return stopped

    def resume_robot(self) -> Resumed:
        """The operator's explicit resume after a stop: the next trial may start."""
        from evo0_eval.service import safety

        return self._act(
            "the resume", lambda s: safety.resume_in(s, self.campaign_id, self.operator)
        )

    def undo(self) -> Undone:
        """Send the last scored trial (a station: its own, in its cell) back to pending; its
        answers are returned to be offered again, with the stopping rule's lines."""
        own = self.station.cell_filter() if self.station is not None else {}

        def act(s: Session) -> Undone:
            trial = outcome_versions.undo_last(
                s, self.campaign_id, self.operator, lease=self.lease, **own
            )
            if trial is None:
                raise Conflict("nothing to undo yet")
            lines = self._settle(s, None, cell=CellKey.of(trial))
            prev = trial_state.latest_outcome(s, trial.id)
            s.refresh(trial)
            stored = None if prev is None else self._stored(s, trial, prev)
            return Undone(self._view(s, trial), stored, lines)

        return self._act("the undo", act)

    def settle(self, touched=None, cell: CellKey | None = None) -> list[str]:
        """The stopping rule recomputed from the stored outcomes (stopping.settle)."""
        return self._act("the stopping decision", lambda s: self._settle(s, touched, cell))

    def finish(self) -> bool:
        """Mark the campaign finished when nothing is pending; True when it is finished. A
        station's finish is the stations' own serialized write (store.leases.claims)."""
        if self.station is None:
            return self._act("the campaign's finish", self._mark_finished)
        from evo0_eval.store.leases import claims

        with self._mutex, self._session() as s:
            camp = lookups.get_campaign(s, self.campaign_id)
            self._write(s, "the campaign's finish", lambda: claims.finish(s, camp, self.operator))
            return camp.finished_at is not None

    # -- inside one action -------------------------------------------------------------------
    def _act(self, what: str, act: Callable[[Session], T]) -> T:
        """`act` in one session and one transaction (store.schema.txn.one_transaction),
        retried whole while the database is busy; a store refusal is a Conflict."""

        def once() -> T:
            with one_transaction(s):
                return act(s)

        with self._mutex, self._session() as s:
            return self._write(s, what, once)

    def _settle(self, s: Session, touched, cell: CellKey | None = None) -> list[str]:
        from evo0_eval import stopping

        return stopping.settle(
            s,
            self.campaign_id,
            self.protocol,
            operator=self.operator,
            lease=self.lease,
            touched=touched,
            cell=cell,
        )

    def _mark_finished(self, s: Session) -> bool:
        """A plain run's finish, inside the action (a station's is `finish`)."""
        camp = lookups.get_campaign(s, self.campaign_id)
        if self.station is None:
            lifecycle.mark_finished(s, camp, self.operator, lease=self.lease)
        if camp.finished_at is not None:
            s.info.pop(REVEALED, None)  # a finished campaign's policies are shown
        return camp.finished_at is not None

    def _next_view(self, s: Session) -> TrialView | None:
        row = self._now(s, claim=False)
        return None if row is None else self._view(s, row)

    def _timed(
        self,
        s: Session,
        trial: m.Trial,
        started: datetime | None,
        outcome: Outcome,
        body: str | None,
        key: str | None,
        duration_s: float | None,
    ) -> Outcome:
        """The outcome with its key, body digest and duration: from this face's own start
        (`started`), else an undone trial's re-scored rollout keeps the duration it had."""
        if duration_s is None and started is not None:
            duration_s = round((journal.utcnow() - started).total_seconds(), 3)
        if duration_s is None and started is None:
            prev = trial_state.latest_outcome(s, trial.id)
            duration_s = (prev.extra or {}).get("duration_s") if prev is not None else None
        extra: dict[str, Any] = dict(outcome.extra)
        extra.update(
            (k, v)
            for k, v in (("key", key), ("duration_s", duration_s), ("body", body))
            if v is not None
        )
        return Outcome(
            success=outcome.success,
            score=outcome.score,
            stages=outcome.stages,
            tags=outcome.tags,
            notes=outcome.notes,
            extra=extra,
        )

    def _invalidate(self, s: Session, trial: m.Trial, reason: str) -> Invalidated:
        repl = invalidation.invalidate(s, trial, reason, self.operator, lease=self.lease)
        lines = self._settle(s, None, cell=CellKey.of(trial))
        s.refresh(trial)
        return Invalidated(self._view(s, trial), reason, repl.id, lines)

    def _refuse_tags(self, trial: m.Trial, outcome: Outcome) -> None:
        """Failure tags only with a score that was not a full success (asks_tags), so every
        face stores an answer the terminal could have stored."""
        spec = self.protocol.cell(CellKey.of(trial)).score
        if outcome.tags and not asks_tags(self.protocol, spec, outcome):
            raise ScoreError(
                f"trial {trial.id}: failure tags ({', '.join(outcome.tags)}) go only with a "
                f"trial that was not a full success; nothing was stored"
            )

    def _refuse_other(self, s: Session, trial: m.Trial, done: str) -> None:
        """Refuse any trial but the one to run now: a rollout of one policy would be stored
        as another's and the counterbalanced, cell-contiguous order would break."""
        now = self._now(s, claim=False)
        if now is not None and now.id == trial.id:
            return
        which = f"trial {now.id} ({now.code}) is" if now is not None else "no trial is"
        raise Conflict(
            f"trial {trial.id} is not the trial to run now ({which}; only the running "
            f"trial is acted on); nothing was {done}"
        )
