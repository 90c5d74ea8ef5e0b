"""What a face reads through the service: the trial to run now, its progress, its outcomes,
the campaign's status. `CampaignReads` is the half of `OperatorService` that writes nothing
(a station's `current` may claim its next cell: that claim is the one write here)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import datetime
from typing import TYPE_CHECKING, TypeVar, cast

from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import Cell, Protocol
from evo0_eval.scoring import ScoreError
from evo0_eval.service.errors import Conflict, NotFound
from evo0_eval.service.outcomes import stored_outcome
from evo0_eval.service.retry import retried
from evo0_eval.service.views import Progress, Stored, TrialView
from evo0_eval.store.reads import route_events, summary, trial_state
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import lookups

if TYPE_CHECKING:
    from evo0_eval.store.leases.claims import StationLease
    from evo0_eval.store.leases.locks import Lease
    from evo0_eval.store.schema.db import Store

T = TypeVar("T")
REVEALED = "evo0_eval.service.revealed"  # Session.info key: this session's _revealed
CAMPAIGN = "evo0_eval.service.campaign"


class CampaignReads:
    """One face on campaign `campaign_id` under `lease` (a campaign lease or a station's
    claim). `face` names who starts rollouts here ("terminal", "console", "sim"): a rollout
    is timed only from a start this face stored, so a start another face showed never times
    this face's outcome, and a restarted process of the same face still finds its own start
    (it is stored, not kept in memory). `warn` hears each retry of a busy database."""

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
            camp = lookups.get_campaign(s, campaign_id)
            self.protocol: Protocol = protocol or lookups.campaign_protocol(camp)
            self.name = f"{camp.protocol_name} v{camp.protocol_version}"
            self.protocol_path = camp.protocol_path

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
            return route_events.route_fault(s, self.campaign_id, trial_id)

    def stopped(self):
        """The robot's stop in force (store.reads.safety.Stop), else None."""
        from evo0_eval.store.reads import safety

        with self._session() as s:
            return safety.stop_in_force(s, self.campaign_id)

    def stop_reason(self, trial_id: int) -> str | None:
        """Why the robot was stopped during the trial (it is then invalid), else None."""
        from evo0_eval.store.reads import safety

        with self._session() as s:
            return safety.stopped_during(s, self.campaign_id, trial_id)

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
            row = lookups.last_scored(s, self.campaign_id, station=st)
            return None if row is None or row.outcome is None else self._stored(s, row, row.outcome)

    def pending(self) -> int:
        with self._session() as s:
            return lookups.count_status(s, self.campaign_id, m.PENDING)

    # -- inside one session ----------------------------------------------------------------
    @contextmanager
    def _session(self) -> Iterator[Session]:
        with self.store.session() as s:
            yield s

    def _write(self, s: Session, what: str, write: Callable[[], T]) -> T:
        """One store write, retried whole while the database is busy; its refusal (a lost
        lease, a trial no longer pending) is a Conflict with the store's own line."""
        try:
            return retried(s, what, write, warn=self.warn, sleep=self.sleep)
        except UserError as exc:
            if isinstance(exc, Conflict | NotFound | ScoreError):
                raise
            raise Conflict(str(exc), location=exc.location) from None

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
            return lookups.next_pending(s, self.campaign_id)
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
        """Read once per session (each action is one): a trial shown and its outcome stored
        in one action are shown alike. A finish inside the action forgets it (_mark_finished)."""
        from evo0_eval.blinding import is_revealed

        if REVEALED not in s.info:
            camp = lookups.get_campaign(s, self.campaign_id)
            s.info[REVEALED] = is_revealed(s, camp, self.protocol)
            s.info[CAMPAIGN] = camp  # held: the session's identity map keeps it only weakly
        return s.info[REVEALED]

    def _view(self, s: Session, trial: m.Trial) -> TrialView:
        return TrialView.of(trial, self._revealed(s))

    def _stored(self, s: Session, trial: m.Trial, row: m.Outcome) -> Stored:
        return Stored(
            self._view(s, trial), row.version, stored_outcome(row), row.operator, row.recorded_at
        )
