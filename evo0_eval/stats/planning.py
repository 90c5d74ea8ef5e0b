"""Can this protocol answer its question? `plan --power`: per cell and for the primary
endpoint, the minimum detectable effect at the protocol's trial counts, and the trials a
stated effect would need, for the tests the report will run (exact Boschloo up to 60 per arm).

Multiplicity is planned too, at the level each comparison is judged at: the report calls a
cell better only when its Holm-adjusted p, over the family the protocol declares (every
planned comparison of the table: compared policies x cells x stages), is below alpha, so
each cell is powered at alpha / m, Holm's first step (the hardest one to pass, and the one a
lone real effect among nulls must pass), beside the unadjusted figure (`alpha_family`,
`*_family` fields; absent where the family has one member). A pooled
primary endpoint is powered as one comparison of all its binary cells' trials together
(what the stratified test approaches when the cells share a rate): a rough, optimistic guide.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from typing import Any

from evo0_eval.stats import power as pw


@dataclass(frozen=True)
class CellPower:
    scope: str  # "cell" or "primary"
    where: str
    n: int  # trials per arm
    alpha: float
    p2_up: float | None  # MDE: smallest rate above the baseline rate detected at 80 %
    p2_down: float | None
    power_at_effect: float | None
    n_for_effect: int | None
    method: str
    note: str = ""
    alpha_family: float | None = None  # the Holm family's first step, where it differs
    p2_up_family: float | None = None
    p2_down_family: float | None = None
    power_at_effect_family: float | None = None
    n_for_effect_family: int | None = None
    family: str = ""  # which family, how large

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# Protocols and cells come in as Any: the statistics import nothing of the rest of the package.
def _binary(cell: Any) -> bool:
    return getattr(cell.score, "kind", "binary") in ("binary", "stages")


def _where(key: tuple[str, str | None, str | None]) -> str:
    return "/".join(x for x in (key[0], key[1], key[2] if key[2] != key[1] else None) if x)


def _row(
    scope: str,
    where: str,
    n: int,
    p1: float,
    effect: float | None,
    alpha: float,
    target: float,
    note: str = "",
    family: tuple[float, str] | None = None,
) -> CellPower:
    """One row at `alpha`; `family` (its alpha, its description) adds the figures at the
    level the comparison is judged at, when that is stricter."""
    up, down, at, need, method = _numbers(n, p1, effect, alpha, target)
    row = CellPower(scope, where, n, alpha, up, down, at, need, method, note)
    if family is None or family[0] >= alpha:
        return row
    f_up, f_down, f_at, f_need, _ = _numbers(n, p1, effect, family[0], target)
    return replace(
        row,
        alpha_family=family[0],
        p2_up_family=f_up,
        p2_down_family=f_down,
        power_at_effect_family=f_at,
        n_for_effect_family=f_need,
        family=family[1],
    )


def family_size(protocol: Any) -> int:
    """The planned comparisons of the protocol's Holm family: compared policies (all pairs
    when asked) x cells x each cell's metrics (stages are compared one by one)."""
    a, comp = protocol.analysis, len(protocol.policies.compare)
    pairs = comp * (comp + 1) // 2 if a.comparisons == "all-pairs" else comp
    return pairs * sum(len(c.score.metrics) for c in protocol.cells())


@lru_cache(maxsize=1024)
def _numbers(
    n: int, p1: float, effect: float | None, alpha: float, target: float
) -> tuple[Any, ...]:
    """One cell's figures, computed once per (n, rates, alpha): a protocol of thousands of
    cells has only a few distinct trial counts."""
    m = pw.mde(p1, n, target, alpha)
    at = need = None
    if effect is not None:
        p2 = min(max(p1 + effect, 0.0), 1.0)
        if p2 != p1:
            at = pw.power(p1, p2, n, alpha).power_achieved
            need = pw.trials_needed(p1, p2, target, alpha).n
    return m.p2_up, m.p2_down, at, need, m.method


def plan_power(
    protocol: Any,
    baseline_rate: float = 0.3,
    effect: float | None = None,
    target: float = 0.8,
    rings: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
) -> list[CellPower]:
    """Rows per binary cell and for the primary endpoint, each at the protocol's alpha and,
    where it is stricter, at the level its Holm family judges it (`alpha_family`). Ring
    cells get the simulated power model of `stats.ring_power` from `rings` (each arm's ring
    law), or a note saying what to give."""
    if not 0 < baseline_rate < 1:
        raise ValueError("--baseline-rate must be between 0 and 1")
    if effect is not None and not -1 < effect < 1:
        raise ValueError("--effect must be between -1 and 1 (a rate difference)")
    a = protocol.analysis
    cells = protocol.cells()
    compared = len(protocol.policies.compare) * (
        (len(protocol.policies.compare) + 1) / 2 if a.comparisons == "all-pairs" else 1
    )
    m = family_size(protocol)
    fam = (
        a.alpha / m,
        f"Holm over the {m} planned comparisons (analysis.family: {a.family}): first step "
        f"alpha/{m}",
    )
    rows = []
    for c in cells:
        if not _binary(c):
            rows.append(ring_row(c, rings, a.alpha, target, fam if m > 1 else None))
            continue
        rows.append(
            _row(
                "cell",
                _where(c.key),
                c.task.trials,
                baseline_rate,
                effect,
                a.alpha,
                target,
                family=fam if m > 1 else None,
            )
        )
    if a.primary == "pooled":
        n = sum(c.task.trials for c in cells if _binary(c))
        if n:
            rows.append(
                _row(
                    "primary",
                    "pooled over binary cells",
                    n,
                    baseline_rate,
                    effect,
                    a.alpha,
                    target,
                    "pooled cells treated as one pair of arms (optimistic)",
                    family=(
                        a.alpha / max(1, int(compared)),
                        f"Holm over the pooled rows of {int(compared)} comparison(s)",
                    ),
                )
            )
        return rows
    chosen = (
        [c for c in cells if _binary(c)]
        if a.primary == "cells"
        else [c for c in cells if any((p.task, p.condition, p.level) == c.key for p in a.primary)]
    )
    for c in chosen:  # judged in the same Holm family as the secondary comparisons
        rows.append(
            _row(
                "primary",
                _where(c.key),
                c.task.trials,
                baseline_rate,
                effect,
                a.alpha,
                target,
                family=fam if m > 1 else None,
            )
        )
    return rows


RING_HINT = (
    "ring score: give --ring-probs (and --ring-probs-compare or --ring-shift) for a power model"
)


def ring_laws_fit(cell: Any, rings: Any) -> None:
    """A ValueError unless each stated ring law has the cell's max + 1 entries."""
    top = cell.score.max_score
    for law in rings:
        if len(law) != top + 1:
            raise ValueError(
                f"task {cell.task.id!r} scores rings 0..{top}: give {top + 1} probabilities, "
                f"not {len(law)}"
            )


def ring_row(
    cell: Any, rings: Any, alpha: float, target: float, family: tuple[float, str] | None
) -> CellPower:
    """One ring cell's row: the fixed Brunner-Munzel test's simulated power at the cell's
    trials and the trials it needs for `target`, from the stated ring laws."""
    from evo0_eval.stats.ring_power import ring_row_figures

    n = cell.task.trials
    if rings is None:
        return CellPower(
            "cell", _where(cell.key), n, alpha, None, None, None, None, "none", RING_HINT
        )
    ring_laws_fit(cell, rings)
    f = ring_row_figures(rings[0], rings[1], n, alpha, target)
    note = (
        f"rings: mean {f['mean_baseline']:.2f} -> {f['mean_compared']:.2f}, power "
        f"{f['power']:.2f} at {n}/arm, {f['n_for_target'] or '> 400'}/arm for {target:.0%}"
    )
    row = CellPower(
        "cell", _where(cell.key), n, alpha, None, None, f["power"], f["n_for_target"],
        f["method"], note,
    )  # fmt: skip
    if family is None or family[0] >= alpha:
        return row
    g = ring_row_figures(rings[0], rings[1], n, family[0], target)
    return replace(
        row,
        alpha_family=family[0],
        power_at_effect_family=g["power"],
        n_for_effect_family=g["n_for_target"],
        family=family[1],
    )


DEFAULT_STOP_EFFECT = 0.3  # the effect `plan --power` states for stopping when none is given


def expected_savings(
    units: Any,
    baseline_rate: float = 0.3,
    effect: float | None = None,
    rings: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
    stages: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
) -> list[dict[str, Any]]:
    """Per decision unit under a `stopping:` rule (the caller's `evo0_eval.stopping.units`,
    with the run's adjusted alpha; passed in, so the statistics import nothing of the
    campaign layer): the mean pairs the rule takes if the compared policy is `effect` better
    than `baseline_rate`, simulated, so a lab sees what stopping early is worth before trial
    1. Ring-scored units take the stated ring laws (`rings`) under a rule that can stop them
    (simulated, `stats.ring_power`); without them a note says what to give. A staged unit
    under the betting rule takes the stated laws of the number of stages passed (`stages`)
    the same way, so its partial credit counts; without them, its overall success."""
    from evo0_eval.stats.sequential_sim import expected_pairs

    effect = DEFAULT_STOP_EFFECT if effect is None else effect
    p2 = round(min(max(baseline_rate + effect, 0.0), 1.0), 12)  # 0.3 + 0.6 is 0.9, shown
    out = []
    for unit in units:
        if not unit.active:
            continue
        row: dict[str, Any] = {
            "unit": unit.name,
            "cells": [_where(c) for c in unit.cells],
            "p1": baseline_rate,
            "p2": p2,
            "effect": effect,
        }
        if unit.rings & set(unit.cells) and rings is not None:
            out.append(_ring_saving(unit, rings, row))
            continue
        if unit.needs_stages and stages is not None and not unit.rings & set(unit.cells):
            _stage_laws_fit(unit, stages)
            out.append(_ring_saving(unit, stages, row, "stages"))
            continue
        if unit.rings & set(unit.cells):
            out.append(
                {
                    **row,
                    "rule": unit.rule.rule,
                    "n_max": unit.n_max,
                    "mean_pairs": None,
                    "pairs_saved": None,
                    "power": None,
                    "note": "ring score: give --ring-probs for the expected pairs",
                }
            )
            continue
        if unit.rule.rule == "curtail":  # exact: the curtailed fixed design
            from evo0_eval.stats.curtail import curtail_exact
            from evo0_eval.stats.designs import win_loss

            rej, mean = curtail_exact(*win_loss(baseline_rate, p2), unit.n_max, unit.alpha)
            exact = {"mean_pairs": mean, "pairs_saved": unit.n_max - mean, "power": rej}
            out.append(
                {**row, "rule": "curtail", "n_max": unit.n_max, **exact, "alpha": unit.alpha}
                | {"note": ""}
            )
            continue
        options = {"futility": unit.rule.futility}
        if unit.rule.rule != "anytime":
            options.update(looks=tuple(unit.rule.look_fractions()), spending=unit.rule.spending)
        sim = expected_pairs(
            baseline_rate, p2, unit.n_max, rule=unit.rule.rule, alpha=unit.alpha, **options
        )
        out.append({**row, **sim, "alpha": unit.alpha, "note": ""})
    return out


def _stage_laws_fit(unit: Any, stages: Any) -> None:
    """A ValueError unless each stated law of stages passed fits every staged cell."""
    for cell, top in unit.tops:
        if cell in unit.staged and cell in unit.cells and any(len(s) != top + 1 for s in stages):
            raise ValueError(
                f"task {cell[0]!r} has {top} stages: give {top + 1} probabilities "
                "(0 to all stages passed) in --stage-probs and --stage-probs-compare"
            )


def _ring_saving(unit: Any, rings: Any, row: dict[str, Any], kind: str = "rings") -> dict[str, Any]:
    """A ring (or staged) unit's expected pairs under the stated laws of its scores (pairs
    drawn independently from them), simulated through the unit's own rule."""
    from evo0_eval.stats.ring_power import ring_mean, rule_figures

    f = rule_figures(tuple(rings[0]), tuple(rings[1]), unit.n_max, unit.rule.rule, unit.alpha)
    return {
        **row,
        "score": kind,
        "p1": ring_mean(rings[0]),
        "p2": ring_mean(rings[1]),
        "effect": ring_mean(rings[1]) - ring_mean(rings[0]),
        "rule": unit.rule.rule,
        "n_max": unit.n_max,
        "mean_pairs": f.ess_h1,
        "pairs_saved": unit.n_max - f.ess_h1,
        "power": f.power,
        "alpha": unit.alpha,
        "note": f"{'ring' if kind == 'rings' else 'stages-passed'} laws as stated, {f.method}",
    }
