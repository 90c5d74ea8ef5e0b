"""From the store to a `Report`: pick campaigns, aggregate in SQL, build the statistics."""

from __future__ import annotations

import threading
from collections import Counter
from datetime import datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval import __version__
from evo0_eval.report.aggregate import Aggregates, aggregate, artifacts, by_campaign
from evo0_eval.report.build import DOUBLE_PREFIX, Part, build_report
from evo0_eval.report.model import LatencyRow, Report
from evo0_eval.report.spec import protocol_summary, table_info
from evo0_eval.store import models as m
from evo0_eval.store import repo


ARTIFACT_LINKS = 500


def resolve_campaigns(session: Session, ids: list[int] | None) -> list[m.Campaign]:
    """The named campaigns, or the latest campaign of each protocol."""
    if ids:
        return [repo.get_campaign(session, i) for i in dict.fromkeys(ids)]
    return repo.latest_campaigns(session)


def table_names(campaigns: list[m.Campaign]) -> dict[int, str]:
    """A table is named after its protocol; two campaigns of one protocol get `name#id`."""
    seen = Counter(c.protocol_name for c in campaigns)
    return {c.id: c.protocol_name if seen[c.protocol_name] == 1 else f"{c.protocol_name}#{c.id}"
            for c in campaigns}


def collect_report(session: Session, campaigns: list[m.Campaign], *, baseline: str | None,
                   rng: Any, with_artifacts: bool = False) -> Report:
    names = table_names(campaigns)
    protocols = {c.id: repo.campaign_protocol(c) for c in campaigns}
    infos = {c.id: table_info(protocols[c.id], names[c.id], c.id, baseline) for c in campaigns}
    has_stages = any(col.kind == "stages" for i in infos.values() for col in i.columns)
    preload = _preload_statistics()
    agg = aggregate(session, [c.id for c in campaigns], stages=has_stages,
                    paired={cid: (i.baseline, list(i.policies[1:])) for cid, i in infos.items()})
    preload.join()
    counts = by_campaign(agg)
    parts = [Part(info=infos[c.id], counts=counts.get(c.id, {}),
                  pairs={k[1:]: v for k, v in agg.pairs.items() if k[0] == c.id},
                  paired_skipped=c.id in agg.paired_skipped) for c in campaigns]
    report = build_report(parts, rng=rng)
    report.provenance = provenance(campaigns, agg)
    report.protocols = [protocol_summary(protocols[c.id], c.protocol_sha256) for c in campaigns]
    if with_artifacts and campaigns:
        report.artifacts = artifacts(session, [c.id for c in campaigns], limit=ARTIFACT_LINKS)
        if len(report.artifacts) == ARTIFACT_LINKS:
            report.notes.append(f"only the first {ARTIFACT_LINKS} trial videos are linked")
    report.latency = latency_rows(session, _model_bound(agg), names,
                                  {cid: i.labels for cid, i in infos.items()})
    report.notes += [f"{r.table}: {r.label} latency over {r.calls} calls: p50 {r.p50_ms:.1f} ms, "
                     f"p95 {r.p95_ms:.1f} ms" for r in report.latency]
    if not campaigns:
        report.notes.append("no campaigns in this database")
    for info in report.tables:
        if info.done == 0:
            report.notes.append(f"{info.name}: campaign {info.campaign_id} has no scored trials yet")
    return report


def _preload_statistics() -> threading.Thread:
    """Import scipy and statsmodels (a second or more) while SQLite scans the trials: the
    sqlite3 module releases the GIL during a query, so the two overlap."""
    def load() -> None:
        import scipy.integrate  # noqa: F401
        import scipy.stats  # noqa: F401
        import statsmodels.stats.contingency_tables  # noqa: F401
        import statsmodels.stats.multitest  # noqa: F401
        import statsmodels.stats.proportion  # noqa: F401

    thread = threading.Thread(target=load, name="preload-statistics", daemon=True)
    thread.start()
    return thread


def _model_bound(agg: Aggregates) -> list[int]:
    """Campaigns with a trial bound to a real policy (remote or torch), from the aggregate."""
    return sorted({cid for (cid, *_rest), cell in agg.cells.items()
                   if any(not b.startswith(DOUBLE_PREFIX) for b in cell.bindings)})


def latency_rows(session: Session, campaign_ids: list[int], names: dict[int, str],
                 labels: dict[int, dict[str, str]]) -> list[LatencyRow]:
    """p50/p95 over every recorded policy call; only remote and torch policies record them,
    so scripted, operator and imported campaigns never reach the query."""
    if not campaign_ids:
        return []
    import numpy as np

    rows = session.execute(
        select(m.Trial.campaign_id, m.Trial.policy, m.Outcome.extra)
        .join(m.Outcome, m.Trial.outcome_id == m.Outcome.id)
        .where(m.Trial.campaign_id.in_(campaign_ids),
               m.Trial.binding.is_not(None), ~m.Trial.binding.startswith(DOUBLE_PREFIX))).all()
    calls: dict[tuple[int, str], list[float]] = {}
    for cid, policy, extra in rows:
        calls.setdefault((cid, policy), []).extend((extra or {}).get("latency_ms", []))
    out = []
    for (cid, policy), values in sorted(calls.items()):
        if values:
            p50, p95 = np.percentile(values, [50, 95])
            out.append(LatencyRow(names[cid], policy, labels[cid].get(policy, policy),
                                  len(values), float(p50), float(p95)))
    return out


def provenance(campaigns: list[m.Campaign], agg: Aggregates) -> dict[str, Any]:
    rows = []
    for c in campaigns:
        span = agg.spans[c.id]
        bindings: dict[str, set[str]] = {}
        for (cid, *_rest, policy), cell in agg.cells.items():
            if cid == c.id and cell.bindings:
                bindings.setdefault(policy, set()).update(cell.bindings)
        rows.append({
            "campaign_id": c.id, "name": c.protocol_name, "version": c.protocol_version,
            "sha256": c.protocol_sha256, "app_version": c.app_version, "backend": c.backend,
            "seed": c.seed, "path": c.protocol_path, "created_at": _iso(c.created_at),
            "finished_at": _iso(c.finished_at), "first_trial_at": _iso(span.first),
            "last_trial_at": _iso(span.last), "operators": sorted(span.operators),
            "bindings": {p: sorted(b) for p, b in sorted(bindings.items())},
            "trials": {"done": span.done, "invalid": span.invalid, "pending": span.pending},
        })
    firsts = [agg.spans[c.id].first for c in campaigns if agg.spans[c.id].first]
    lasts = [agg.spans[c.id].last for c in campaigns if agg.spans[c.id].last]
    return {
        "app_version": __version__,
        "campaign_ids": [c.id for c in campaigns],
        "protocols": rows,
        "time_span": {"start": _iso(min(firsts)) if firsts else None,
                      "end": _iso(max(lasts)) if lasts else None},
        "operators": sorted({o for c in campaigns for o in agg.spans[c.id].operators}),
    }


def _iso(t: datetime | None) -> str | None:
    return t.isoformat(timespec="seconds") if t else None

