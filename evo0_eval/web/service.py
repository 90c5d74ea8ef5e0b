"""The console's adapter over the operator service (`evo0_eval.service`, face "console"):
the pages and the REST API call these methods, which call the service and turn what it
returns into the JSON they show. No workflow lives here: which trial may be acted on, the
submission keys, the tag rule, route faults, the stopping rule and the finish are the
service's, the same as for the terminal.

The console acts on the trial to run now only (the started one, else the first pending; a
station's in the cell it holds): scoring, starting or invalidating any other is refused
(409). A submission key binds to its request (the same key with another body is 422) and
to the outcome it stored (a replay once that outcome was undone or amended is 409)."""

from __future__ import annotations

from evo0_eval.scoring import Outcome, ScoreSpec
from evo0_eval.service import Conflict, KeyReused, NotFound, OperatorService, Stored, TrialView
from evo0_eval.store.schema.db import Store
from evo0_eval.web import model

__all__ = ["Conflict", "ConsoleService", "KeyReused", "NotFound", "Saved"]


class Saved:
    def __init__(self, outcome: dict, replay: bool, next: dict | None = None, next_read=False):
        self.outcome = outcome  # the stored outcome's JSON plus `stopping`: the rule's lines
        self.replay = replay
        self.next = next  # with_next: GET /next's answer after the save (None: nothing left)
        self.next_read = next_read  # whether `next` was read (not for a replay)


class ConsoleService:
    def __init__(self, store: Store, campaign_id: int, operator: str, lease=None):
        self.service = OperatorService(store, campaign_id, operator, lease=lease, face="console")
        self.campaign_id = campaign_id
        self.operator = operator
        self.lease = lease
        self.protocol = self.service.protocol
        self.name = self.service.name
        self._lines: dict[int, list[str]] = {}  # trial id -> its save's stopping lines (flash)
        # (trial id, score spec) of the trial last shown as next: the POST that scores it
        # parses its answer without a session of its own (a trial's cell never changes)
        self._next_spec: tuple[int, ScoreSpec] | None = None
        self.service.resume()

    @property
    def blinded(self) -> bool:
        return self.service.blinded

    # -- reads ---------------------------------------------------------------------------
    def status(self) -> dict:
        return self.service.status()

    def next_view(self, *, page: bool = False) -> dict | None:
        """The trial to run now, as the API shows it; with `page`, also progress, this
        console's start time, the policy when revealed, and a pre-fill."""
        trial = self.service.current()
        if trial is None:
            return None
        view = self._view_of(trial)
        if page:
            view.update(self._page_extras(trial))
        return view

    def _page_extras(self, trial: TrialView) -> dict:
        svc = self.service
        p = svc.progress(trial)
        running = svc.running()
        started = svc.started_at(trial.id) if running is not None else None
        prev = svc.latest_outcome(trial.id)
        spec = svc.cell(trial).score
        return {
            "progress": {
                "done": p.done,
                "valid": p.valid,
                "invalid": p.invalid,
                "cell_done": p.cell_done,
                "cell_valid": p.cell_valid,
            },
            "started_at": started.isoformat() + "Z" if started else None,
            "policy": trial.policy,  # None while hidden: blinding.is_revealed decides
            "fault": svc.fault(trial.id),
            "previous": self._json(prev) if prev else None,
            "prefill": model.prefill(spec, prev.outcome if prev else None),
            "spec": spec,
        }

    def stored(self, trial_id: int) -> dict | None:
        """The trial's current outcome as JSON (the page's "saved" echo), with the stopping
        lines its save produced."""
        cur = self.service.current_outcome(trial_id)
        if cur is None:
            return None
        return {**self._json(cur), "stopping": self._lines.get(trial_id, [])}

    def trial_brief(self, trial_id: int) -> dict:
        t = self.service.trial(trial_id)
        return {"trial": t.id, "code": t.code, "status": t.status, "reason": t.invalid_reason}

    def spec_for(self, trial_id: int) -> ScoreSpec:
        if self._next_spec is not None and self._next_spec[0] == trial_id:
            return self._next_spec[1]
        return self.service.cell(self.service.trial(trial_id)).score

    def _view_of(self, trial: TrialView) -> dict:
        """The trial's API view; its spec is kept for the POST that scores it (spec_for)."""
        self._next_spec = (trial.id, self.service.cell(trial).score)
        return model.trial_view(self.protocol, trial)

    # -- writes --------------------------------------------------------------------------
    def start(self, trial_id: int) -> None:
        self.service.start(trial_id)

    def record(
        self,
        trial_id: int,
        fields: Outcome,
        key: str | None,
        duration_s: float | None,
        *,
        with_next: bool = False,
    ) -> Saved:
        """Store the outcome of the trial to run now (OperatorService.record); `with_next`
        also reads what GET /next answers after it, in the save's session."""
        saved = self.service.record(
            trial_id, fields, key=key, duration_s=duration_s, with_next=with_next
        )
        if saved.replay:
            lines = self._lines.get(trial_id, [])
        else:
            lines = saved.lines
            self._lines = {trial_id: lines}  # only the latest save's flash is shown
        nxt = None if saved.next is None else self._view_of(saved.next)
        return Saved(
            {**self._json(saved.stored), "stopping": lines}, saved.replay, nxt, saved.next_read
        )

    def invalidate(self, trial_id: int, reason: str) -> dict:
        done = self.service.invalid(trial_id, model.parse_reason(reason))
        return {
            "trial": done.trial.id,
            "code": done.trial.code,
            "status": done.trial.status,
            "reason": done.reason,
            "replacement": done.replacement,
            "stopping": done.lines,
        }

    def undo(self) -> dict:
        """Send the last scored trial back to pending; returns it with its previous answers
        and the stopping rule's lines (a withdrawn decision says so, as on the terminal)."""
        undone = self.service.undo()
        return {
            "trial": undone.trial.id,
            "code": undone.trial.code,
            "status": undone.trial.status,
            "previous": self._json(undone.previous) if undone.previous else None,
            "stopping": undone.lines,
        }

    # -- the robot's stop (service.safety) ------------------------------------------------
    def estop(self, reason: str, source: str = "console") -> dict:
        """Stop the robot now; the running trial is marked invalid with the reason."""
        got = self.service.estop(model.parse_stop_reason(reason), source)
        return {
            "stopped": True,
            "already": got.already,
            "reason": got.reason,
            "trial": got.trial,
            "at": got.at.isoformat() + "Z",
        }

    def resume_robot(self) -> dict:
        done = self.service.resume_robot()
        return {"resumed": done.reason is not None, "stop": done.reason}

    def stopped(self) -> dict | None:
        """The stop in force as JSON (who, why, from where, when), else None."""
        held = self.service.stopped()
        if held is None:
            return None
        return {
            "reason": held.reason,
            "source": held.source,
            "who": held.who,
            "trial": held.trial_id,
            "at": held.at.isoformat() + "Z",
        }

    def _json(self, stored: Stored) -> dict:
        return model.stored_json(self.protocol, stored)
