"""The report's "duration" table: per cell and policy, how its scored trials ran — rollout
duration, policy calls, latency p50/p95 and safety clamps (store.reads.execution gathers
each trial's record; stats.execution summarises a cell's). Only reports show it, and a
report of a blinded, unfinished campaign is refused (`collect_report`): per-trial latency
and duration are an arm's fingerprint."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from evo0_eval.report.jsonable import clean
from evo0_eval.stats.execution import ExecutionSummary, summarize


@dataclass(frozen=True)
class DurationRow:
    """One cell and policy and its trials' summary (stats.execution: `trials` scored
    trials; None where no trial measured a figure)."""

    table: str
    task: str
    condition: str | None
    level: str | None
    policy: str
    label: str
    summary: ExecutionSummary

    def to_dict(self) -> dict[str, Any]:
        """Flat: the identity, then the summary's figures (the JSON and CSV columns)."""
        head = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "summary"}
        return clean({**head, **asdict(self.summary)})


def duration_rows(source, campaigns, names: dict[int, str], infos) -> list[DurationRow]:
    """Rows in each protocol's cell order, then its policy order; none without records."""
    if not campaigns or not hasattr(source, "cell_metrics"):
        return []
    by_id = {c.id: c for c in campaigns}
    rows = []
    for cell in source.cell_metrics(sorted(by_id)):
        protocol = by_id[cell.campaign_id].protocol
        labels = infos[cell.campaign_id].labels
        rows.append(
            (
                _order(protocol, cell),
                DurationRow(
                    names[cell.campaign_id],
                    cell.task,
                    cell.condition,
                    cell.level,
                    cell.policy,
                    labels.get(cell.policy, cell.policy),
                    summarize(cell.trials),
                ),
            )
        )
    return [row for _, row in sorted(rows, key=lambda kv: kv[0])]


def _order(protocol, cell) -> tuple:
    keys = [c.key for c in protocol.cells()]
    key = (cell.task, cell.condition, cell.level)
    policies = protocol.policies.all
    return (
        cell.campaign_id,
        keys.index(key) if key in keys else len(keys),
        policies.index(cell.policy) if cell.policy in policies else len(policies),
        cell.policy,
    )


DURATION_COLUMNS = (  # the report's durations CSV: DurationRow.to_dict's keys
    *(f.name for f in fields(DurationRow) if f.name != "summary"),
    *(f.name for f in fields(ExecutionSummary)),
)


def add_servers(provenance: dict, source) -> None:
    """Each campaign's provenance row gets `servers`: every distinct metadata fingerprint
    its policies' servers showed (policy, fingerprint, checkpoint, whether it was a change
    and allowed), from the `identity` events. Reports exist only once a campaign is
    revealed, so this is the first place a fingerprint is shown."""
    rows = provenance.get("protocols", [])
    if not rows or not hasattr(source, "identities"):
        return
    seen = source.identities([row["campaign_id"] for row in rows])
    for row in rows:
        servers: dict[tuple[str, str], dict[str, Any]] = {}
        for x in seen.get(row["campaign_id"], []):
            servers.setdefault(
                (x.policy, x.fingerprint),
                {
                    "policy": x.policy,
                    "fingerprint": x.fingerprint,
                    "checkpoint": x.checkpoint,
                    "changed": x.changed,
                    "allowed": x.allowed,
                    "first_seen": x.at.isoformat(timespec="seconds"),
                },
            )
        if servers:
            row["servers"] = list(servers.values())
