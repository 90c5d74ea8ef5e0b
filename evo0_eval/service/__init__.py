"""The one operator workflow. Every face — the terminal (`backends/operator.py`), the web
pages and REST API (`web/`), a station (either face with a station claim) and the sim
backend's storing loop (`backends/sim/runner.py`) — acts on a campaign only through this
package; none of them opens a store session for an operator action or writes an outcome
itself (tests/test_architecture.py checks the second).

    svc = OperatorService(store, campaign_id, "ann", lease=lease, face="console")
    svc.resume()                  # settle a decision a crash left unwritten -> lines
    t = svc.current()             # TrialView of the trial to run now, or None (claims a
                                  # station's next cell when its own is done)
    svc.start(t.id)               # a `start` event tagged with this face
    saved = svc.record(t.id, Outcome(success=True, ...), key="k1")
    saved.stored, saved.lines, saved.finished       # stopping lines, campaign finished?
    svc.invalid(t.id, "gripper fault")              # -> Invalidated(replacement=..., lines)
    svc.undo()                    # -> Undone(trial, previous answers, withdrawal lines)
    svc.settle(); svc.finish()    # the stopping rule; finish when nothing is pending
    svc.status()                  # blinding.status: what `status --format json` shows
    svc.progress(t), svc.last_saved(), svc.latest_outcome(t.id), svc.pending()  # reads

    coordinator.amend(store, 17, "misread", "coordinator", score="n")  # -> Amended
    coordinator.unblind(store, 3, "ann", "safety review")              # -> Unblinded

Each action is one store transaction under the face's lease or station claim
(`store.schema.txn.one_transaction`): the write, then the stopping rule recomputed from the
stored outcomes (`stopping.settle`: a decision that no longer holds is withdrawn and its
skipped trials are pending again; a finished campaign with pending trials again is
unfinished), then the campaign's finish, stored whole or not at all. An action that meets a
busy database is retried whole (`retry.py`, `warn` says so); any refusal is one line: `Conflict` (not the trial to run now, not pending, the lease
lost, nothing to undo), `NotFound`, `KeyReused`, or a `ScoreError` for an answer no face may
store (failure tags on a full success). A rollout is timed from this face's own stored
start, so a start another face showed never times it and a restarted face keeps it.
Policies appear in a `TrialView` only when `blinding.is_revealed` says they may.
"""

from __future__ import annotations

from evo0_eval.service.errors import Conflict, KeyReused, NotFound
from evo0_eval.service.operator import OperatorService
from evo0_eval.service.views import Invalidated, Progress, Saved, Stored, TrialView, Undone

__all__ = [
    "Conflict",
    "Invalidated",
    "KeyReused",
    "NotFound",
    "OperatorService",
    "Progress",
    "Saved",
    "Stored",
    "TrialView",
    "Undone",
]
