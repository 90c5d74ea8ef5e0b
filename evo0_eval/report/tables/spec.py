"""Which table a protocol becomes: a task table (paper's Table I) when it has no conditions,
else a condition table (Table II) with the base condition first."""

from __future__ import annotations

from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import Cell, Protocol
from evo0_eval.report.model_layout import Column, TableInfo

BASE_CONDITION = "base"


def base_condition(protocol: Protocol) -> str | None:
    """The undisturbed reference condition: the one named `base`, if declared."""
    return BASE_CONDITION if any(c.id == BASE_CONDITION for c in protocol.conditions) else None


def column(cell: Cell) -> Column:
    score = cell.score
    kind, metrics, max_score = score.kind, score.metrics, score.max_score
    cond, lv = cell.condition, cell.level
    return Column(
        task=cell.task.id,
        condition=cond.id if cond else None,
        level=lv.id if lv else None,
        kind=kind,
        metrics=metrics,
        trials=cell.task.trials,
        task_title=cell.task.title,
        condition_title=cond.title if cond else "",
        level_title=lv.title if lv and cond and cond.levels else "",
        magnitude=lv.magnitude if lv else None,
        unit=lv.unit if lv else None,
        max_score=max_score,
    )


def choose_baseline(protocol: Protocol, baseline: str | None) -> tuple[str, tuple[str, ...]]:
    """(baseline, policies in display order); an unknown --baseline lists what exists."""
    policies = protocol.policies.all
    if baseline is None:
        return protocol.policies.baseline, tuple(policies)
    if baseline not in policies:
        raise UserError(
            f"no policy {baseline!r} in protocol {protocol.name!r}; policies: "
            f"{', '.join(policies)}",
            location="--baseline",
        )
    return baseline, (baseline, *[p for p in policies if p != baseline])


def table_info(
    protocol: Protocol, name: str, campaign_id: int | None, baseline: str | None = None
) -> TableInfo:
    base, policies = choose_baseline(protocol, baseline)
    cols = [column(c) for c in protocol.cells()]
    base_id = base_condition(protocol)
    # Grouped by task (declaration order), then the base condition first, then conditions and
    # levels in declaration order: two tasks under one condition are two blocks, not interleaved
    # rows. The sort is stable, so within a task the protocol's order is kept.
    task_order = {t.id: i for i, t in enumerate(protocol.tasks)}
    cols.sort(key=lambda c: (task_order[c.task], c.condition != base_id))
    kind = "conditions" if protocol.conditions else "tasks"
    title = protocol.description.strip() or protocol.name
    return TableInfo(
        name=name,
        kind=kind,
        title=title,
        protocol=protocol.name,
        campaign_id=campaign_id,
        baseline=base,
        policies=policies,
        labels={p: p for p in policies},
        columns=tuple(cols),
        base_condition=base_id,
        analysis=protocol.analysis.model_dump(mode="json"),
    )


def protocol_summary(protocol: Protocol, sha256: str = "") -> dict:
    """What the HTML report prints about the protocol (all of it is user text)."""
    return {
        "name": protocol.name,
        "version": protocol.version,
        "sha256": sha256,
        "description": protocol.description,
        "policies": {"baseline": protocol.policies.baseline, "compare": protocol.policies.compared},
        "blinding": protocol.blinding,
        "tasks": [
            {
                "id": t.id,
                "title": t.title,
                "instruction": t.instruction,
                "trials": t.trials,
                "score": t.score.kind,
            }
            for t in protocol.tasks
        ],
        "conditions": [
            {
                "id": c.id,
                "title": _worded(c.title, c.instruction),
                "levels": [_worded(lv.title, lv.instruction) for lv in c.levels],
            }
            for c in protocol.conditions
        ],
    }


def _worded(title: str, instruction: str | None) -> str:
    """A level that changes the instruction is named with its words, as written (with
    {instruction} for the task's): the reader of a language-robustness table sees them."""
    return title if instruction is None else f"{title}: “{instruction}”"
