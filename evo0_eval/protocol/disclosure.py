"""The one rule for when a campaign's policies may be shown, as a pure function of four
facts, so that every view decides it the same way: `blinding.is_revealed` (the CLI, the
service, every API response) reads the facts from the database, and the report library
(`report.collect.collect_report`) reads them from the campaign records it is given, so a
Python user calling the library meets the same refusal as `evo0-eval report`.

A campaign whose protocol says `blinding: true` is *hidden* while it is unfinished, unless
someone recorded an `unblind` event. A finished campaign, one run without blinding, or one
imported from a file (its rows came with their policies) is revealed.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from evo0_eval.errors import UserError

__all__ = ["hidden_message", "record_revealed", "refuse_hidden", "revealed"]


def revealed(*, blinding: bool, finished: bool, imported: bool, unblinded: bool) -> bool:
    """True when the campaign's policies may be shown (see the module docstring)."""
    return finished or imported or not blinding or unblinded


def hidden_message(campaign_id: int) -> str:
    return (
        f"campaign {campaign_id} is blinded and unfinished: per-policy results are hidden "
        f"until it finishes or `evo0-eval unblind {campaign_id}`"
    )


DIRECTIONS = frozenset({"better", "worse"})


def shown_decision(decision: Any, revealed: bool) -> Any:
    """A stopping decision as a view may show it: while the campaign is hidden its direction
    (better/worse: which policy is winning) is `decided`, so every operator, dashboard and
    export sees only decided / futile / continue / not_resolved until the campaign finishes
    or is unblinded. Every view (status, API, dashboard, terminal line, events export) calls
    this (`blinding` and `stopping` re-export it), so the rule lives here once, below the
    views, beside `revealed`."""
    if revealed or decision not in DIRECTIONS:
        return decision
    return "decided"


def record_revealed(record: Any) -> bool:
    """`revealed` over a report's campaign record (its pinned protocol, finish time, backend
    and whether an `unblind` event was recorded)."""
    return revealed(
        blinding=bool(record.protocol.blinding),
        finished=record.finished_at is not None,
        imported=record.backend == "import",
        unblinded=bool(getattr(record, "unblinded", False)),
    )


def refuse_hidden(records: Iterable[Any], location: str | None = None) -> None:
    """Refuse, in one line, to show per-policy results of any hidden campaign."""
    for record in records:
        if not record_revealed(record):
            raise UserError(hidden_message(record.id), location=location)
