"""A pinned protocol read as the plain JSON it was stored as, for the readers that need only
its plan: the cells with their planned trials, the compared policies, whether it is blinded
and whether any stopping rule is active (`status`, `is_revealed`).

The stored text is the validated protocol's canonical dump (`LoadedProtocol.canonical_json`),
so reading its plan needs no second validation, and no pydantic: `status` starts without it.
Anything this reader does not cover (sweeps, which expand the policies; an active stopping
rule, whose units the validated model gives; another format version; a text that does not
have the dumped shape) returns None, and the caller parses the protocol as before
(`lookups.campaign_protocol`), so the answer is the same either way (tests compare the two on
every shipped protocol)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from evo0_eval.protocol.cellkey import CellKey
from evo0_eval.protocol.stopping_rules import stopping_rule

FORMAT_VERSION = 1  # the one protocol format this reader knows (`schema.SCHEMA_VERSION`)


@dataclass(frozen=True)
class StoredPlan:
    """What a plan reader needs of a protocol. `cells` is (key, planned trials) in the
    protocol's cell order; `stopping` says whether any rule is active."""

    cells: tuple[tuple[CellKey, int], ...]
    compare: tuple[str, ...]
    blinding: bool
    stopping: bool

    def decision_groups(self) -> list[tuple[str, tuple[CellKey, ...]]]:
        """The decision units of a protocol without an active rule: one per cell."""
        return [("/".join(k for k in key if k), (key,)) for key, _ in self.cells]

    def cell_states(self, taken: Mapping[Any, Any], pending: Mapping[Any, int]) -> dict[Any, str]:
        """`cell_states` over this plan's one-cell units (`stopping.cell_decisions`)."""
        return cell_states(self.decision_groups(), self.compare, taken, pending)


def cell_states(
    groups: Sequence[tuple[str, Sequence[Any]]],
    compare: Sequence[str],
    taken: Mapping[Any, Any],
    pending: Mapping[Any, int],
) -> dict[Any, str]:
    """Per cell, what `status` shows of its stopping: the decision stored for every compared
    policy of its unit (`taken`, keyed by (unit name, policy)), `complete` when they differ
    or nothing is pending, else `continue`. Pure, so `status` of a protocol without a rule
    needs neither the protocol's model nor the statistics."""
    out: dict[Any, Any] = {}
    for name, cells in groups:
        for cell in cells:
            per = [taken.get((name, p)) for p in compare]
            if all(v is not None for v in per):
                out[cell] = per[0] if len(set(per)) == 1 else "complete"
            else:
                out[cell] = "complete" if not pending.get(cell) else "continue"
    return out


def stored_plan(text: str) -> StoredPlan | None:
    """The plan of a pinned protocol's JSON, or None where this reader does not cover it."""
    try:
        doc = json.loads(text)
        return _plan(doc) if isinstance(doc, dict) else None
    except (ValueError, TypeError, KeyError, AttributeError):
        return None


def _plan(doc: dict[str, Any]) -> StoredPlan | None:
    if doc.get("schema_version", FORMAT_VERSION) != FORMAT_VERSION or doc.get("sweeps"):
        return None
    policies = doc["policies"]
    compare = tuple(str(p) for p in policies["compare"])
    npol = 1 + len(compare)
    tasks = [(str(t["id"]), int(t["trials"]), t.get("stopping")) for t in doc["tasks"]]
    rules = [doc.get("stopping"), *(s for _, _, s in tasks)]
    stopping = any(r is not None and stopping_rule(r.get("rule", "none")).active for r in rules)
    conditions = doc.get("conditions") or []
    if not conditions:
        cells = [(CellKey(tid, None, None), n * npol) for tid, n, _ in tasks]
    else:
        cells = []
        for c in conditions:
            levels = [str(lv["id"]) for lv in c.get("levels") or []] or [str(c["id"])]
            chosen = c.get("tasks")
            for level in levels:
                for tid, n, _ in tasks:
                    if chosen is None or tid in chosen:
                        cells.append((CellKey(tid, str(c["id"]), level), n * npol))
    return StoredPlan(tuple(cells), compare, bool(doc.get("blinding", True)), stopping)


def plan_of(protocol: Any) -> StoredPlan:
    """The same plan from a validated `Protocol` (read by attribute)."""
    npol = len(protocol.policies.all)
    return StoredPlan(
        tuple((c.key, c.task.trials * npol) for c in protocol.cells()),
        tuple(protocol.policies.compare),
        bool(protocol.blinding),
        any(protocol.stopping_for(c.task).active for c in protocol.cells()),
    )
