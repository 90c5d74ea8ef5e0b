"""The coordinator's actions on a campaign, outside any one run: `amend` (a corrected
outcome for a scored trial, the old version kept in the audit) and `unblind` (reveal a live
campaign's policies, audited). The CLI only parses options and prints what these return."""

from __future__ import annotations

from dataclasses import dataclass, replace
from datetime import datetime

from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import CellKey
from evo0_eval.protocol.sim_tags import recordable_tags
from evo0_eval.scoring import Outcome, ScoreError, parse_score_text, parse_tags
from evo0_eval.service.outcomes import describe_outcome, stored_outcome
from evo0_eval.store.schema.db import Store
from evo0_eval.store.schema.txn import one_transaction
from evo0_eval.store.writes import lookups, outcome_versions


@dataclass(frozen=True)
class Amended:
    trial: int
    before: str  # describe_outcome of the old and the new version
    after: str
    version: int
    lines: list[str]  # the stopping rule's: a decision the amended outcomes no longer reach
    video: str | None = None  # the trial's recorded video or episode (policy masked if hidden)


@dataclass(frozen=True)
class Unblinded:
    campaign: int
    already: str | None  # why nothing was recorded ("is finished", ...), else None
    at: datetime | None = None
    pending: int = 0
    secret: str | None = None


def amend(
    store: Store,
    trial_id: int,
    reason: str,
    operator: str,
    *,
    score: str | None = None,
    tags: str | None = None,
    notes: str | None = None,
) -> Amended:
    """Record a corrected outcome for a scored trial, then settle the cell's stopping rule
    (a decision the amended outcomes no longer reach is withdrawn). Every refusal is one
    line naming its option; nothing is written then."""
    if not reason.strip():
        raise UserError("a reason is required", location="--reason")
    if score is None and tags is None and notes is None:
        raise UserError("nothing to change: give --score, --tags and/or --notes", location="amend")
    from evo0_eval import stopping

    with store.session() as s:
        t = lookups.get_trial(s, trial_id)
        if t.status != "done" or t.outcome is None:
            raise UserError(
                f"trial {t.id} is {t.status}; only scored trials can be amended", location="TRIAL"
            )
        protocol = lookups.campaign_protocol(t.campaign)
        cell = protocol.cell(CellKey.of(t))
        before = stored_outcome(t.outcome)
        where = f"trial {t.id} ({'/'.join(k for k in CellKey.of(t) if k)})"
        new = amended(before, cell, recordable_tags(protocol), score, tags, notes, trial=where)
        with one_transaction(s):  # the new version and the decisions it changes, together
            row = outcome_versions.amend(s, t, new, reason.strip(), operator)
            lines = stopping.settle(
                s, t.campaign_id, protocol, operator=operator, cell=CellKey.of(t)
            )
        return Amended(
            t.id,
            describe_outcome(cell, before),
            describe_outcome(cell, stored_outcome(row)),
            row.version,
            lines,
            _shown_artifact(s, t),
        )


def _shown_artifact(session, trial) -> str | None:
    """What the trial kept (sim video, episode video, executor file), as the person amending
    may see it: a hidden campaign's policy names are masked in the path."""
    if not trial.artifact:
        return None
    from evo0_eval.blinding import is_revealed, redactor_for

    if is_revealed(session, trial.campaign):
        return str(trial.artifact)
    return redactor_for(session, trial.campaign)(trial.artifact)


def amended(before: Outcome, cell, allowed: list[str], score, tags, notes, trial: str) -> Outcome:
    """The old outcome with each given option replaced, each parsed with its own error. A
    score of the wrong kind is told in terms of the trial (`trial`: its id and cell), since
    the user chose the trial, not the kind: `trial 17 (peg_in_hole) is scored binary: ...`.
    `allowed` tags are the protocol's, and a sim protocol's own (protocol.sim_tags), so a
    sim trial's recorded tags can be amended back."""
    new = replace(before, extra={})
    if score is not None:
        try:
            f = parse_score_text(cell.score, score)
        except ScoreError as exc:
            kind, usage = score_kind(cell.score)
            raise UserError(
                f"{trial} is scored {kind}: use {usage} ({exc})", location="--score"
            ) from None
        new = replace(new, success=f.success, score=f.score, stages=f.stages)
    if tags is not None:
        try:
            parsed = () if tags.strip().lower() == "none" else parse_tags(allowed, tags)
        except ScoreError as exc:
            raise UserError(str(exc), location="--tags") from None
        new = replace(new, tags=parsed)
    if notes is not None:
        new = replace(new, notes=notes)
    return new


def score_kind(spec) -> tuple[str, str]:
    """(the kind, how `amend --score` takes it): ("binary", "--score y or --score n"), ..."""
    shape = spec.web_spec()
    if "stages" in shape:
        return (
            f"in stages ({', '.join(shape['stages'])})",
            "--score with y or n per stage, in order (e.g. --score y,n)",
        )
    if "max" in shape:
        return f"{shape['kind']} 0..{shape['max']}", f"--score 0..{shape['max']}"
    if shape["kind"] == "binary":
        return "binary", "--score y or --score n"
    return shape["kind"], "--score in its text form"


def unblind(store: Store, campaign_id: int, who: str, reason: str) -> Unblinded:
    """Record an `unblind` event (who, when, why) unless the campaign's policies are already
    shown (finished, not blinded, or unblinded before: `already` says which)."""
    from evo0_eval.blinding import is_revealed
    from evo0_eval.store.reads import blinding_rows

    with store.session() as s:
        camp = lookups.get_campaign(s, campaign_id)
        if is_revealed(s, camp):
            why = (
                "is finished"
                if camp.finished_at is not None
                else "was already unblinded"
                if blinding_rows.unblind_event(s, camp.id)
                else "is not blinded"
            )
            return Unblinded(camp.id, why)
        event = blinding_rows.record_unblind(s, camp, who, reason.strip())
        return Unblinded(camp.id, None, event.at, event.payload["pending"], camp.code_secret)
