"""Submission keys: a face that may send one answer twice (a double tap, a replayed POST)
sends a key with it. A key binds to its request (the same key with another body is
KeyReused) and to the outcome it stored (a replay once that outcome was undone or amended
is a Conflict), so one answer is stored once however often it arrives."""

from __future__ import annotations

import hashlib
import json

from evo0_eval.scoring import Outcome
from evo0_eval.service.errors import Conflict, KeyReused
from evo0_eval.store.schema import models as m


def body_digest(fields: Outcome, duration_s: float | None) -> str:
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


def replayed(trial: m.Trial, prior: m.Outcome, key: str, body: str) -> None:
    """Return when this submission is the one `prior` stored under `key` and `prior` is still
    the trial's current outcome; else one line: another body (KeyReused), or that outcome is
    no longer the current one (Conflict)."""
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
