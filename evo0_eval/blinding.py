"""Structural blinding: the one rule for when a campaign's policies may be shown.

A campaign whose protocol says `blinding: true` is *hidden* while it is unfinished, unless
someone recorded an `unblind` event (`evo0-eval unblind`). Hidden means: codes and arms
only; no policy id, no policy URI, no per-policy results. A finished campaign, one run
without blinding, or one imported from a file (its rows came with their policies) is
revealed. The rule itself is `protocol.disclosure.revealed`, a pure function of those four
facts; `is_revealed` reads them from the database for every view that can show policies
(plan --campaign, status, report, export, the operator service and every console response),
and the report library reads them from its campaign records, so all decide alike.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.protocol.disclosure import hidden_message, revealed, shown_decision
from evo0_eval.protocol.stored import StoredPlan, stored_plan
from evo0_eval.store.reads import blinding_rows
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import lookups

if TYPE_CHECKING:  # `status` reads the pinned plan without pydantic (protocol.stored)
    from evo0_eval.protocol.schema import Protocol

HIDDEN = "[blinded]"


def is_revealed(session: Session, campaign: m.Campaign, protocol: Protocol | None = None) -> bool:
    """True when the campaign's policies may be shown: protocol.disclosure.revealed over the
    stored facts. The pinned protocol (`protocol`, when the caller holds it parsed) and the
    unblind event are read only when they can decide."""
    finished, imported = campaign.finished_at is not None, campaign.backend == "import"
    open_ = not (finished or imported)
    blinding = open_ and _blinding(campaign, protocol)
    return revealed(
        blinding=blinding,
        finished=finished,
        imported=imported,
        unblinded=blinding and blinding_rows.unblind_event(session, campaign.id) is not None,
    )


def _blinding(campaign: m.Campaign, protocol: Protocol | None) -> bool:
    """The pinned protocol's `blinding:`, from the stored plan where that covers it."""
    if protocol is None:
        plan = stored_plan(campaign.protocol_json)
        if plan is not None:
            return plan.blinding
        protocol = lookups.campaign_protocol(campaign)
    return bool(protocol.blinding)


def rebuilt_schedule(session: Session, campaign: m.Campaign) -> list:
    """The campaign's schedule rebuilt from what the database keeps: its protocol, seed,
    secret and arm order. The secret orders a blinded campaign's arms, so this is for
    revealed campaigns only (callers check `is_revealed`)."""
    from evo0_eval.schedule.planner import plan

    return plan(
        lookups.campaign_protocol(campaign),
        campaign.seed,
        campaign.code_secret,
        order=blinding_rows.arm_order(session, campaign.id),
        seed_codes=True,
    )


def reproduction(session: Session, campaign: m.Campaign) -> tuple[int, int]:
    """(planned trials the rebuild gives back exactly, planned trials stored): equal when the
    stored secret reproduces the campaign."""
    fields = blinding_rows.PLANNED_FIELDS
    rebuilt = [tuple(getattr(t, f) for f in fields) for t in rebuilt_schedule(session, campaign)]
    stored = blinding_rows.planned_rows(session, campaign.id)
    same = sum(a == b for a, b in zip(rebuilt, stored)) if len(rebuilt) == len(stored) else 0
    return same, len(stored)


def latest_revealed(session: Session) -> tuple[list[int], list[int]]:
    """What `report` shows by default: (the newest revealed campaign of each protocol, the
    hidden campaigns newer than it that were left out). A blinded campaign that is still
    running (the walkthrough's `run` + `quit`) must not stop every finished one from being
    reported, nor be reported; the caller names the left-out ones (`left_out_message`)."""
    chosen: dict[str, int] = {}
    left: list[int] = []
    for camp in reversed(lookups.all_campaigns(session)):
        if camp.protocol_name in chosen:
            continue
        if is_revealed(session, camp):
            chosen[camp.protocol_name] = camp.id
        else:
            left.append(camp.id)
    return sorted(chosen.values()), sorted(left)


def left_out_message(campaign_ids: list[int]) -> str:
    """One line naming the hidden campaigns a default report left out."""
    ids = ", ".join(map(str, campaign_ids))
    which = "campaign" if len(campaign_ids) == 1 else "campaigns"
    return (
        f"note: left out blinded, unfinished {which} {ids}: reported once finished or "
        f"after `evo0-eval unblind ID`"
    )


def require_revealed(
    session: Session, campaign_ids: Iterable[int], location: str | None = None
) -> None:
    """Refuse, in one line, to show per-policy results of any hidden campaign."""
    for cid in campaign_ids:
        if not is_revealed(session, lookups.get_campaign(session, cid)):
            raise UserError(hidden_message(cid), location=location)


class Redactor:
    """Removes a hidden campaign's policy ids and URIs from free text (notes, reasons, paths),
    whole words only, so `pi0` goes but `pi0x` and ordinary words stay."""

    def __init__(self, names: Iterable[str]):
        words = sorted({n for n in names if n}, key=len, reverse=True)
        self._re = (
            re.compile("|".join(rf"(?<![\w.:/-]){re.escape(w)}(?![\w-])" for w in words))
            if words
            else None
        )

    def __call__(self, text: str | None) -> str | None:
        if not text or self._re is None:
            return text
        return self._re.sub(HIDDEN, text)


def redactor_for(session: Session, campaign: m.Campaign) -> Redactor:
    """Masks `arm_names` of `campaign` in free text, whole words only."""
    return Redactor(arm_names(session, campaign))


def arm_names(session: Session, campaign: m.Campaign) -> set[str]:
    """Every name that could identify an arm of `campaign`: its policy ids and the URIs bound
    to them (sim bindings are stored per trial)."""
    protocol = lookups.campaign_protocol(campaign)
    names = set(protocol.policies.all) | blinding_rows.campaign_bindings(session, campaign.id)
    policies = (protocol.sim or {}).get("policies") or {}
    if isinstance(policies, dict):
        names.update(str(uri) for uri in policies.values())
    return {n for n in names if n}


def mask_anywhere(text: str | None, names: Iterable[str]) -> str | None:
    """`text` with every occurrence of each name masked, inside words too (`videos/pi0_3.mp4`
    -> `videos/[blinded]_3.mp4`), case-insensitively: for what a blind rater is shown, where
    masking too much costs nothing and a path naming an arm would unblind the review."""
    words = sorted({n for n in names if n}, key=len, reverse=True)
    if not text or not words:
        return text
    return re.sub("|".join(map(re.escape, words)), HIDDEN, text, flags=re.IGNORECASE)


def blinded_rows(session: Session, campaign_ids: list[int], rows: Iterable[dict]):
    """(rows, hidden campaign ids): export rows with a hidden campaign's policy and binding
    emptied and policy names masked in its free text; revealed campaigns pass unchanged."""
    masks = {}
    for cid in campaign_ids:
        camp = lookups.get_campaign(session, cid)
        if not is_revealed(session, camp):
            masks[cid] = redactor_for(session, camp)

    def rows_out():
        from evo0_eval.store.reads.execution import METRIC_COLUMNS

        for row in rows:
            mask = masks.get(row["campaign"])
            if mask is not None:
                row = {
                    **row,
                    "policy": "",
                    "binding": None,
                    **{k: mask(row[k]) for k in ("notes", "artifact", "invalid_reason")},
                    **dict.fromkeys(METRIC_COLUMNS),  # latency and duration split the arms
                }
            yield row

    return rows_out(), sorted(masks)


def _cell_decisions(session: Session, campaign_id: int, protocol, pending: dict) -> dict:
    """`stopping.cell_decisions`; for a stored plan (no active rule) without importing the
    stopping rules and their statistics, which `status` would otherwise load for nothing."""
    if isinstance(protocol, StoredPlan):
        from evo0_eval.store.reads.interim import taken_decisions

        return protocol.cell_states(taken_decisions(session, campaign_id), pending)
    from evo0_eval.stopping import cell_decisions

    return cell_decisions(session, campaign_id, protocol, pending)


def status(session: Session, campaign_id: int | None) -> dict:
    """`status --format json` and the console's `/api/v1/status`: the campaign's progress
    plus whether its policies are hidden (one function, so both faces say the same)."""
    from evo0_eval.store.leases.claims import station_rows
    from evo0_eval.store.reads.summary import campaign_status

    data = campaign_status(session, campaign_id, _cell_decisions)
    data["blinded"] = not is_revealed(session, lookups.get_campaign(session, data["campaign"]))
    for cell in data["cells"]:
        if "decision" in cell:
            cell["decision"] = shown_decision(cell["decision"], not data["blinded"])
    data["stations"] = station_rows(session, data["campaign"])  # cells only, never policies
    return data
