"""Stopping the robot and resuming it: the one workflow behind the router's safety stop, the
console's Stop robot button, `POST /api/v1/estop` and `evo0-eval estop`.

A stop is an `estop` event (store.writes.safety_events), recorded at once and without the
campaign lease: the router, in its own process, watches the campaign's events and forwards
no action from the next call on, whoever recorded it. The trial that was running is marked
invalid with the stop's reason by the face that holds the lease: at once when that face is
the one stopping (`OperatorService.estop`), else at its next action, as for a router fault
(`OperatorService.record` and the terminal's check after the rollout). While a stop is in
force no trial starts (`OperatorService.start` refuses); `resume` is the explicit step that
lets the next one start.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from evo0_eval.errors import UserError
from evo0_eval.store.reads import safety as reads
from evo0_eval.store.reads import trial_state
from evo0_eval.store.writes import safety_events

STOPPED = "the robot was stopped during this trial: {}"


@dataclass(frozen=True)
class Stopped:
    campaign: int
    trial: int | None  # the trial that was running when the stop was recorded
    reason: str
    already: bool  # a stop was in force already: nothing new was recorded
    at: datetime


@dataclass(frozen=True)
class Resumed:
    campaign: int
    reason: str | None  # the stop that was lifted; None: the robot was not stopped


def resume_hint(campaign_id: int) -> str:
    return (
        f"resume it when it is safe: `evo0-eval estop --campaign {campaign_id} --resume`, "
        "the console's Resume robot button or POST /api/v1/estop/resume"
    )


def record_stop(
    session, campaign_id: int, reason: str, who: str, source: str, detail: str = ""
) -> Stopped:
    """The stop, inside the caller's session (a face's action or `estop`)."""
    reason = reason.strip()
    if not reason:
        raise UserError("a reason is required to stop the robot", location="--reason")
    held = reads.stop_in_force(session, campaign_id)
    if held is not None:
        return Stopped(campaign_id, held.trial_id, held.reason, True, held.at)
    running = trial_state.running_trial(session, campaign_id)
    trial_id = running.id if running is not None else None
    event = safety_events.record_stop(session, campaign_id, trial_id, who, reason, source, detail)
    return Stopped(campaign_id, trial_id, event.payload["reason"], False, event.at)


def estop(store, campaign_id: int, reason: str, who: str, source: str, detail: str = "") -> Stopped:
    """Stop the robot of `campaign_id` now (see the module docstring)."""
    with store.session() as s:
        _campaign(s, campaign_id)
        return record_stop(s, campaign_id, reason, who, source, detail)


def resume(store, campaign_id: int, who: str) -> Resumed:
    """Lift the stop in force, if any (an `estop_resume` event)."""
    with store.session() as s:
        _campaign(s, campaign_id)
        return resume_in(s, campaign_id, who)


def resume_in(session, campaign_id: int, who: str) -> Resumed:
    held = reads.stop_in_force(session, campaign_id)
    if held is None:
        return Resumed(campaign_id, None)
    safety_events.record_resume(session, campaign_id, who, held.event_id)
    return Resumed(campaign_id, held.reason)


def stop_in_force(store, campaign_id: int) -> reads.Stop | None:
    with store.session() as s:
        return reads.stop_in_force(s, campaign_id)


def _campaign(session, campaign_id: int) -> None:
    from evo0_eval.store.writes import lookups

    lookups.get_campaign(session, campaign_id)  # an unknown campaign is one line
