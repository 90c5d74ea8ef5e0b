"""`plan --power`: what a protocol can detect, per cell and for its primary endpoint (the
minimum detectable effect from a baseline rate, and power at a given effect, unadjusted and
at the Holm family's level), and what each stopping rule is expected to save.
"""

from __future__ import annotations

import json
from typing import Any

import typer

from evo0_eval.cli.plain import console, safe_cell
from evo0_eval.errors import UserError


def print_power(
    protocol, baseline_rate: float, effect: float | None, as_json: bool, rings, stages
) -> None:
    """The power table (or JSON rows with each cell's expected pairs), then one line per
    stopping unit on what its rule is expected to save."""
    rows, saved = _power_rows(protocol, baseline_rate, effect, rings, stages)
    if as_json:
        by_cell = {w: e for e in saved for w in e["cells"]}
        typer.echo(
            json.dumps(
                [
                    {
                        **r.to_dict(),
                        "expected_pairs": by_cell.get(r.where) if r.scope == "cell" else None,
                    }
                    for r in rows
                ],
                indent=1,
            )
        )
        return
    from rich.table import Table

    table = Table(
        "scope",
        "cell",
        "n/arm",
        "alpha",
        "detects (80% power)",
        *(["power at effect", "n/arm for effect"] if effect is not None else []),
        "method",
        title=safe_cell(
            f"{protocol.name}: minimum detectable effect from a {baseline_rate:.0%} baseline"
        ),
    )
    for r in rows:
        table.add_row(*map(safe_cell, _power_row(r, baseline_rate, effect)))
    console().print(table)
    for e in saved:
        typer.echo(safe_cell(saving_line(e)))


def _power_rows(protocol, baseline_rate: float, effect: float | None, rings, stages):
    """(power rows, expected savings); a law the protocol cannot take is one line naming
    the option that gave it."""
    from evo0_eval import stopping
    from evo0_eval.stats.planning import expected_savings, plan_power

    try:
        rows = plan_power(protocol, baseline_rate, effect, rings=rings)
        saved = expected_savings(stopping.units(protocol), baseline_rate, effect, rings, stages)
    except ValueError as exc:
        text = str(exc)
        where = (
            "--ring-probs"
            if "scores rings" in text
            else "--stage-probs"
            if "stages:" in text
            else "--power"
        )
        raise UserError(str(exc), location=where) from None
    return rows, saved


def _rate(x: float | None) -> str:
    return "–" if x is None else f"{x:.0%}"


def _detects(baseline_rate: float, up: float | None, down: float | None) -> str:
    return (
        "–"
        if up is None and down is None
        else f"{_rate(baseline_rate)} → {_rate(up)} / {_rate(down)}"
    )


def _power(x: float | None) -> str:
    return f"{x:.2f}" if x is not None else "–"


def _power_row(r: Any, baseline_rate: float, effect: float | None) -> list[str]:
    """One table row: unadjusted, then (where stricter) at the Holm family's level the cell
    is judged at."""
    fam = r.alpha_family is not None
    det = _detects(baseline_rate, r.p2_up, r.p2_down) + (
        f"; Holm: {_detects(baseline_rate, r.p2_up_family, r.p2_down_family)}" if fam else ""
    )
    extra = (
        [
            _power(r.power_at_effect)
            + (f"; Holm: {_power(r.power_at_effect_family)}" if fam else ""),
            str(r.n_for_effect or "–") + (f"; Holm: {r.n_for_effect_family or '–'}" if fam else ""),
        ]
        if effect is not None
        else []
    )
    return [
        r.scope,
        r.where,
        str(r.n),
        f"{r.alpha:.3g}" + (f"; Holm {r.alpha_family:.3g}" if fam else ""),
        det,
        *extra,
        "; ".join(x for x in (r.note, r.family, r.method) if x),
    ]


def saving_line(e: dict) -> str:
    """One line per stopping unit: what the rule is expected to save under the effect."""
    arms = (
        f"{'ring' if e['score'] == 'rings' else 'stages-passed'} mean {e['p1']:.2f} -> "
        f"{e['p2']:.2f}"
        if e.get("score") in ("rings", "stages")
        else f"{e['p1']:.0%} -> {e['p2']:.0%}"
    )
    head = f"stopping ({e['rule']}) {e['unit']}: under {e['effect']:+.2f} ({arms})"
    if e["mean_pairs"] is None:
        return f"{head}: {e['note']}"
    return (
        f"{head} expect {e['mean_pairs']:.1f} of {e['n_max']} pairs, saving "
        f"{e['pairs_saved']:.1f} (power {e['power']:.2f} at alpha {e['alpha']:.3g})"
    )
