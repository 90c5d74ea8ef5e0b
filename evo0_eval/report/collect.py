"""From the store's counts to a `Report`: lay out each campaign's table, ask the store for
the counts it needs, build the statistics.

The store is reached only through a `ReportSource` (in practice `store.reads.queries.ReportQueries`
bound to an open session), whose answers are frozen counts: nothing here holds a session,
runs SQL or starts a thread.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import replace
from datetime import datetime
from typing import Any, Protocol

from evo0_eval import __version__
from evo0_eval.protocol.disclosure import refuse_hidden
from evo0_eval.protocol.schemes import is_test_double
from evo0_eval.report.durations import add_servers, duration_rows
from evo0_eval.report.model import Report
from evo0_eval.report.model_descriptive import LatencyRow, TagRow
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.raters import agreement, coverage_notes, primary_counts, rated_campaigns
from evo0_eval.report.safety import safety_notes, safety_rows
from evo0_eval.report.tables.build import DOUBLE_PREFIX, Part, build_report
from evo0_eval.report.tables.comparisons import policy_pairs
from evo0_eval.report.tables.sequential import stopping_results
from evo0_eval.report.tables.spec import choose_baseline, protocol_summary, table_info
from evo0_eval.report.tables.streams import bootstrap_seed
from evo0_eval.store.reads.counts import (
    Aggregates,
    Artifact,
    CampaignRecord,
    DeviationFacts,
    PolicyCalls,
)

BOOTSTRAP_RESAMPLES = 2000

UNCHANGED_MAX_TRIALS = (
    100_000  # as store.reads.report_counts.PAIRED_MAX_TRIALS: above it, no trial-for-trial check
)

ARTIFACT_LINKS = 500


class ReportSource(Protocol):
    """The reads a report makes (see `store.reads.queries.ReportQueries`)."""

    def counts(
        self,
        campaign_ids: list[int],
        *,
        stages: bool = True,
        paired: Mapping[int, tuple[str, list[str]] | list[tuple[str, str]]] | None = None,
    ) -> Aggregates: ...

    def artifacts(self, campaign_ids: list[int], limit: int) -> list[Artifact]: ...

    def latency_calls(self, campaign_ids: list[int], double_prefix: str) -> list[PolicyCalls]: ...

    def block_outcomes(self, campaign_id: int) -> list[tuple]: ...

    def unchanged_cells(self, campaign_id: int, base_condition: str) -> list[tuple]: ...

    def deviations(self, campaign_ids: list[int]) -> dict[int, DeviationFacts]: ...


def table_names(campaigns: list[CampaignRecord]) -> dict[int, str]:
    """A table is named after its protocol; two campaigns of one protocol get `name#id`."""
    seen = Counter(c.protocol_name for c in campaigns)
    return {
        c.id: c.protocol_name if seen[c.protocol_name] == 1 else f"{c.protocol_name}#{c.id}"
        for c in campaigns
    }


def collect_report(
    source: ReportSource,
    campaigns: list[CampaignRecord],
    *,
    baseline: str | None,
    rng: Any,
    with_artifacts: bool = False,
) -> Report:
    """The report of `campaigns`. A blinded, unfinished campaign is refused in one line, as
    `evo0-eval report` refuses it (protocol.disclosure: the one rule), so the library never
    shows per-policy results the CLI would hide."""
    refuse_hidden(campaigns, location="report")
    names = table_names(campaigns)
    ids = [c.id for c in campaigns]
    infos = {c.id: _info(c, names[c.id], baseline) for c in campaigns}
    has_stages = any(col.per_stage for i in infos.values() for col in i.columns)
    facts = source.deviations(ids) if ids else {}
    unpaired = {c.id: _unpaired_reason(c, facts.get(c.id)) for c in campaigns}
    paired = {cid: policy_pairs(i) for cid, i in infos.items() if not unpaired[cid]}
    agg = source.counts(ids, stages=has_stages, paired=paired)
    rated = rated_campaigns(campaigns)  # analysis.primary_rater: a rater's scores, not the run's
    agg, coverage = primary_counts(source, rated, agg, stages=has_stages, paired=paired)
    decisions, withdrawals = stopping_results(source, campaigns)
    parts = [
        Part(
            info=infos[c.id],
            counts=agg.of_campaign(c.id),
            pairs=agg.pairs_of(c.id),
            paired_skipped=c.id in agg.paired_skipped,
            seed=c.seed,
            blocks=None if c.id in rated else _blocks(source, c, agg, unpaired[c.id]),
            sweeps=tuple(c.protocol.sweeps),
            unpaired_reason=unpaired[c.id],
            correlated=_correlated(c),
            facts=facts.get(c.id),
            patterns={} if c.id in rated else _patterns(source, c.id, infos[c.id], paired, agg),
            decisions=tuple(decisions.get(c.id, ())),
            withdrawals=tuple(withdrawals.get(c.id, ())),
        )
        for c in campaigns
    ]
    report = build_report(parts, rng=rng)
    report.provenance = provenance(campaigns, agg)
    report.provenance["statistics"] = statistics_provenance(rng)

    report.protocols = [protocol_summary(c.protocol, c.protocol_sha256) for c in campaigns]
    if with_artifacts and campaigns:
        report.artifacts = source.artifacts(ids, limit=ARTIFACT_LINKS)
        if len(report.artifacts) == ARTIFACT_LINKS:
            report.notes.append(f"only the first {ARTIFACT_LINKS} trial videos are linked")
    calls = source.latency_calls(_model_bound(agg), DOUBLE_PREFIX) if ids else []
    report.latency = latency_rows(calls, names, {cid: i.labels for cid, i in infos.items()})
    report.durations = duration_rows(source, campaigns, names, infos)  # report.durations
    add_servers(report.provenance, source)  # the servers' fingerprints, once revealed
    report.notes += [
        f"{r.table}: {r.label} latency over {r.calls} calls: "
        f"p50 {r.p50_ms:.1f} ms, p95 {r.p95_ms:.1f} ms"
        for r in report.latency
    ]
    report.tags = tag_rows(agg, ids, infos)
    report.safety = safety_rows(source, campaigns, names, infos)  # clamps, holds, stops
    report.notes += safety_notes(report.safety, campaigns, names)
    if hasattr(source, "station_outcomes"):
        from evo0_eval.report.stations import station_notes

        report.notes += station_notes(source, [c for c in campaigns if c.id not in rated], infos)
    report.notes += unchanged_notes(
        source,
        [
            i
            for cid, i in infos.items()
            if agg.spans[cid].done <= UNCHANGED_MAX_TRIALS and cid not in rated
        ],
    )
    report.notes += coverage_notes(coverage, names)
    report.agreement, report.disagreements = agreement(source, campaigns, names)
    if not campaigns:
        report.notes.append("no campaigns in this database")
    for info in report.tables:
        if info.done == 0:
            report.notes.append(
                f"{info.name}: campaign {info.campaign_id} has no scored trials yet"
            )
    return report


def _info(camp: CampaignRecord, name: str, baseline: str | None) -> TableInfo:
    """The protocol's table: its own baseline, always. `--baseline X` adds an exploratory
    view vs X (checked against the protocol's policies), never a new PRIMARY comparison."""
    info = table_info(camp.protocol, name, camp.id)
    if baseline is None:
        return info
    chosen, _ = choose_baseline(camp.protocol, baseline)
    return replace(info, exploratory_baseline=chosen if chosen != info.baseline else None)


def tag_rows(agg: Aggregates, ids: list[int], infos: dict) -> list[TagRow]:
    """The failure-tag breakdown per table and policy, in table order and the table's
    policy order (baseline first); within a policy, the store's order (most frequent first).
    The counts come with the cell counts (one scan of the trials)."""
    if not ids:
        return []
    order = {cid: i for i, cid in enumerate(ids)}

    def rank(row: tuple) -> tuple:
        policies = list(infos[row[0]].policies)
        return (
            order[row[0]],
            policies.index(row[1]) if row[1] in policies else len(policies),
            row[1],
        )

    return [
        TagRow(
            infos[cid].name, policy, infos[cid].labels.get(policy, policy), tag, count, failed, n
        )
        for cid, policy, tag, count, failed, n in sorted(agg.failure_tags, key=rank)
    ]


def _blocks(
    source: ReportSource, c: CampaignRecord, agg: Aggregates, unpaired: str
) -> list[tuple] | None:
    """Per-initial-condition outcomes when the protocol asks for all-pairs comparisons (and
    the campaign is small enough for the paired reads, and its pairs are real)."""
    if c.protocol.analysis.comparisons != "all-pairs" or c.id in agg.paired_skipped or unpaired:
        return None
    return source.block_outcomes(c.id)


def unchanged_notes(source: ReportSource, infos) -> list[str]:
    """'This disturbance changed nothing for policy X': a disturbance cell whose outcomes
    equal its base cell's trial for trial (often a twin's disturbance too weak to matter)."""
    notes = []
    for info in infos:
        if info.base_condition is None or len(info.columns) < 2:
            continue
        for task, cond, level, policy, n in source.unchanged_cells(
            info.campaign_id, info.base_condition
        ):
            where = "/".join([task, cond or ""] + ([level] if level and level != cond else []))
            notes.append(
                f"{info.name}: {where}: this disturbance changed nothing for policy "
                f"{info.labels.get(policy, policy)} (its {n} outcomes equal the "
                f"{info.base_condition} cell's trial for trial)"
            )
    return notes


def _patterns(source: Any, cid: int, info: Any, paired: dict, agg: Aggregates) -> dict:
    """Blocked outcome patterns for Cochran's Q: only with 3+ policies on paired data (and
    not where the pairing join was skipped for size)."""
    if (
        len(info.policies) < 3
        or cid not in paired
        or cid in agg.paired_skipped
        or not hasattr(source, "patterns")
    ):
        return {}
    return source.patterns(cid, list(info.policies))


def _unpaired_reason(camp: CampaignRecord, facts: DeviationFacts | None) -> str:
    """Pairs exist only where initial conditions were recorded: an import whose rows named
    none had them filled in by row order, which would invent pairs."""
    if camp.protocol.analysis.paired in ("off", "no"):
        return (
            f"the protocol turns paired tests off (analysis.paired: "
            f"{camp.protocol.analysis.paired})"
        )
    if facts is not None and facts.imported and not facts.initials_recorded:
        return (
            "the imported trials name no initial conditions (filled in by row order), so "
            "pairs cannot be formed; independent-arm tests only"
        )
    return ""


def _correlated(camp: CampaignRecord) -> str:
    """Sim strata replay the same random draws when the protocol asks for common random
    numbers: pooling them as independent would count one failure once per stratum."""
    if camp.backend == "sim" and camp.protocol.analysis.common_random_numbers:
        return (
            "strata share random draws (analysis.common_random_numbers), so they are not "
            "independent; compare per cell"
        )
    return ""


def statistics_provenance(rng: Any) -> dict[str, Any]:
    """What a reader needs to recompute the intervals: the bootstrap seed and resamples, and
    the versions of the libraries that computed every number."""
    from importlib.metadata import PackageNotFoundError, version

    def v(name: str) -> str | None:
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    return {
        "bootstrap_seed": bootstrap_seed(rng),
        "bootstrap_resamples": BOOTSTRAP_RESAMPLES,
        "bootstrap_streams": "per (bootstrap seed, campaign seed, cell, policy)",
        "scipy": v("scipy"),
        "statsmodels": v("statsmodels"),
        "numpy": v("numpy"),
    }


def _model_bound(agg: Aggregates) -> list[int]:
    """Campaigns with a trial bound to a real policy (remote or torch), from the aggregate:
    only those record latencies, so scripted, operator and imported campaigns skip the read."""
    return sorted(
        {
            cid
            for (cid, *_rest), cell in agg.cells.items()
            if any(not is_test_double(b) for b in cell.bindings)
        }
    )


def latency_rows(
    calls: list[PolicyCalls], names: dict[int, str], labels: dict[int, dict[str, str]]
) -> list[LatencyRow]:
    """p50/p95 over every recorded policy call of each campaign and policy."""
    if not calls:
        return []
    import numpy as np

    out = []
    for cid, policy, values in calls:
        if values:
            p50, p95 = np.percentile(values, [50, 95])
            out.append(
                LatencyRow(
                    names[cid],
                    policy,
                    labels[cid].get(policy, policy),
                    len(values),
                    float(p50),
                    float(p95),
                )
            )
    return out


def provenance(campaigns: list[CampaignRecord], agg: Aggregates) -> dict[str, Any]:
    rows = []
    for c in campaigns:
        span = agg.spans[c.id]
        bindings: dict[str, set[str]] = {}
        for (cid, *_rest, policy), cell in agg.cells.items():
            if cid == c.id and cell.bindings:
                bindings.setdefault(policy, set()).update(cell.bindings)
        rows.append(
            {
                "campaign_id": c.id,
                "name": c.protocol_name,
                "version": c.protocol_version,
                "sha256": c.protocol_sha256,
                "app_version": c.app_version,
                "backend": c.backend,
                "seed": c.seed,
                "path": c.protocol_path,
                "created_at": _iso(c.created_at),
                "finished_at": _iso(c.finished_at),
                "first_trial_at": _iso(span.first),
                "last_trial_at": _iso(span.last),
                "operators": sorted(span.operators),
                "bindings": {p: sorted(b) for p, b in sorted(bindings.items())},
                "trials": {"done": span.done, "invalid": span.invalid, "pending": span.pending},
            }
        )
    firsts = [first for c in campaigns if (first := agg.spans[c.id].first)]
    lasts = [last for c in campaigns if (last := agg.spans[c.id].last)]
    return {
        "app_version": __version__,
        "campaign_ids": [c.id for c in campaigns],
        "protocols": rows,
        "time_span": {
            "start": _iso(min(firsts)) if firsts else None,
            "end": _iso(max(lasts)) if lasts else None,
        },
        "operators": sorted({o for c in campaigns for o in agg.spans[c.id].operators}),
    }


def _iso(t: datetime | None) -> str | None:
    return t.isoformat(timespec="seconds") if t else None
