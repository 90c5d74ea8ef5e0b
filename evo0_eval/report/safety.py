"""The report's safety rows: per table, cell and policy, how often the router's `safety:`
limits had to act (store.reads.safety.cell_counts: clamped and held chunks, stops, each kind
of violation), over every trial with a record, invalid ones included (a stop invalidates its
trial, and it still counts against the policy that caused it).

A policy that needed clamping is shown, never silently fixed: each cell and policy whose
trials needed the limits gets a note line; a campaign whose limits never acted says so in
one line. Reports of blinded, unfinished campaigns are refused before this runs
(protocol.disclosure), so the per-policy counts appear only once a campaign is revealed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from evo0_eval.report.jsonable import clean


@dataclass(frozen=True)
class SafetyRow:
    table: str
    task: str
    condition: str | None
    level: str | None
    policy: str
    label: str
    trials: int  # trials with a safety record
    touched: int  # of them, trials with a clamp, a hold or a stop
    chunks: int
    clamped: int
    held: int
    stopped: int
    violations: tuple[tuple[str, int], ...]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["violations"] = dict(self.violations)
        return clean(d)

    @property
    def cell(self) -> str:
        return "/".join(k for k in (self.task, self.condition, self.level) if k)


def safety_rows(
    source: Any, campaigns: list, names: dict[int, str], infos: dict
) -> list[SafetyRow]:
    """One row per campaign cell and policy with a safety record (campaigns whose protocol
    has a `safety:` block), in the table's policy order."""
    ids = [c.id for c in campaigns if getattr(c.protocol, "safety", None) is not None]
    if not ids or not hasattr(source, "safety_cells"):
        return []
    rows = []
    for cell in source.safety_cells(ids):
        info = infos[cell.campaign_id]
        rows.append(
            SafetyRow(
                names[cell.campaign_id],
                cell.task,
                cell.condition,
                cell.level,
                cell.policy,
                info.labels.get(cell.policy, cell.policy),
                cell.trials,
                cell.touched,
                cell.chunks,
                cell.clamped,
                cell.held,
                cell.stopped,
                cell.violations,
            )
        )
    order = {p: i for info in infos.values() for i, p in enumerate(info.policies)}
    return sorted(rows, key=lambda r: (r.table, r.cell, order.get(r.policy, len(order))))


def safety_notes(rows: list[SafetyRow], campaigns: list, names: dict[int, str]) -> list[str]:
    """A line per cell and policy whose trials needed the limits; one per campaign with
    limits that never had to act."""
    notes = []
    for r in rows:
        if not r.touched:
            continue
        kinds = ", ".join(f"{kind} {n}" for kind, n in r.violations)
        notes.append(
            f"{r.table}: {r.cell}, {r.label}: the safety limits acted in {r.touched} of "
            f"{r.trials} trials ({r.clamped} of {r.chunks} chunks clamped, {r.held} held, "
            f"{r.stopped} stop{'s' if r.stopped != 1 else ''}"
            + (f"; violations: {kinds}" if kinds else "")
            + ")"
        )
    acted = {r.table for r in rows if r.touched}
    for c in campaigns:
        if getattr(c.protocol, "safety", None) is None or names[c.id] in acted:
            continue
        checked = sum(r.chunks for r in rows if r.table == names[c.id])
        notes.append(
            f"{names[c.id]}: the safety limits never had to act ({checked} chunks checked)"
        )
    return notes
