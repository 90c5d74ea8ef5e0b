"""The console's backend: one campaign, one lease, one operator, shared by the pages and the
REST API. Every write goes through store/writes/repo.py with the lease, under a process-wide lock,
so a double tap or a replayed POST (same submission key) stores one outcome and returns it.

It acts on the trial to run now only (the started one, else the first pending; a station's
in the cell it holds): scoring, starting or invalidating any other is refused (409), since a
rollout of one policy would be stored as another's and the counterbalanced, cell-contiguous
order would break. There is no out-of-order path (no skip). A submission key binds to its
request (the same key with another body is 422) and to the outcome it stored (a replay once
that outcome was undone or amended is 409)."""

from __future__ import annotations

import hashlib
import json
import threading
from dataclasses import dataclass
from datetime import datetime

from evo0_eval.backends.outcomes import asks_tags
from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import CellKey, Protocol
from evo0_eval.scoring import Outcome, ScoreError
from evo0_eval.store.reads import queries, summary
from evo0_eval.store.reads import trial_state as cq
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import Store
from evo0_eval.store.writes import repo
from evo0_eval.web import model


class NotFound(UserError):
    """No such trial in this campaign (404)."""


class Conflict(UserError):
    """The trial is not pending or not the one to run now, the lease was lost, nothing to
    undo (409)."""


class KeyReused(Conflict):
    """A submission key sent again with a different body: the API answers 422 (the pages,
    which mint a key per form, show it as a conflict)."""


@dataclass
class Saved:
    outcome: dict  # the stored outcome's JSON plus `stopping`: the rule's lines (may be [])
    replay: bool


class ConsoleService:
    def __init__(self, store: Store, campaign_id: int, operator: str, lease=None):
        self.store = store
        self.campaign_id = campaign_id
        self.operator = operator
        self.lease = lease
        self.station = lease if getattr(lease, "station", None) else None  # claims.StationLease
        self._write = threading.Lock()
        self._lines: dict[int, list[str]] = {}  # trial id -> its stopping lines (the flash)
        # trial id -> when THIS console started its rollout: another face's start (the
        # terminal showed it first) is not this rollout's, so it times nothing here.
        self._started: dict[int, datetime] = {}
        with store.session() as s:
            camp = repo.get_campaign(s, campaign_id)
            self.protocol: Protocol = repo.campaign_protocol(camp)
            self.name = f"{camp.protocol_name} v{camp.protocol_version}"
            # As the terminal does on start: a decision a crash left unwritten is written now
            # (a station writes only in the cell it holds: after its own scores).
            if self.station is None:
                self._settle(s, None)

    @property
    def blinded(self) -> bool:
        return bool(self.protocol.blinding)

    # -- reads ---------------------------------------------------------------------------
    def status(self) -> dict:
        from evo0_eval import blinding

        with self.store.session() as s:
            return blinding.status(s, self.campaign_id)

    def next_view(self, *, page: bool = False) -> dict | None:
        """The trial to run now (the started one, else the first pending), as the API shows
        it; with `page`, also progress, start time, the unblinded policy and a pre-fill."""
        with self.store.session() as s:
            running = cq.running_trial(s, self.campaign_id)
            if self.station is not None:
                running = running if running is not None and self.station.holds(running) else None
                with self._write:
                    trial = running or self._call(lambda: self.station.next_trial(s))
            else:
                trial = running or repo.next_pending(s, self.campaign_id)
            if trial is None:
                return None
            view = model.trial_view(self.protocol, trial)
            if page:
                view.update(self._page_extras(s, trial, running is not None))
            return view

    def _page_extras(self, s, trial: m.Trial, running: bool) -> dict:
        total, cell = summary.progress(s, self.campaign_id, CellKey.of(trial))
        started = self._own_start(s, trial.id) if running else None
        prev = cq.latest_outcome(s, trial.id)
        spec = model.cell_of(self.protocol, trial).score
        return {
            "progress": {
                "done": total[m.DONE],
                "valid": total[m.DONE] + total[m.PENDING],
                "invalid": total[m.INVALID],
                "cell_done": cell[m.DONE],
                "cell_valid": cell[m.DONE] + cell[m.PENDING],
            },
            "started_at": started.isoformat() + "Z" if started else None,
            "policy": None if self.blinded else trial.policy,
            "fault": queries.route_fault(s, self.campaign_id, trial.id),
            "previous": (model.outcome_json(self.protocol, trial, prev) if prev else None),
            "prefill": model.prefill(spec, model.as_outcome(prev, spec) if prev else None),
            "spec": spec,
        }

    def stored(self, trial_id: int) -> dict | None:
        """The trial's current outcome as JSON (the page's "saved" echo), with the stopping
        lines its save produced."""
        with self.store.session() as s:
            trial = self._trial(s, trial_id)
            if not trial.outcome:
                return None
            return {
                **model.outcome_json(self.protocol, trial, trial.outcome),
                "stopping": self._lines.get(trial.id, []),
            }

    def trial_brief(self, trial_id: int) -> dict:
        with self.store.session() as s:
            t = self._trial(s, trial_id)
            return {"trial": t.id, "code": t.code, "status": t.status, "reason": t.invalid_reason}

    def spec_for(self, trial_id: int):
        with self.store.session() as s:
            return model.cell_of(self.protocol, self._trial(s, trial_id)).score

    # -- writes --------------------------------------------------------------------------
    def start(self, trial_id: int) -> None:
        with self._write, self.store.session() as s:
            trial = self._own(s, trial_id)
            if trial.status == m.PENDING:  # else start_trial says what it is
                self._current(s, trial, "started")
            self._call(lambda: repo.start_trial(s, trial, self.operator, lease=self.lease))
            self._started[trial.id] = repo.utcnow()  # after the event: see _own_start

    def record(
        self, trial_id: int, fields: Outcome, key: str | None, duration_s: float | None
    ) -> Saved:
        """Store the first outcome of a pending trial; the same `key` again returns what the
        first submission stored (200, one outcome), a different one on a scored trial is 409;
        tags with a full success are refused (ScoreError, 422)."""
        body = _body_digest(fields, duration_s)
        with self._write, self.store.session() as s:
            trial = self._trial(s, trial_id)
            if key and (prior := cq.outcome_with_key(s, trial.id, key)) is not None:
                return self._replay(trial, prior, key, body)
            trial = self._own(s, trial_id)
            self._refuse_tags(trial, fields)
            if trial.status != m.PENDING:
                raise Conflict(
                    f"trial {trial.id} is {trial.status}, not pending; nothing was stored"
                )
            self._current(s, trial, "stored")
            self._refuse_faulted(s, trial)
            started = self._own_start(s, trial.id)
            ended = repo.utcnow()
            if duration_s is None and started is not None:
                duration_s = round((ended - started).total_seconds(), 3)
            if duration_s is None and started is None:
                duration_s = _undone_duration(s, trial)
            extra = {
                k: v
                for k, v in (
                    ("key", key),
                    ("duration_s", duration_s),
                    ("body", body if key else None),
                )
                if v is not None
            }
            outcome = Outcome(
                success=fields.success,
                score=fields.score,
                stages=fields.stages,
                tags=fields.tags,
                notes=fields.notes,
                extra=extra,
            )
            row = self._call(
                lambda: repo.record_outcome(
                    s,
                    trial,
                    outcome,
                    self.operator,
                    started,
                    ended,
                    lease=self.lease,
                    protocol=self.protocol,
                )
            )
            lines = self._settle(s, (CellKey.of(trial), trial.pair))
            self._lines = {trial.id: lines}  # only the latest save's flash is shown
            self._finish(s)
            return Saved(
                {**model.outcome_json(self.protocol, trial, row), "stopping": lines}, False
            )

    def invalidate(self, trial_id: int, reason: str) -> dict:
        reason = model.parse_reason(reason)
        with self._write, self.store.session() as s:
            trial = self._own(s, trial_id)
            if trial.status != m.PENDING:
                raise Conflict(
                    f"trial {trial.id} is {trial.status}; only a pending trial "
                    f"can be marked invalid"
                )
            self._current(s, trial, "marked invalid")
            repl = self._call(
                lambda: repo.invalidate(s, trial, reason[:500], self.operator, lease=self.lease)
            )
            self._settle(s, None, cell=CellKey.of(trial))
            return {
                "trial": trial.id,
                "code": trial.code,
                "status": m.INVALID,
                "reason": reason[:500],
                "replacement": repl.id,
            }

    def undo(self) -> dict:
        """Send the last scored trial back to pending; returns it with its previous answers."""
        with self._write, self.store.session() as s:
            own = self.station.cell_filter() if self.station is not None else {}
            trial = self._call(
                lambda: repo.undo_last(s, self.campaign_id, self.operator, lease=self.lease, **own)
            )
            if trial is None:
                raise Conflict("nothing to undo yet")
            self._settle(s, None, cell=CellKey.of(trial))
            prev = cq.latest_outcome(s, trial.id)
            return {
                "trial": trial.id,
                "code": trial.code,
                "status": trial.status,
                "previous": model.outcome_json(self.protocol, trial, prev) if prev else None,
            }

    def _replay(self, trial: m.Trial, prior: m.Outcome, key: str, body: str) -> Saved:
        """What the first submission under `key` stored, when this is that submission again;
        else one line: another body (422), or that outcome is no longer the current one."""
        sent = (prior.extra or {}).get("body")
        if sent is not None and sent != body:
            raise KeyReused(
                f"submission key {key!r} was used for another answer to trial "
                f"{trial.id}; nothing was stored (send a new key)"
            )
        if trial.outcome_id != prior.id:
            what = {m.PENDING: "undone since", m.DONE: "amended since"}.get(
                trial.status, f"marked {trial.status} since"
            )
            raise Conflict(
                f"submission key {key!r} stored version {prior.version} of trial "
                f"{trial.id}, which was {what}; nothing was stored (send a new key "
                f"to score it again)"
            )
        return Saved(
            {
                **model.outcome_json(self.protocol, trial, prior),
                "stopping": self._lines.get(trial.id, []),
            },
            True,
        )

    def _current(self, s, trial: m.Trial, done: str) -> None:
        """Refuse (409, nothing `done`) any trial but the one to run now: see the module
        docstring."""
        now = self._now_trial(s)
        if now is not None and now.id == trial.id:
            return
        which = f"trial {now.id} ({now.code}) is" if now is not None else "no trial is"
        raise Conflict(
            f"trial {trial.id} is not the trial to run now ({which}; the console "
            f"acts on the running trial only); nothing was {done}"
        )

    def _now_trial(self, s) -> m.Trial | None:
        """The started trial while it is pending, else the first pending one in execution
        order; a station's within the cell it holds (None before it has claimed one)."""
        running = cq.running_trial(s, self.campaign_id)
        if self.station is None:
            return running or repo.next_pending(s, self.campaign_id)
        if running is not None and self.station.holds(running):
            return running
        from evo0_eval.store.leases import claims

        return None if self.station.claim is None else claims.next_in_cell(s, self.station.claim)

    def _own_start(self, s, trial_id: int) -> datetime | None:
        """This console's start of the trial's rollout, while it is the trial's latest start
        not followed by a score, undo or invalidation (a later start by another face is
        newer than the stamp taken after our own event)."""
        own = self._started.get(trial_id)
        since = cq.running_since(s, self.campaign_id, trial_id)
        return own if own is not None and since is not None and own >= since else None

    def _refuse_tags(self, trial: m.Trial, fields: Outcome) -> None:
        """The terminal's rule (backends.outcomes.asks_tags): failure tags only with a score
        that was not a full success, so a console answer is one the terminal could have
        stored (422: ScoreError)."""
        if fields.tags and not asks_tags(
            self.protocol, model.cell_of(self.protocol, trial).score, fields
        ):
            raise ScoreError(
                f"trial {trial.id}: failure tags ({', '.join(fields.tags)}) go only with a "
                f"trial that was not a full success; nothing was stored"
            )

    def _refuse_faulted(self, s, trial: m.Trial) -> None:
        """As the terminal session does: a trial whose policy server failed during it (as
        `evo0-eval route` recorded) is not a policy failure; it is invalidated, not scored."""
        fault = queries.route_fault(s, self.campaign_id, trial.id)
        if not fault:
            return
        reason = f"the policy server failed during this trial: {fault}"
        repl = self._call(
            lambda: repo.invalidate(s, trial, reason[:500], self.operator, lease=self.lease)
        )
        raise Conflict(
            f"trial {trial.id}: {reason}; it was marked invalid and a replacement "
            f"(trial {repl.id}) runs at the end"
        )

    def _settle(self, s, touched, cell=None) -> list[str]:
        """The protocol's stopping rule recomputed after a write that changed an outcome
        (evo0_eval.stopping.settle, as every face calls it): the lines to show (blinded ones
        never name the better policy); a stopped cell's remaining trials become skipped, so
        `next` moves on, and a decision an undo took away is withdrawn."""
        from evo0_eval import stopping

        return self._call(
            lambda: stopping.settle(
                s,
                self.campaign_id,
                self.protocol,
                operator=self.operator,
                lease=self.lease,
                touched=touched,
                cell=cell,
            )
        )

    def _finish(self, s) -> None:
        camp = repo.get_campaign(s, self.campaign_id)
        if self.station is not None:
            from evo0_eval.store.leases import claims

            self._call(lambda: claims.finish(s, camp, self.operator))
            return
        self._call(lambda: repo.mark_finished(s, camp, self.operator, lease=self.lease))

    def _own(self, s, trial_id: int) -> m.Trial:
        """A trial this console may write: a station's only in the cell it holds."""
        trial = self._trial(s, trial_id)
        if self.station is not None and not self.station.holds(trial):
            raise Conflict(
                f"trial {trial.id} is not in the cell station "
                f"{self.station.station} holds ({self.station.cell})"
            )
        return trial

    def _trial(self, s, trial_id: int) -> m.Trial:
        trial = s.get(m.Trial, trial_id)
        if trial is None or trial.campaign_id != self.campaign_id:
            raise NotFound(f"no trial {trial_id} in campaign {self.campaign_id}")
        return trial

    @staticmethod
    def _call(write):
        """A repo write; its refusal (lost lease, trial no longer pending) is a Conflict."""
        try:
            return write()
        except UserError as exc:
            if isinstance(exc, Conflict | NotFound):
                raise
            raise Conflict(str(exc)) from None


def _undone_duration(s, trial: m.Trial) -> float | None:
    """An undone trial scored again without a new start is the same rollout re-scored:
    its duration is the undone outcome's, not dropped."""
    prev = cq.latest_outcome(s, trial.id)
    return (prev.extra or {}).get("duration_s") if prev is not None else None


def _body_digest(fields: Outcome, duration_s: float | None) -> str:
    """A short digest of what a submission asks to store (the parsed score, tags, notes and
    the duration as sent), kept with a keyed outcome so a replay can prove it is the same."""
    sent = [
        fields.success,
        fields.score,
        list(fields.stages) if fields.stages is not None else None,
        list(fields.tags),
        fields.notes,
        duration_s,
    ]
    return hashlib.sha256(json.dumps(sent, separators=(",", ":")).encode()).hexdigest()[:16]
