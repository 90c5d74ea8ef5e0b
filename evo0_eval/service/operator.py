"""`OperatorService`: one face (the terminal, the console, a station, the sim's storing loop)
acting on one campaign under its lease or station claim. See the package docstring for the
actions; this module holds the ones a face takes trial by trial."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import datetime
from typing import TYPE_CHECKING, Any, TypeVar, cast

from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import Cell, CellKey, Protocol
from evo0_eval.scoring import Outcome, ScoreError
from evo0_eval.service.errors import Conflict, NotFound
from evo0_eval.service.keys import body_digest, replayed
from evo0_eval.service.outcomes import asks_tags, stored_outcome
from evo0_eval.service.retry import retried
from evo0_eval.service.views import Invalidated, Progress, Saved, Stored, TrialView, Undone
from evo0_eval.store.reads import queries, summary, trial_state
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import repo

if TYPE_CHECKING:
    from evo0_eval.store.leases.claims import StationLease
    from evo0_eval.store.leases.locks import Lease
    from evo0_eval.store.schema.db import Store

T = TypeVar("T")
FAULT = "the policy server failed during this trial: {}"


class OperatorService:
    """Every operator action on campaign `campaign_id`, each in one store session under
    `lease` (a campaign lease or a station's claim). `face` names who starts rollouts here
    ("terminal", "console", "sim"): a rollout is timed only from a start this face stored,
    so a start another face showed never times this face's outcome, and a restarted
    process of the same face still finds its own start (it is stored, not kept in memory)."""

    def __init__(
        self,
        store: Store,
        campaign_id: int,
        operator: str,
        *,
        lease: Lease | None = None,
        face: str = "terminal",
        protocol: Protocol | None = None,
        warn: Callable[[str], None] | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ):
        self.store, self.campaign_id, self.operator = store, campaign_id, operator
        self.lease, self.face, self.warn, self.sleep = lease, face, warn, sleep
        self.station = cast(
            "StationLease | None",  # a lease with a station is a StationLease
            lease if getattr(lease, "station", None) else None,
        )
        self._mutex = threading.RLock()  # a double tap on the console stores one outcome
        with store.session() as s:
            camp = repo.get_campaign(s, campaign_id)
            self.protocol: Protocol = protocol or repo.campaign_protocol(camp)
            self.name = f"{camp.protocol_name} v{camp.protocol_version}"
            self.protocol_path = camp.protocol_path

    # -- reads -----------------------------------------------------------------------------
    @property
    def blinded(self) -> bool:
        return bool(self.protocol.blinding)

    def revealed(self) -> bool:
        """Whether policies may be shown now (blinding.is_revealed: the one rule)."""
        with self._session() as s:
            return self._revealed(s)

    def cell(self, trial: TrialView) -> Cell:
        return self.protocol.cell(trial.key)

    def status(self) -> dict:
        """`status --format json` and `/api/v1/status` (blinding.status)."""
        from evo0_eval import blinding

        with self._session() as s:
            return blinding.status(s, self.campaign_id)

    def trial(self, trial_id: int) -> TrialView:
        with self._session() as s:
            return self._view(s, self._row(s, trial_id))

    def current(self) -> TrialView | None:
        """The trial to run now: the started one while it is pending, else the first pending
        in execution order; a station's within the cell it holds, claiming the next free
        cell when its own is done. None when nothing is left (for this station)."""
        with self._mutex, self._session() as s:
            row = self._now(s, claim=True)
            return None if row is None else self._view(s, row)

    def running(self) -> TrialView | None:
        """The started trial (any face's start) while it is pending, if this face may act on
        it; the console shows its clock only when `started_at` is its own."""
        with self._session() as s:
            row = self._running(s)
            return None if row is None else self._view(s, row)

    def started_at(self, trial_id: int) -> datetime | None:
        """This face's start of the trial's rollout, while it is the trial's latest start
        not followed by a score, undo or invalidation."""
        with self._session() as s:
            return self._own_start(s, trial_id)

    def arm(self, trial_id: int) -> str:
        """The trial's policy for a launcher that must run it (the executor), never to show."""
        with self._session() as s:
            return self._row(s, trial_id).policy

    def progress(self, trial: TrialView) -> Progress:
        with self._session() as s:
            tot, cell = summary.progress(s, self.campaign_id, trial.key)
        return Progress(
            done=tot[m.DONE],
            valid=tot[m.DONE] + tot[m.PENDING],
            invalid=tot[m.INVALID],
            cell_done=cell[m.DONE],
            cell_valid=cell[m.DONE] + cell[m.PENDING],
        )

    def fault(self, trial_id: int) -> str | None:
        """The policy server's failure during the trial, as `evo0-eval route` recorded it."""
        with self._session() as s:
            return queries.route_fault(s, self.campaign_id, trial_id)

    def current_outcome(self, trial_id: int) -> Stored | None:
        with self._session() as s:
            row = self._row(s, trial_id)
            return None if row.outcome is None else self._stored(s, row, row.outcome)

    def latest_outcome(self, trial_id: int) -> Stored | None:
        """The trial's newest outcome version, current or undone (a pre-fill)."""
        with self._session() as s:
            row = self._row(s, trial_id)
            out = trial_state.latest_outcome(s, row.id)
            return None if out is None else self._stored(s, row, out)

    def last_saved(self) -> Stored | None:
        """The last outcome this face's scope stored (a station: its own), for `last saved:`."""
        with self._session() as s:
            st = self.station.station if self.station is not None else None
            row = repo.last_scored(s, self.campaign_id, station=st)
            return None if row is None or row.outcome is None else self._stored(s, row, row.outcome)

    def pending(self) -> int:
        with self._session() as s:
            return repo.count_status(s, self.campaign_id, m.PENDING)

    # -- writes ----------------------------------------------------------------------------
    def resume(self) -> list[str]:
        """Settle a decision a crash left unwritten, before the first trial (a station writes
        only in its cell, after its own scores: nothing here)."""
        return [] if self.station is not None else self.settle()

    def start(self, trial_id: int) -> TrialView:
        """Record that the rollout of the trial to run now started here (a `start` event the
        router and this face's timer read)."""
        with self._mutex, self._session() as s:
            trial = self._own(s, trial_id)
            if trial.status == m.PENDING:  # else start_trial says what it is
                self._refuse_other(s, trial, "started")
            self._write(
                s,
                f"trial {trial.id}'s start",
                lambda: repo.start_trial(s, trial, self.operator, lease=self.lease, face=self.face),
            )
            return self._view(s, trial)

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
        """Store the first outcome of the trial to run now, then settle the stopping rule
        and finish the campaign when nothing is left. `key` makes it idempotent: the same
        key again returns what the first submission stored (`replay`); another body under
        it is KeyReused. Tags with a full success are a ScoreError; a trial the policy
        server failed during is invalidated instead (Conflict). `duration_s` defaults to the
        time since this face's own start. `answers` is what the operator typed, for an error
        that must not lose it. `with_next` also reads the trial to run now, in this session
        (an API client's step is one round trip)."""
        body = body_digest(outcome, duration_s)
        with self._mutex, self._session() as s:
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
            self._refuse_faulted(s, trial)
            started, ended = self._own_start(s, trial.id), repo.utcnow()
            if duration_s is None and started is not None:
                duration_s = round((ended - started).total_seconds(), 3)
            if duration_s is None and started is None:  # an undone trial re-scored: same rollout
                prev = trial_state.latest_outcome(s, trial.id)
                duration_s = (prev.extra or {}).get("duration_s") if prev is not None else None
            extra: dict[str, Any] = dict(outcome.extra)
            extra.update(
                (k, v)
                for k, v in (("key", key), ("duration_s", duration_s), ("body", key and body))
                if v is not None
            )
            new = Outcome(
                success=outcome.success,
                score=outcome.score,
                stages=outcome.stages,
                tags=outcome.tags,
                notes=outcome.notes,
                extra=extra,
            )
            row = self._write(
                s,
                f"trial {trial.id}" + (f" ({answers})" if answers else ""),
                lambda: repo.record_outcome(
                    s,
                    trial,
                    new,
                    self.operator,
                    started,
                    ended,
                    artifact=artifact,
                    lease=self.lease,
                    protocol=self.protocol,
                ),
            )
            lines = self._settle(s, (CellKey.of(trial), trial.pair))
            stored, finished = self._stored(s, trial, row), self._finish(s)
            if not with_next:
                return Saved(stored, lines, finished=finished)
            nxt = self._now(s, claim=True)
            view = None if nxt is None else self._view(s, nxt)
            return Saved(stored, lines, finished=finished, next=view, next_read=True)

    def invalid(self, trial_id: int, reason: str) -> Invalidated:
        """Mark the trial to run now invalid (a hardware fault, not a policy failure): a
        replacement with the same cell, initial condition and policy runs at the end of its
        cell."""
        reason = reason.strip()[:500]
        if not reason:
            raise ScoreError("a reason is required to mark a trial invalid")
        with self._mutex, self._session() as s:
            trial = self._own(s, trial_id)
            if trial.status != m.PENDING:
                raise Conflict(
                    f"trial {trial.id} is {trial.status}; only a pending trial can be marked invalid"
                )
            self._refuse_other(s, trial, "marked invalid")
            return self._invalidate(s, trial, reason)

    def undo(self) -> Undone:
        """Send the last scored trial (a station: its own, in its cell) back to pending; its
        answers are returned to be offered again, with the stopping rule's lines."""
        with self._mutex, self._session() as s:
            own = self.station.cell_filter() if self.station is not None else {}
            trial = self._write(
                s,
                "the undo",
                lambda: repo.undo_last(s, self.campaign_id, self.operator, lease=self.lease, **own),
            )
            if trial is None:
                raise Conflict("nothing to undo yet")
            lines = self._settle(s, None, cell=CellKey.of(trial))
            prev = trial_state.latest_outcome(s, trial.id)
            s.refresh(trial)
            return Undone(
                self._view(s, trial), None if prev is None else self._stored(s, trial, prev), lines
            )

    def settle(self, touched=None, cell: CellKey | None = None) -> list[str]:
        """The stopping rule recomputed from the stored outcomes (stopping.settle)."""
        with self._mutex, self._session() as s:
            return self._settle(s, touched, cell=cell)

    def finish(self) -> bool:
        """Mark the campaign finished when nothing is pending; True when it is finished."""
        with self._mutex, self._session() as s:
            return self._finish(s)

    # -- inside one session ----------------------------------------------------------------
    @contextmanager
    def _session(self) -> Iterator[Session]:
        with self.store.session() as s:
            yield s

    def _write(self, s: Session, what: str, write: Callable[[], T]) -> T:
        """One store write, retried while the database is busy; its refusal (a lost lease, a
        trial no longer pending) is a Conflict with the store's own line."""
        try:
            return retried(s, what, write, warn=self.warn, sleep=self.sleep)
        except UserError as exc:
            if isinstance(exc, Conflict | NotFound | ScoreError):
                raise
            raise Conflict(str(exc), location=exc.location) from None

    def _settle(self, s: Session, touched, cell: CellKey | None = None) -> list[str]:
        from evo0_eval import stopping

        return self._write(
            s,
            "the stopping decision",
            lambda: stopping.settle(
                s,
                self.campaign_id,
                self.protocol,
                operator=self.operator,
                lease=self.lease,
                touched=touched,
                cell=cell,
            ),
        )

    def _finish(self, s: Session) -> bool:
        camp = repo.get_campaign(s, self.campaign_id)
        if self.station is not None:
            from evo0_eval.store.leases import claims

            self._write(s, "the campaign's finish", lambda: claims.finish(s, camp, self.operator))
        else:
            self._write(
                s,
                "the campaign's finish",
                lambda: repo.mark_finished(s, camp, self.operator, lease=self.lease),
            )
        return camp.finished_at is not None

    def _invalidate(self, s: Session, trial: m.Trial, reason: str) -> Invalidated:
        repl = self._write(
            s,
            f"trial {trial.id} (invalid: {reason})",
            lambda: repo.invalidate(s, trial, reason, self.operator, lease=self.lease),
        )
        lines = self._settle(s, None, cell=CellKey.of(trial))
        s.refresh(trial)
        return Invalidated(self._view(s, trial), reason, repl.id, lines)

    def _refuse_faulted(self, s: Session, trial: m.Trial) -> None:
        """A trial whose policy server failed during it (as `evo0-eval route` recorded) is
        not a policy failure: it is invalidated, not scored."""
        fault = queries.route_fault(s, self.campaign_id, trial.id)
        if fault:
            done = self._invalidate(s, trial, FAULT.format(fault)[:500])
            raise Conflict(
                f"trial {trial.id}: {done.reason}; it was marked invalid and a replacement "
                f"(trial {done.replacement}) runs at the end"
            )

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

    def _running(self, s: Session) -> m.Trial | None:
        running = trial_state.running_trial(s, self.campaign_id)
        if running is not None and self.station is not None and not self.station.holds(running):
            return None
        return running

    def _now(self, s: Session, *, claim: bool) -> m.Trial | None:
        running = self._running(s)
        if running is not None:
            return running
        if self.station is None:
            return repo.next_pending(s, self.campaign_id)
        if claim:
            station = self.station
            return self._write(s, "the next cell's claim", lambda: station.next_trial(s))
        from evo0_eval.store.leases import claims

        return None if self.station.claim is None else claims.next_in_cell(s, self.station.claim)

    def _own_start(self, s: Session, trial_id: int) -> datetime | None:
        start = trial_state.running_start(s, self.campaign_id, trial_id)
        return start[0] if start is not None and start[1] == self.face else None

    def _own(self, s: Session, trial_id: int) -> m.Trial:
        """A trial this face may write: a station's only in the cell it holds."""
        trial = self._row(s, trial_id)
        if self.station is not None and not self.station.holds(trial):
            raise Conflict(
                f"trial {trial.id} is not in the cell station "
                f"{self.station.station} holds ({self.station.cell})"
            )
        return trial

    def _row(self, s: Session, trial_id: int) -> m.Trial:
        trial = s.get(m.Trial, trial_id)
        if trial is None or trial.campaign_id != self.campaign_id:
            raise NotFound(f"no trial {trial_id} in campaign {self.campaign_id}")
        return trial

    def _revealed(self, s: Session) -> bool:
        from evo0_eval.blinding import is_revealed

        return is_revealed(s, repo.get_campaign(s, self.campaign_id), self.protocol)

    def _view(self, s: Session, trial: m.Trial) -> TrialView:
        return TrialView.of(trial, self._revealed(s))

    def _stored(self, s: Session, trial: m.Trial, row: m.Outcome) -> Stored:
        return Stored(
            self._view(s, trial), row.version, stored_outcome(row), row.operator, row.recorded_at
        )
