"""`stats ci|compare|paired|power|mde|stopping`: one-line answers to everyday statistical questions.

Numbers are parsed here (as text, so a bad value is one `error: --flag: ...` line and exit 1
rather than click's usage block); the statistics live in :mod:`evo0_eval.stats`, imported
inside each command so `evo0-eval --help` does not load scipy.
"""

from __future__ import annotations

import json
import math
from enum import Enum
from typing import Annotated, Any, NoReturn

import typer

from evo0_eval.errors import UserError


class StatsFormat(str, Enum):
    table = "table"
    json = "json"


FormatOpt = Annotated[StatsFormat, typer.Option("--format", help="Output format.")]
AlphaOpt = Annotated[
    str, typer.Option("--alpha", metavar="A", help="Significance level (two-sided).")
]
PowerOpt = Annotated[str, typer.Option("--power", metavar="P", help="Target power.")]


def _fail(location: str, message: str) -> NoReturn:
    raise UserError(message, location)


def _number(location: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        _fail(location, f"not a number: {text!r}")
    if not math.isfinite(value):
        _fail(location, f"not a finite number: {text!r}")
    return value


def _unit(location: str, text: str, *, open_ends: bool = False) -> float:
    """A probability; alpha and power must lie strictly inside (0, 1)."""
    value = _number(location, text)
    if open_ends and not 0 < value < 1:
        _fail(location, "must be strictly between 0 and 1")
    if not 0 <= value <= 1:
        _fail(location, "must be between 0 and 1")
    return value


def _count(location: str, text: str, *, minimum: int = 0) -> int:
    try:
        value = int(text)
    except ValueError:
        _fail(location, f"not a whole number: {text!r}")
    if value < minimum:
        _fail(location, f"must be at least {minimum}")
    return value


def _fraction(location: str, text: str) -> tuple[int, int]:
    """`K/N`: K successes out of N trials."""
    parts = text.split("/")
    if len(parts) != 2:
        _fail(location, f"expected K/N such as 10/15, got {text!r}")
    k = _count(location, parts[0].strip())
    n = _count(location, parts[1].strip())
    if n < 1:
        _fail(location, f"{text}: N must be at least 1")
    if k > n:
        _fail(location, f"{text}: more successes than trials")
    return k, n


def _emit(fmt: StatsFormat, headline: str, fields: dict[str, Any]) -> None:
    """JSON: the fields, nan as null. Table: a headline, then one aligned `key  value` line each."""
    clean = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in fields.items()}
    if fmt is StatsFormat.json:
        typer.echo(json.dumps(clean, indent=2))
        return
    typer.echo(headline)
    width = max(len(k) for k in clean)
    for key, value in clean.items():
        shown = "-" if value is None else (f"{value:.4g}" if isinstance(value, float) else value)
        typer.echo(f"  {key:<{width}}  {shown}")


def _pct(x: float | None) -> str:
    return "none" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}%"


def ci(
    counts: Annotated[str, typer.Argument(metavar="K/N", help="Successes / trials, e.g. 10/15.")],
    alpha: AlphaOpt = "0.05",
    format: FormatOpt = StatsFormat.table,
) -> None:
    """A success rate with its Wilson interval (the interval every report cell shows)."""
    a = _unit("--alpha", alpha, open_ends=True)
    k, n = _fraction("K/N", counts)
    from evo0_eval.stats.intervals import rate_interval

    r = rate_interval(k, n, a)
    level = f"{100 * (1 - a):g}%"
    _emit(
        format,
        f"{k}/{n} = {_pct(r.rate)}, {level} interval {_pct(r.ci_low)} to "
        f"{_pct(r.ci_high)} ({r.method})",
        {
            "k": k,
            "n": n,
            "rate": r.rate,
            "ci_low": r.ci_low,
            "ci_high": r.ci_high,
            "alpha": a,
            "method": r.method,
        },
    )


def compare(
    first: Annotated[str, typer.Argument(metavar="K1/N1", help="First arm, e.g. 10/15.")],
    second: Annotated[str, typer.Argument(metavar="K2/N2", help="Second arm, e.g. 3/15.")],
    alpha: AlphaOpt = "0.05",
    format: FormatOpt = StatsFormat.table,
) -> None:
    """First vs second independent arm: difference, Newcombe interval, two-sided Boschloo p."""
    a = _unit("--alpha", alpha, open_ends=True)
    k1, n1 = _fraction("K1/N1", first)
    k2, n2 = _fraction("K2/N2", second)
    from evo0_eval.stats.intervals import compare_binary

    r = compare_binary(k1, n1, k2, n2, alpha=a)
    p = "no p-value" if r.p_value is None else f"p = {r.p_value:.4g}"
    _emit(
        format,
        f"{k1}/{n1} vs {k2}/{n2}: difference {_pct(r.diff)} "
        f"({_pct(r.diff_ci_low)} to {_pct(r.diff_ci_high)}), {p} ({r.test})",
        {
            "k1": k1,
            "n1": n1,
            "k2": k2,
            "n2": n2,
            "diff": r.diff,
            "diff_ci_low": r.diff_ci_low,
            "diff_ci_high": r.diff_ci_high,
            "p_value": r.p_value,
            "alpha": a,
            "test": r.test,
            "interval": "newcombe hybrid score",
        },
    )


def paired(
    b: Annotated[
        str, typer.Option("--b", metavar="B", help="Pairs where only the first arm succeeded.")
    ],
    c: Annotated[
        str, typer.Option("--c", metavar="C", help="Pairs where only the second arm succeeded.")
    ],
    n: Annotated[str, typer.Option("--n", metavar="N", help="Number of pairs.")],
    alpha: AlphaOpt = "0.05",
    format: FormatOpt = StatsFormat.table,
) -> None:
    """Paired arms (same initial conditions): exact McNemar p and Tango's interval."""
    a = _unit("--alpha", alpha, open_ends=True)
    bb, cc, nn = _count("--b", b), _count("--c", c), _count("--n", n, minimum=1)
    if bb + cc > nn:
        _fail("--n", f"{nn} pairs cannot hold b + c = {bb + cc} discordant pairs")
    from evo0_eval.stats.paired import compare_paired

    r = compare_paired(bb, cc, nn, a)
    p = "no p-value" if r.p_value is None else f"p = {r.p_value:.4g}"
    _emit(
        format,
        f"{nn} pairs, {bb} only first vs {cc} only second: difference {_pct(r.diff)} "
        f"({_pct(r.diff_ci_low)} to {_pct(r.diff_ci_high)}), {p} ({r.test})",
        {
            "b": bb,
            "c": cc,
            "n": nn,
            "diff": r.diff,
            "diff_ci_low": r.diff_ci_low,
            "diff_ci_high": r.diff_ci_high,
            "p_value": r.p_value,
            "alpha": a,
            "test": r.test,
            "interval": r.interval,
        },
    )


def power(
    p1: Annotated[str, typer.Option("--p1", metavar="P", help="Success rate of one arm.")],
    p2: Annotated[str, typer.Option("--p2", metavar="P", help="Success rate of the other.")],
    power: PowerOpt = "0.8",
    paired: Annotated[bool, typer.Option("--paired", help="Paired arms (exact McNemar).")] = False,
    discordant: Annotated[
        str | None,
        typer.Option(
            "--discordant",
            metavar="R",
            help="With --paired: the share of pairs whose outcomes differ.",
        ),
    ] = None,
    alpha: AlphaOpt = "0.05",
    format: FormatOpt = StatsFormat.table,
) -> None:
    """Trials per arm (or pairs) for the report's test to detect p1 vs p2 with that power."""
    a = _unit("--alpha", alpha, open_ends=True)
    target = _unit("--power", power, open_ends=True)
    r1, r2 = _unit("--p1", p1), _unit("--p2", p2)
    if r1 == r2:
        _fail("--p2", "must differ from --p1")
    fields: dict[str, Any] = {"p1": r1, "p2": r2, "power": target, "alpha": a}
    if paired:
        res = _paired_power(r1, r2, discordant, target, a)
        fields.update(paired=True, discordant=_unit("--discordant", discordant or "0"))
        what = "pairs"
    else:
        if discordant is not None:
            _fail("--discordant", "only with --paired")
        from evo0_eval.stats.power import trials_needed

        res = trials_needed(r1, r2, target, a)
        what = "trials per arm"
    fields.update(n=res.n, power_achieved=res.power_achieved, method=res.method)
    head = (
        f"{_pct(r1)} vs {_pct(r2)}: no n up to the search limit reaches power {target:g}"
        if res.n is None
        else f"{_pct(r1)} vs {_pct(r2)}: {res.n} {what} give power "
        f"{res.power_achieved:.3f} (target {target:g}, {res.method})"
    )
    _emit(format, head, fields)


def _paired_power(r1: float, r2: float, discordant: str | None, target: float, a: float):
    if discordant is None:
        _fail("--discordant", "required with --paired (the share of pairs that disagree)")
    rate = _unit("--discordant", discordant)
    if rate == 0:
        _fail("--discordant", "must be above 0: without discordant pairs nothing is detected")
    from evo0_eval.stats.paired import pairs_needed

    try:
        return pairs_needed(r1, r2, rate, target, a)
    except ValueError as exc:
        _fail("--discordant", str(exc))


def mde(
    p1: Annotated[str, typer.Option("--p1", metavar="P", help="Baseline success rate.")],
    n: Annotated[str, typer.Option("--n", metavar="N", help="Trials per arm.")],
    power: PowerOpt = "0.8",
    alpha: AlphaOpt = "0.05",
    format: FormatOpt = StatsFormat.table,
) -> None:
    """The smallest rise and drop from p1 that n trials per arm detect with that power."""
    a = _unit("--alpha", alpha, open_ends=True)
    target = _unit("--power", power, open_ends=True)
    r1 = _unit("--p1", p1)
    nn = _count("--n", n, minimum=1)
    from evo0_eval.stats.power import mde as compute

    r = compute(r1, nn, target, a)
    up = "no rise" if r.p2_up is None else f"a rise to {_pct(r.p2_up)}"
    down = "no drop" if r.p2_down is None else f"a drop to {_pct(r.p2_down)}"
    _emit(
        format,
        f"{nn} trials per arm at {_pct(r1)} detect {up} and {down} with power "
        f"{target:g} ({r.method})",
        {
            "p1": r1,
            "n": nn,
            "power": target,
            "alpha": a,
            "p2_up": r.p2_up,
            "p2_down": r.p2_down,
            "method": r.method,
        },
    )


class RuleChoice(str, Enum):
    anytime = "anytime"
    group_sequential = "group-sequential"


def stopping(
    p1: Annotated[str, typer.Option("--p1", metavar="P", help="Baseline success rate.")],
    p2: Annotated[str, typer.Option("--p2", metavar="P", help="Compared policy's rate.")],
    n_max: Annotated[str, typer.Option("--n-max", metavar="N", help="Pairs per cell.")],
    rule: Annotated[
        RuleChoice, typer.Option("--rule", help="The stopping rule.")
    ] = RuleChoice.anytime,
    reps: Annotated[str, typer.Option("--reps", metavar="R", help="Simulated cells.")] = "20000",
    seed: Annotated[str, typer.Option("--seed", metavar="S", help="Random seed.")] = "1",
    alpha: AlphaOpt = "0.05",
    format: FormatOpt = StatsFormat.table,
) -> None:
    """Simulate a sequential stopping rule: how often it rejects, how many pairs it takes."""
    a = _unit("--alpha", alpha, open_ends=True)
    r1, r2 = _unit("--p1", p1), _unit("--p2", p2)
    n = _count("--n-max", n_max, minimum=2)
    if n > 2000:
        _fail("--n-max", "at most 2000 pairs per cell")
    r = _count("--reps", reps, minimum=1)
    if r * n > 50_000_000:
        _fail("--reps", f"{r} reps of {n} pairs is too many to simulate (limit 5e7 pairs)")
    from evo0_eval.stats.sequential_sim import anytime_exact, simulate

    res = simulate(r1, r2, n, rule=rule.value, alpha=a, reps=r, seed=_count("--seed", seed))
    from evo0_eval.stats.sequential import ANYTIME_EXACT_MAX

    exact = (
        anytime_exact(r1, r2, n, a)
        if rule is RuleChoice.anytime and n <= ANYTIME_EXACT_MAX
        else (None, None)
    )
    _emit(
        format,
        f"{rule.value} rule, {_pct(r1)} vs {_pct(r2)}, n_max {n}: rejects "
        f"{_pct(res.reject_rate)}, mean {res.mean_pairs:.1f} pairs, median "
        f"{res.median_pairs:g} ({r} simulated cells)",
        {
            "rule": res.rule,
            "n_max": n,
            "alpha": a,
            "p1": r1,
            "p2": r2,
            "reject_rate": res.reject_rate,
            "mean_pairs": res.mean_pairs,
            "median_pairs": res.median_pairs,
            "reps": r,
            "seed": res.seed,
            "exact_reject_rate": exact[0],
            "exact_mean_pairs": exact[1],
        },
    )


def register(app: typer.Typer) -> None:
    stats = typer.Typer(
        help="Quick statistics: intervals, comparisons, power, detectable effects.",
        no_args_is_help=True,
    )
    for command in (ci, compare, paired, power, mde, stopping):
        stats.command(command.__name__)(command)
    app.add_typer(stats, name="stats")
