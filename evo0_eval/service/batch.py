"""The service as the sim backend's storing loop uses it: results arrive from workers out of
the operator's order (many trials in flight), each stored as it comes, the stopping rule
settled after each, and trials a decision skipped dropped from the work not yet handed out.
A result for a trial that was in flight when its cell stopped is stored all the same
(overshoot: stored and reported, never hidden); one that failed gets no replacement."""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime

from sqlalchemy.orm import Session

from evo0_eval.scoring import Outcome
from evo0_eval.service.operator import OperatorService
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import invalidation, outcome_versions


class BatchService(OperatorService):
    """An OperatorService for a backend that times and tags its own trials (the sim)."""

    def store_result(
        self,
        trial_id: int,
        outcome: Outcome | None,
        *,
        invalid: str | None = None,
        started: datetime | None = None,
        ended: datetime | None = None,
        binding: str | None = None,
        artifact: str | None = None,
    ) -> str:
        """Store one worker's result: 'done', 'invalid', or 'dropped' (a failed trial its
        cell's decision had already skipped). The stopping rule is settled by `Watcher`."""

        def act(s: Session) -> str:
            trial = self._row(s, trial_id)
            overshoot = trial.status == m.SKIPPED  # in flight when its cell stopped
            if invalid is not None:
                if overshoot:
                    return "dropped"
                invalidation.invalidate(s, trial, invalid, self.operator, lease=self.lease)
                return "invalid"
            assert outcome is not None  # a result that is not invalid carries its outcome
            outcome_versions.record_outcome(
                s,
                trial,
                outcome,
                self.operator,
                started,
                ended,
                binding=binding,
                artifact=artifact,
                lease=self.lease,
                overshoot=overshoot,
            )
            return "done"

        return self._act(f"trial {trial_id}", act)

    def open_trials(self) -> list[tuple]:
        """(trial id, cell, policy, pair) of every trial still pending."""
        from evo0_eval.store.reads import interim

        with self._session() as s:
            return list(interim.open_trials(s, self.campaign_id))


class Watcher:
    """The after-outcome hook of a batch backend (the sim runner): settles decisions after
    each stored outcome, shows their lines, and filters trials a decision has skipped out of
    the work not yet handed to a worker (trials already in flight are stored: overshoot)."""

    def __init__(self, service: BatchService, say: Callable[[str], None]):
        from evo0_eval.stopping import units

        self.service, self.say = service, say
        self.active = any(u.active for u in units(service.protocol))
        self.lines: list[str] = []
        self.overshoot = 0
        rows = service.open_trials()
        self.open = {r[0] for r in rows}
        self.pair_of = {r[0]: (r[1], r[3]) for r in rows}
        if self.active:
            self._settle(None)

    def wanted(self, specs):
        """The specs still pending when each is about to be handed out (lazy)."""
        return (spec for spec in specs if spec.trial_id in self.open)

    def stored(self, spec) -> None:
        """Call after `spec`'s outcome is stored (valid or not)."""
        if spec.trial_id not in self.open:
            self.overshoot += 1
        self.open.discard(spec.trial_id)
        if self.active:
            self._settle(self.pair_of.get(spec.trial_id))

    def _settle(self, touched) -> None:
        lines = self.service.settle(touched)
        if any(not ln.split(": ", 1)[-1].startswith("continue") for ln in lines):
            self.open = {r[0] for r in self.service.open_trials()}
        for line in lines:
            self.say(line)
            if "continue (" not in line:
                self.lines.append(line)
