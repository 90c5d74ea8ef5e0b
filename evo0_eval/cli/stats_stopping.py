"""`stats stopping`: the operating characteristics of a stopping rule (how often it rejects,
how many pairs it takes) for a binary cell with a within-pair correlation or a ring-scored
cell with each arm's ring distribution, simulated and, where they can be computed, exact."""

from __future__ import annotations

from enum import Enum
from typing import Annotated, Any

import typer

from evo0_eval.cli.stats_fields import AlphaOpt, FormatOpt, StatsFormat
from evo0_eval.cli.stats_fields import count as _count
from evo0_eval.cli.stats_fields import emit as _emit
from evo0_eval.cli.stats_fields import fail as _fail
from evo0_eval.cli.stats_fields import number as _number
from evo0_eval.cli.stats_fields import pct as _pct
from evo0_eval.cli.stats_fields import unit as _unit


class RuleChoice(str, Enum):
    anytime = "anytime"
    group_sequential = "group-sequential"
    curtail = "curtail"
    betting = "betting"


class ScoreChoice(str, Enum):
    binary = "binary"
    rings = "rings"


def ring_probs(location: str, text: str) -> list[float]:
    """`P0,P1,...,Pmax`: a ring distribution (0 = failed up to the innermost ring)."""
    probs = [_unit(location, part.strip()) for part in text.split(",")]
    if not 2 <= len(probs) <= 11:
        _fail(location, f"expected 2 to 11 probabilities P0,...,Pmax, got {len(probs)}")
    if abs(sum(probs) - 1) > 1e-6:
        _fail(location, f"the probabilities sum to {sum(probs):.6g}, not 1")
    return [p / sum(probs) for p in probs]


def _pair_law(
    score: ScoreChoice,
    p1: str | None,
    p2: str | None,
    rho: float,
    rings: tuple[str | None, str | None],
) -> tuple[Any, float | None, float | None, list[float] | None, list[float] | None]:
    """The joint law of a pair's two scores the flags describe, with what the JSON echoes."""
    from evo0_eval.stats.sequential_exact import binary_joint, rho_range, ring_joint

    if score is ScoreChoice.binary:
        for flag, given in (("--ring-probs", rings[0]), ("--ring-probs-compare", rings[1])):
            if given is not None:
                _fail(flag, "is for --score rings (binary cells take --p1 and --p2)")
        if p1 is None or p2 is None:
            _fail("--p1" if p1 is None else "--p2", "required with --score binary")
        r1, r2 = _unit("--p1", p1), _unit("--p2", p2)
        lo, hi = rho_range(r1, r2)
        if not lo - 1e-9 <= rho <= hi + 1e-9:
            _fail(
                "--rho",
                f"{rho:g} is impossible with --p1 {r1:g} and --p2 {r2:g}: the within-pair "
                f"correlation can only be {lo:.4g} to {hi:.4g}",
            )
        return binary_joint(r1, r2, min(max(rho, lo), hi)), r1, r2, None, None
    for flag, given in (("--p1", p1), ("--p2", p2)):
        if given is not None:
            _fail(flag, "is for --score binary (ring cells take --ring-probs)")
    if rings[0] is None:
        _fail("--ring-probs", "required with --score rings")
    base = ring_probs("--ring-probs", rings[0])
    comp = base if rings[1] is None else ring_probs("--ring-probs-compare", rings[1])
    if len(comp) != len(base):
        _fail("--ring-probs-compare", f"has {len(comp)} rings, --ring-probs {len(base)}")
    return ring_joint(base, comp, rho), None, None, base, None if rings[1] is None else comp


def stopping(
    p1: Annotated[
        str | None, typer.Option("--p1", metavar="P", help="Baseline success rate (binary).")
    ] = None,
    p2: Annotated[
        str | None, typer.Option("--p2", metavar="P", help="Compared policy's rate (binary).")
    ] = None,
    n_max: Annotated[str, typer.Option("--n-max", metavar="N", help="Pairs per cell.")] = "",
    rule: Annotated[
        RuleChoice, typer.Option("--rule", help="The stopping rule.")
    ] = RuleChoice.anytime,
    rho: Annotated[
        str,
        typer.Option(
            "--rho",
            metavar="R",
            help="Within-pair correlation of the two outcomes (rings: the coupling weight).",
        ),
    ] = "0",
    score: Annotated[ScoreChoice, typer.Option("--score", help="The cell's score.")] = (
        ScoreChoice.binary
    ),
    ring_probs: Annotated[
        str | None,
        typer.Option("--ring-probs", metavar="P0,...,Pmax", help="Each arm's ring distribution."),
    ] = None,
    ring_probs_compare: Annotated[
        str | None,
        typer.Option(
            "--ring-probs-compare", metavar="P0,...,Pmax", help="The compared arm's, if different."
        ),
    ] = None,
    reps: Annotated[str, typer.Option("--reps", metavar="R", help="Simulated cells.")] = "20000",
    seed: Annotated[str, typer.Option("--seed", metavar="S", help="Random seed.")] = "1",
    alpha: AlphaOpt = "0.05",
    format: FormatOpt = StatsFormat.table,
) -> None:
    """Simulate a sequential stopping rule: how often it rejects, how many pairs it takes."""
    a = _unit("--alpha", alpha, open_ends=True)
    if not n_max:
        _fail("--n-max", "required: the pairs per cell")
    n = _count("--n-max", n_max, minimum=2)
    if n > 2000:
        _fail("--n-max", "at most 2000 pairs per cell")
    r = _count("--reps", reps, minimum=1)
    if r * n > 50_000_000:
        _fail("--reps", f"{r} reps of {n} pairs is too many to simulate (limit 5e7 pairs)")
    corr = _number("--rho", rho)
    if not -1 <= corr <= 1:
        _fail("--rho", "must be between -1 and 1")
    if score is ScoreChoice.rings and rule not in (RuleChoice.anytime, RuleChoice.betting):
        _fail(
            "--rule",
            f"{rule.value} is for binary cells (validate refuses it on ring "
            "cells: its test is of a success rate); use anytime or betting",
        )
    law, r1, r2, base, comp = _pair_law(score, p1, p2, corr, (ring_probs, ring_probs_compare))
    res, exact = _stopping_figures(law, n, rule.value, a, r, _count("--seed", seed))
    arms = (
        f"{_pct(r1)} vs {_pct(r2)}"
        if r1 is not None
        else f"rings {','.join(f'{p:g}' for p in base or [])}"
        + (f" vs {','.join(f'{p:g}' for p in comp)}" if comp else " both arms")
    )
    _emit(
        format,
        f"{rule.value} rule, {arms}, rho {corr:g}, n_max {n}: rejects "
        f"{_pct(res.reject_rate)}, mean {res.mean_pairs:.1f} pairs, median "
        f"{res.median_pairs:g} ({r} simulated cells)",
        {
            "rule": res.rule,
            "score": score.value,
            "n_max": n,
            "alpha": a,
            "p1": r1,
            "p2": r2,
            "rho": corr,
            "ring_probs": base,
            "ring_probs_compare": comp,
            "reject_rate": res.reject_rate,
            "mean_pairs": res.mean_pairs,
            "median_pairs": res.median_pairs,
            "reps": r,
            "seed": res.seed,
            "exact_reject_rate": exact[0],
            "exact_mean_pairs": exact[1],
        },
    )


def _stopping_figures(law: Any, n: int, rule: str, alpha: float, reps: int, seed: int):
    """The simulation of `rule` on pairs drawn from `law`, and its exact (reject rate, mean
    pairs) where they can be computed (None, None otherwise)."""
    from evo0_eval.stats.sequential import ANYTIME_EXACT_MAX
    from evo0_eval.stats.sequential_exact import anytime_exact, gs_exact, win_loss
    from evo0_eval.stats.sequential_sim import simulate

    res = simulate(0.0, 0.0, n, rule=rule, alpha=alpha, reps=reps, seed=seed, joint=law)
    exact: tuple[float | None, float | None] = (None, None)
    if rule == "curtail":
        from evo0_eval.stats.curtail import curtail_exact

        exact = curtail_exact(*win_loss(law), n, alpha)
    elif rule == "betting":
        from evo0_eval.stats import betting as bt

        values, probs = bt.difference_law(law)
        if bt.exact_feasible(len(values), n):
            rej, _, mean = bt.exact_operating(values, probs, n, alpha)
            exact = (rej, mean)
    elif rule == "anytime" and n <= ANYTIME_EXACT_MAX:
        exact = anytime_exact(0.0, 0.0, n, alpha, joint=law)
    elif rule != "anytime":
        exact = gs_exact(*win_loss(law), n, alpha=alpha) or (None, None)
    return res, exact
