"""`stats ci|compare|paired|power|mde|stopping`: one-line answers to everyday statistical questions.

Numbers are parsed as text (`stats_fields`: a bad value is one `error: --flag: ...` line and
exit 1 rather than click's usage block); the statistics live in :mod:`evo0_eval.stats`,
imported inside each command so `evo0-eval --help` does not load scipy. `stats stopping` is
in `stats_stopping`.
"""

from __future__ import annotations

from typing import Annotated, Any

import typer

from evo0_eval.cli.stats_fields import AlphaOpt, FormatOpt, PowerOpt, StatsFormat
from evo0_eval.cli.stats_fields import count as _count
from evo0_eval.cli.stats_fields import emit as _emit
from evo0_eval.cli.stats_fields import fail as _fail
from evo0_eval.cli.stats_fields import fraction as _fraction
from evo0_eval.cli.stats_fields import pct as _pct
from evo0_eval.cli.stats_fields import unit as _unit
from evo0_eval.cli.stats_stopping import stopping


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


def register(app: typer.Typer) -> None:
    stats = typer.Typer(
        help="Quick statistics: intervals, comparisons, power, detectable effects.",
        no_args_is_help=True,
    )
    for command in (ci, compare, paired, power, mde, stopping):
        stats.command(command.__name__)(command)
    app.add_typer(stats, name="stats")
