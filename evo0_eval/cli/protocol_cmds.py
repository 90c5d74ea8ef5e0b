"""validate, schema, plan: commands that read a protocol and write nothing."""

from __future__ import annotations

import json
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from evo0_eval.cli.options import AllowIncludeOutsideOption, console, safe_cell

ProtocolArg = Annotated[Path, typer.Argument(help="Protocol YAML file.", show_default=False)]


class PlanFormat(str, Enum):
    table = "table"
    json = "json"


def load_checked(path: Path, *, for_sim: bool = False, allow_include_outside: bool = False):
    """Load a protocol and run the sim-block checks when it has sim blocks (always when it is
    about to run in sim), so every problem is reported with its location before any write."""
    from evo0_eval.errors import ProtocolErrors
    from evo0_eval.protocol import load_protocol

    loaded = load_protocol(path, allow_include_outside=allow_include_outside)
    if for_sim or _has_sim_blocks(loaded.protocol):
        from evo0_eval.backends.sim.validate import validate_sim

        errors = validate_sim(loaded)
        if errors:
            raise ProtocolErrors(errors)
    return loaded


def _has_sim_blocks(p) -> bool:
    return p.sim is not None or any(t.sim for t in p.tasks) or any(
        c.sim or any(lv.sim for lv in c.levels) for c in p.conditions)


def validate(protocol: ProtocolArg, allow_include_outside: AllowIncludeOutsideOption = False) -> None:
    """Check a protocol; print every error as FILE:LINE:COL: message (exit 1), or a summary."""
    from evo0_eval.errors import ProtocolErrors
    from evo0_eval.textsafe import visible

    try:
        loaded = load_checked(protocol, allow_include_outside=allow_include_outside)
    except ProtocolErrors as exc:
        for line in exc.lines:
            sys.stderr.write(line + "\n")
        raise typer.Exit(1) from None
    p = loaded.protocol
    per_policy = sum(c.task.trials for c in p.cells())
    typer.echo(f"{visible(protocol)}: ok: {p.name} version {visible(p.version)}, {len(p.tasks)} tasks, "
               f"{len(p.cells())} cells, {per_policy * len(p.policies.all)} trials "
               f"({len(p.policies.all)} policies), sha256 {loaded.sha256[:12]}")


def schema() -> None:
    """Print the protocol JSON Schema (point your editor's YAML support at it)."""
    from evo0_eval.protocol.schema import Protocol

    doc = Protocol.model_json_schema()
    doc = {"$schema": "https://json-schema.org/draft/2020-12/schema",
           "$id": "https://evo0-eval.dev/protocol.schema.json",
           **doc, "title": "evo0-eval protocol"}
    doc["properties"]["include"] = {
        "description": "Protocol file(s) this one extends; local keys win",
        "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}}]}
    typer.echo(json.dumps(doc, indent=2))


def plan(
    protocol: ProtocolArg,
    seed: Annotated[int | None, typer.Option(help="Override the protocol's seed.")] = None,
    format: Annotated[PlanFormat, typer.Option("--format", help="table or json.")] = PlanFormat.table,
    reveal: Annotated[bool, typer.Option(help="Show which policy runs (coordinators only).")] = False,
    allow_include_outside: AllowIncludeOutsideOption = False,
    power: Annotated[bool, typer.Option("--power", help="Print what the protocol can detect "
                                                        "instead of the schedule.")] = False,
    baseline_rate: Annotated[float, typer.Option(help="Assumed baseline success rate "
                                                      "(with --power).")] = 0.3,
    effect: Annotated[float | None, typer.Option(help="A rate difference to power for "
                                                      "(with --power), e.g. 0.3.")] = None,
) -> None:
    """Print the seeded, counterbalanced, blinded schedule in execution order (or, with
    --power, the minimum detectable effect per cell and for the primary endpoint)."""
    from evo0_eval.schedule.planner import plan as make_plan

    loaded = load_checked(protocol, allow_include_outside=allow_include_outside)
    if power:
        _print_power(loaded.protocol, baseline_rate, effect, format)
        return
    trials = make_plan(loaded.protocol, seed)
    if format is PlanFormat.json:
        keys = ["task", "condition", "level", "initial", "code"] + (["policy"] if reveal else [])
        typer.echo(json.dumps([{k: getattr(t, k) for k in keys} for t in trials], indent=1))
        return
    from rich.table import Table

    table = Table("#", "task", "condition", "level", "initial", "code",
                  *(["policy"] if reveal else []), title=safe_cell(f"{loaded.protocol.name} plan"))
    for t in trials:
        row = [str(t.seq + 1), t.task, t.condition, t.level, t.initial, t.code]
        table.add_row(*map(safe_cell, row), *([safe_cell(t.policy)] if reveal else []))
    console().print(table)


def _print_power(protocol, baseline_rate: float, effect: float | None,
                 format: PlanFormat) -> None:
    from evo0_eval.decide.planning import plan_power
    from evo0_eval.errors import UserError

    try:
        rows = plan_power(protocol, baseline_rate, effect)
    except ValueError as exc:
        raise UserError(str(exc), location="--power") from None
    if format is PlanFormat.json:
        typer.echo(json.dumps([r.to_dict() for r in rows], indent=1))
        return
    from rich.table import Table

    def rate(x: float | None) -> str:
        return "–" if x is None else f"{x:.0%}"

    table = Table("scope", "cell", "n/arm", "alpha", "detects (80% power)",
                  *(["power at effect", "n/arm for effect"] if effect is not None else []),
                  "method", title=safe_cell(f"{protocol.name}: minimum detectable "
                                            f"effect from a {baseline_rate:.0%} baseline"))
    for r in rows:
        det = "–" if r.p2_up is None and r.p2_down is None else (
            f"{rate(baseline_rate)} → {rate(r.p2_up)} / {rate(r.p2_down)}")
        extra = [f"{r.power_at_effect:.2f}" if r.power_at_effect is not None else "–",
                 str(r.n_for_effect or "–")] if effect is not None else []
        table.add_row(*map(safe_cell, [r.scope, r.where, str(r.n), f"{r.alpha:.3g}", det,
                                       *extra, (r.note + "; " if r.note else "") + r.method]))
    console().print(table)


def register(app: typer.Typer) -> None:
    app.command()(validate)
    app.command()(schema)
    app.command()(plan)
