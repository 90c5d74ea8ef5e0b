"""Deviations from the plan, per table: what a reader must know before trusting the numbers.

Built from the store's `DeviationFacts` (invalid trials, audit events, skipped trials) and
the report's own cells (incomplete cells, test doubles). An empty section is said as "None"
by the renderers, never left out, so a clean campaign is visibly clean.
"""

from __future__ import annotations

from evo0_eval.report.model import Deviation, Report
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.store.reads.counts import AuditEvent, DeviationFacts

NONE_TEXT = "None: every planned trial was scored once, valid, under the pinned protocol."


def _where(task: str, condition: str | None, level: str | None) -> str:
    return "/".join(x for x in (task, condition, level if level != condition else None) if x)


def table_deviations(
    report: Report, info: TableInfo, facts: DeviationFacts | None, paired: bool
) -> list[Deviation]:
    out: list[Deviation] = []
    name = info.name
    if facts is None:  # counts only: how many were invalid, per cell
        out += [
            Deviation(
                name,
                "invalid",
                f"{_where(c.task, c.condition, c.level)} {c.policy}: {c.invalid} invalid trial(s)",
                c.invalid,
            )
            for c in report.cells_of(name)
            if c.invalid and _primary(info, c)
        ]
    else:
        out += _invalid(name, facts, paired)
        out += _audit(name, facts)
        if facts.skipped_total:
            cells = sorted({_where(s.task, s.condition, s.level) for s in facts.skipped})
            out.append(
                Deviation(
                    name,
                    "skipped",
                    f"{facts.skipped_total} trial(s) skipped by "
                    f"sequential stopping ({', '.join(cells)})",
                    facts.skipped_total,
                )
            )
    out += _incomplete(report, info, facts)
    doubles = sorted({lab for lab in info.labels.values() if "← scripted:" in lab})
    if doubles:
        out.append(
            Deviation(
                name,
                "test_double",
                "test doubles in the comparison: " + "; ".join(doubles),
                len(doubles),
            )
        )
    return out


def _primary(info: TableInfo, c) -> bool:
    return any(
        col.key == (c.task, c.condition, c.level) and col.primary_metric == c.metric
        for col in info.columns
    )


def _invalid(name: str, facts: DeviationFacts, paired: bool) -> list[Deviation]:
    out = []
    for t in facts.invalid:
        fate = "replaced" if t.replaced else "not replaced (replacement not scored)"
        out.append(
            Deviation(
                name,
                "invalid",
                f"trial {t.trial} ({_where(t.task, t.condition, t.level)}, "
                f"{t.policy}) invalid: {t.reason or 'no reason given'}; {fate}",
                trial=t.trial,
            )
        )
    more = facts.invalid_total - len(facts.invalid)
    if more > 0:
        out.append(Deviation(name, "invalid", f"{more} more invalid trial(s) not listed", more))
    broken = [t for t in facts.invalid if not t.replaced]
    if paired and broken:
        out.append(
            Deviation(
                name,
                "broken_pairs",
                f"{len(broken)} pair(s) broken by invalid "
                "trials without a scored replacement (left out of McNemar)",
                len(broken),
            )
        )
    return out


def _audit(name: str, facts: DeviationFacts) -> list[Deviation]:
    out = []
    for kind in ("amend", "undo"):
        total = facts.event_counts.get(kind, 0)
        if not total:
            continue
        listed = [e for e in facts.events if e.kind == kind]
        detail = "; ".join(
            f"trial {e.trial}" + (f": {e.reason}" if e.reason else "") for e in listed
        )
        word = "amendment(s)" if kind == "amend" else "undo(s)"
        out.append(Deviation(name, kind, f"{total} {word}: {detail}", total))
    for e in facts.events:
        if e.kind == "unblind" and (early := _early_unblinding(e, facts)):
            out.append(
                Deviation(
                    name,
                    "unblind",
                    f"unblinded at {_iso(e.at)}, {early}" + (f": {e.reason}" if e.reason else ""),
                )
            )
    for e in facts.protocol_changes:
        out.append(Deviation(name, "protocol_changed", f"{e.kind} event {e.reason}"))
    return out


def _early_unblinding(event: AuditEvent, facts: DeviationFacts) -> str:
    """Why an unblinding came before the campaign's end ("" if it did not): trials still
    pending now (the unblinding itself is the deviation, whether or not one was scored since),
    or a trial scored after it."""
    if facts.last_scored is None or event.at is None or event.at < facts.last_scored:
        return f"before the campaign's last trial ({_iso(facts.last_scored)})"
    if facts.pending_total:
        return f"with {facts.pending_total} trial(s) still pending"
    return ""


def _incomplete(report: Report, info: TableInfo, facts: DeviationFacts | None) -> list[Deviation]:
    out = []
    # "imported": the file left planned trials out; an export's file holds them all, so
    # its import reads as the campaign it came from (issue 21, item 4)
    imported = facts is not None and facts.imported and not facts.import_complete
    for col in info.columns:
        for policy in info.policies:
            cell = next(
                (
                    c
                    for c in report.cells_of(info.name)
                    if (c.task, c.condition, c.level) == col.key
                    and c.policy == policy
                    and c.metric == col.primary_metric
                ),
                None,
            )
            n = cell.n if cell else 0
            if n < col.trials:
                how = "imported" if imported else "scored"
                out.append(
                    Deviation(
                        info.name,
                        "incomplete",
                        f"{_where(*col.key)} {policy}: {n} of {col.trials} planned trials {how}",
                        col.trials - n,
                    )
                )
    return out


def _iso(t) -> str:
    return t.isoformat(timespec="seconds") if t else "?"
