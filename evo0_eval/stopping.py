"""Sequential stopping in a running campaign: what the operator service (`evo0_eval.service`)
settles after each write that changes an outcome, for every face (and once when a run
starts, to settle a decision a crash left unwritten).

A *unit* is what one decision covers: a cell (`scope: cell`) or every cell together
(`scope: primary`). Within a unit each compared policy is one comparison against the
baseline; its pairs are the cell's pair blocks where both trials are scored (an invalid
trial never counts; its replacement keeps the pair number, so the pair completes when the
replacement is scored), ordered by when they completed. The decision is a pure function of
those stored pairs — `stats.sequential` replays the rule over them — so a run killed
between the deciding outcome and the skip writes reaches the same decision on resume.
`settle` recomputes it after every write that changes an outcome and makes the stored
decisions equal it (`store.reads.interim.rewrite_decisions`): remaining trials of a decided
unit become `skipped`, and a decision an undo or amend took away is withdrawn.
Family-wise error: with `scope: cell` every comparison is tested at alpha / m (Bonferroni
over the m comparisons under a stopping rule), with `scope: primary` at alpha / (compared
policies).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from evo0_eval.protocol.disclosure import shown_decision
from evo0_eval.protocol.stored import StoredPlan, cell_states
from evo0_eval.stats.units import (
    Key,
    State,
    Unit,
    comparison_pairs,
    decision_units,
    replay,
    same_decision,
)

if TYPE_CHECKING:  # read by attribute; `status` imports this module without pydantic
    from evo0_eval.protocol.schema import Protocol


def units(protocol: Protocol) -> list[Unit]:
    """The protocol's decision units, each with its rule, n_max and adjusted alpha."""
    return decision_units(protocol)


def states(
    session: Session, campaign_id: int, protocol: Protocol, only: Unit | None = None
) -> list[State]:
    from evo0_eval.store.reads import interim

    wanted = [u for u in units(protocol) if u.active and (only is None or u.name == only.name)]
    if not wanted:
        return []
    rows = interim.scored_trials(session, campaign_id, stages=any(u.needs_stages for u in wanted))
    base = protocol.policies.baseline
    out = []
    for unit in wanted:
        for policy in protocol.policies.compare:
            pairs = comparison_pairs(rows, unit, base, policy)
            out.append(State(unit, policy, replay(unit, pairs), tuple(pairs)))
    return out


def settle(
    session: Session,
    campaign_id: int,
    protocol: Protocol,
    *,
    operator: str,
    lease=None,
    touched: tuple[Key, int] | None = None,
    cell: Key | None = None,
) -> list[str]:
    """Recompute the stopping state of every active unit (or only the one holding `cell`, or
    `touched` = (cell, pair), the pair just scored) from the stored current outcomes, and make
    the stored decisions equal it. Every write that changes an outcome (record, undo, amend,
    invalid, import) calls this, so a decision is a pure function of what is stored: one that
    no longer holds (its deciding trial undone or amended) is withdrawn and its skipped trials
    are pending again in their planned order; one that still holds stays; a new one is taken.
    Returns the lines to show: one per comparison whose pair `touched` completed, plus one
    per decision newly written or withdrawn."""
    from evo0_eval.store.reads import interim

    focus = touched[0] if touched is not None else cell
    scope = [u for u in units(protocol) if u.active and (focus is None or focus in u.cells)]
    if not scope:
        return []
    standing = {
        (d.get("unit"), d.get("policy")): d for d in interim.decisions(session, campaign_id)
    }
    rows = interim.scored_trials(session, campaign_id, stages=any(u.needs_stages for u in scope))
    base = protocol.policies.baseline
    lines: list[str] = []
    withdraw: list[dict] = []
    decide: list[dict] = []
    stopped: dict[str, dict[str, dict]] = {}  # unit -> policy -> its (recomputed) payload
    for unit in scope:
        for policy in protocol.policies.compare:
            pairs = comparison_pairs(rows, unit, base, policy)
            st = State(unit, policy, replay(unit, pairs), tuple(pairs))
            old = standing.get((unit.name, policy))
            now = st.payload(base) if st.look.stopped else None
            if old is not None and (now is None or not _same_decision(old, now)):
                withdraw.append(old)
                lines.append(_withdrawn_line(old, policy, protocol))
            if now is not None:
                stopped.setdefault(unit.name, {})[policy] = now
                if old is None or not _same_decision(old, now):
                    decide.append(now)
                    lines.append(_line(st, protocol))
            elif touched is not None and any(p[0] == touched for p in pairs):
                lines.append(_line(st, protocol))
    skip, reopen = _skips(session, campaign_id, scope, protocol, stopped)
    if withdraw or decide or skip or reopen:
        interim.rewrite_decisions(
            session,
            campaign_id,
            withdraw=withdraw,
            decide=decide,
            skip=skip,
            reopen=reopen,
            operator=operator,
            lease=lease,
        )
    return lines


def _same_decision(old: dict, new: dict) -> bool:
    return same_decision(old, new)


def _skips(
    session: Session,
    campaign_id: int,
    scope: list[Unit],
    protocol: Protocol,
    stopped: dict[str, dict[str, dict]],
) -> tuple[dict[int, dict], dict[int, dict]]:
    """(pending trials to skip -> note, skipped trials to reopen -> note) in the units of
    `scope`, so the skipped trials are exactly those the standing decisions stop."""
    from evo0_eval.store.reads import interim

    pending = interim.open_trials(session, campaign_id)
    held = [
        (tid, cell, pol, None) for tid, _, cell, pol in interim.skipped_trials(session, campaign_id)
    ]
    skip: dict[int, dict] = {}
    reopen: dict[int, dict] = {}
    for unit in scope:
        by_policy = stopped.get(unit.name, {})
        want = set(_to_skip(pending + held, unit, protocol, set(by_policy)))
        for tid, _, policy, _ in pending:
            if tid in want:
                d = by_policy.get(policy) or next(iter(by_policy.values()))
                skip[tid] = {
                    k: d.get(k)
                    for k in ("unit", "policy", "rule", "statistic", "pairs", "decision")
                }
        for tid, cell, _, _ in held:
            if cell in unit.cells and tid not in want:
                reopen[tid] = {"unit": unit.name, "reason": "its decision was withdrawn"}
    return skip, reopen


def _withdrawn_line(old: dict, policy: str, protocol: Protocol) -> str:
    prefix = (
        ""
        if len(protocol.policies.compare) == 1
        else (f"comparison {protocol.policies.compare.index(policy) + 1}: ")
    )
    was = shown_decision(old.get("decision"), revealed=not protocol.blinding)
    return (
        f"{prefix}decision withdrawn (was {was or 'decided'} after {old.get('pairs')} "
        f"pairs): the stored outcomes no longer reach it; its skipped trials are pending"
    )


def _to_skip(pending, unit: Unit, protocol: Protocol, stopped: set[str]) -> list[int]:
    """Pending trials of the unit no open comparison needs: the stopped policies' trials,
    and the baseline's once every compared policy of the unit has stopped."""
    all_stopped = stopped >= set(protocol.policies.compare)
    cells = set(unit.cells)
    return [
        tid
        for tid, cell, policy, _ in pending
        if cell in cells
        and (policy in stopped or (policy == protocol.policies.baseline and all_stopped))
    ]


def _line(st: State, protocol: Protocol) -> str:
    lk, unit = st.look, st.unit
    prefix = (
        ""
        if len(protocol.policies.compare) == 1
        else (f"comparison {protocol.policies.compare.index(st.policy) + 1}: ")
    )
    what = "the campaign stops" if unit.name == "primary" else "the cell stops"
    if lk.state == "continue":
        return f"{prefix}continue (pair {lk.pairs}/{unit.n_max})"
    if lk.state == "futile":
        return f"{prefix}FUTILE: cannot be decided by {unit.n_max} pairs, {what}"
    if lk.state == "n_max":
        return f"{prefix}n_max reached: not resolved"
    label = "better" if lk.direction > 0 else "worse"
    if shown_decision(label, revealed=not protocol.blinding) != label:  # blinded: no direction
        return f"{prefix}DECIDED after {lk.pairs} pairs: {what}"
    better = st.policy if lk.direction > 0 else protocol.policies.baseline
    return f"{prefix}DECIDED after {lk.pairs} pairs: {better} is better; {what}"


def cell_decisions(
    session: Session,
    campaign_id: int,
    protocol: Protocol | StoredPlan,
    pending: dict[Key, int],
) -> dict[Key, str]:
    """Per cell: continue|better|worse|futile|not_resolved|complete, for `status`. Given the
    stored plan of a protocol without an active rule (`protocol.stored`), each cell is its
    own unit, as `units` makes it, without parsing the protocol."""
    from evo0_eval.store.reads import interim

    taken = interim.taken_decisions(session, campaign_id)  # the stored payloads (plain JSON)
    if isinstance(protocol, StoredPlan):
        return protocol.cell_states(taken, pending)
    groups = [(u.name, u.cells) for u in units(protocol)]
    return cell_states(groups, tuple(protocol.policies.compare), taken, pending)
