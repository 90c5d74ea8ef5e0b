"""The station-stratified line a protocol asks for with `analysis: {stratify: station}`:
per compared policy, a Cochran-Mantel-Haenszel test over the campaign's binary outcomes with
one stratum per station (the station that wrote each score; `-` for scores without one), so
a difference between stations (lighting, wear, who scored) is held constant."""

from __future__ import annotations

from typing import Any

from evo0_eval.stats.binary import pooled_stratified


def station_strata(rows: list[tuple], baseline: str, policy: str) -> tuple[list[str], list]:
    """(station names, strata as (k_policy, n_policy, k_base, n_base)) from
    `binary_by_station` rows; stations lacking either arm are kept (the test drops them)."""
    by: dict[str, dict[str, tuple[int, int]]] = {}
    for station, pol, k, n in rows:
        by.setdefault("-" if station is None else station, {})[pol] = (k, n)
    names = sorted(by)
    strata = [(*by[s].get(policy, (0, 0)), *by[s].get(baseline, (0, 0))) for s in names]
    return names, strata


def station_notes(source: Any, campaigns: list, infos: dict) -> list[str]:
    """One line per compared policy of each campaign whose protocol stratifies by station."""
    notes = []
    for camp in campaigns:
        if getattr(camp.protocol.analysis, "stratify", None) != "station":
            continue
        info = infos[camp.id]
        rows = source.station_outcomes(camp.id)
        for policy in [p for p in info.policies if p != info.baseline]:
            names, strata = station_strata(rows, info.baseline, policy)
            res = pooled_stratified(strata)
            label, base = (
                info.labels.get(policy, policy),
                info.labels.get(info.baseline, info.baseline),
            )
            if res.p_value is None:
                result = res.test
            else:
                odds = "" if res.odds_ratio is None else f", pooled odds ratio {res.odds_ratio:.3g}"
                result = f"p = {res.p_value:.4g}{odds}; {res.test}"
            notes.append(
                f"{info.name}: station-stratified CMH, {label} vs {base} "
                f"(stations: {', '.join(names) or 'none'}): {result}"
            )
    return notes
