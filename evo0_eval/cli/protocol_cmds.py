"""validate, schema, plan: commands that read a protocol and write nothing. `plan` prints
through `cli.plan_schedule` (the schedule), `cli.plan_power` (`--power`) and `cli.plan_design`
(`--design`)."""

from __future__ import annotations

import json
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from evo0_eval.cli.options import AllowIncludeOutsideOption, DbOption
from evo0_eval.errors import ProtocolErrors, UserError

ProtocolArg = Annotated[Path, typer.Argument(help="Protocol YAML file.", show_default=False)]


class PlanFormat(str, Enum):
    table = "table"
    json = "json"


def load_checked(
    path: Path, *, for_sim: bool = False, allow_include_outside: bool = False, planned: bool = True
):
    """Load a protocol and run the sim-block checks when it has sim blocks (always when it is
    about to run in sim), so every problem is reported with its location before any write.
    `planned=False`: an import (no planned-trials cap, protocol/limits.py)."""
    from evo0_eval.protocol import load_protocol

    loaded = load_protocol(path, allow_include_outside=allow_include_outside, planned=planned)
    if for_sim or _has_sim_blocks(loaded.protocol):
        from evo0_eval.backends.sim.validate import validate_sim

        errors = validate_sim(loaded)
        if errors:
            raise ProtocolErrors(errors)
    return loaded


def _has_sim_blocks(p) -> bool:
    return (
        p.sim is not None
        or any(t.sim for t in p.tasks)
        or any(c.sim or any(lv.sim for lv in c.levels) for c in p.conditions)
    )


def validate(
    protocol: ProtocolArg, allow_include_outside: AllowIncludeOutsideOption = False
) -> None:
    """Check a protocol; print every error as FILE:LINE:COL: message (exit 1), or a summary."""
    from evo0_eval.textsafe import visible

    try:
        loaded = load_checked(protocol, allow_include_outside=allow_include_outside)
    except ProtocolErrors as exc:
        for line in exc.lines:
            sys.stderr.write(visible(line) + "\n")
        raise typer.Exit(1) from None
    p = loaded.protocol
    per_policy = sum(c.task.trials for c in p.cells())
    typer.echo(
        f"{visible(protocol)}: ok: {p.name} version {visible(p.version)}, {len(p.tasks)} tasks, "
        f"{len(p.cells())} cells, {per_policy * len(p.policies.all)} trials "
        f"({len(p.policies.all)} policies), sha256 {loaded.sha256[:12]}"
    )
    from evo0_eval.cli.executor_notice import announcement

    notice = announcement(loaded)
    if notice is not None:
        typer.echo(notice)


def schema() -> None:
    """Print the protocol JSON Schema (point your editor's YAML support at it)."""
    from evo0_eval.protocol.schema import Protocol

    doc = Protocol.model_json_schema()
    doc = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://evo0-eval.dev/protocol.schema.json",
        **doc,
        "title": "evo0-eval protocol",
    }
    doc["properties"]["include"] = {
        "description": "Protocol file(s) this one extends; local keys win",
        "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}}],
    }
    typer.echo(json.dumps(doc, indent=2))


def plan(
    protocol: Annotated[
        Path | None, typer.Argument(help="Protocol YAML file (or --campaign).", show_default=False)
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Override the protocol's seed.")] = None,
    format: Annotated[
        PlanFormat, typer.Option("--format", help="table or json.")
    ] = PlanFormat.table,
    reveal: Annotated[
        bool, typer.Option(help="Show which policy runs (coordinators only).")
    ] = False,
    campaign: Annotated[
        int | None,
        typer.Option(
            "--campaign", help="Show a campaign's stored schedule (its real codes) instead."
        ),
    ] = None,
    db: DbOption = None,
    allow_include_outside: AllowIncludeOutsideOption = False,
    power: Annotated[
        bool,
        typer.Option("--power", help="Print what the protocol can detect instead of the schedule."),
    ] = False,
    baseline_rate: Annotated[
        float, typer.Option(help="Assumed baseline success rate (with --power).")
    ] = 0.3,
    effect: Annotated[
        float | None, typer.Option(help="A rate difference to power for (with --power), e.g. 0.3.")
    ] = None,
    design: Annotated[
        bool, typer.Option("--design", help="Search the cheapest valid stopping design per cell.")
    ] = False,
    target_power: Annotated[
        float, typer.Option(help="Power the designs must reach (with --design).")
    ] = 0.8,
    objective: Annotated[
        str, typer.Option(help="h1, average or minimax expected pairs (with --design).")
    ] = "h1",
    write: Annotated[
        bool, typer.Option("--write", help="Write the recommended design as a new version.")
    ] = False,
    out: Annotated[
        Path | None, typer.Option(help="Where --write writes (default: NAME.vN.yaml beside it).")
    ] = None,
    ring_probs: Annotated[
        str | None,
        typer.Option(
            "--ring-probs",
            metavar="P0,...,Pmax",
            help="Ring cells' baseline ring distribution (with --power or --design).",
        ),
    ] = None,
    ring_probs_compare: Annotated[
        str | None,
        typer.Option(
            "--ring-probs-compare",
            metavar="P0,...,Pmax",
            help="The compared policy's ring distribution (or --ring-shift).",
        ),
    ] = None,
    ring_shift: Annotated[
        float | None,
        typer.Option(
            "--ring-shift", metavar="S", help="The compared policy's rings: the baseline's + S."
        ),
    ] = None,
    stage_probs: Annotated[
        str | None,
        typer.Option(
            "--stage-probs",
            metavar="P0,...,PK",
            help="Staged cells' baseline law of stages passed (with --power, betting rule).",
        ),
    ] = None,
    stage_probs_compare: Annotated[
        str | None,
        typer.Option("--stage-probs-compare", metavar="P0,...,PK", help="The compared one's."),
    ] = None,
) -> None:
    """Print the seeded, counterbalanced, blinded schedule in execution order. From a
    protocol it is a preview: each campaign draws its display codes, and a blinded one its
    policy order within pairs, from its own secret (see `--campaign`), so a preview matches
    no blinded campaign. With --power: the minimum detectable effect per cell and for the
    primary endpoint."""
    if campaign is not None:
        if protocol is not None or seed is not None:
            raise UserError("give a PROTOCOL (and --seed) or --campaign, not both", location="plan")
        from evo0_eval.cli.plan_schedule import print_campaign_plan

        return print_campaign_plan(campaign, db, format is PlanFormat.json, reveal)
    if protocol is None:
        raise UserError(
            "give a protocol file, or --campaign ID for a campaign's schedule", location="plan"
        )
    from evo0_eval.schedule.planner import BLINDED_PREVIEW_NOTE, PREVIEW_NOTE
    from evo0_eval.schedule.planner import plan as make_plan

    loaded = load_checked(protocol, allow_include_outside=allow_include_outside)
    from evo0_eval.cli.plan_design import ring_laws, stage_laws

    rings = ring_laws(ring_probs, ring_probs_compare, ring_shift)
    stages = stage_laws(stage_probs, stage_probs_compare)
    if design or write:
        options = (baseline_rate, effect, target_power, objective)
        _design(loaded.protocol, protocol, *options, format, write, out, rings)
        return
    if power:
        from evo0_eval.cli.plan_power import print_power

        as_json = format is PlanFormat.json
        print_power(loaded.protocol, baseline_rate, effect, as_json, rings, stages)
        return
    trials = [t.as_dict(reveal=True) for t in make_plan(loaded.protocol, seed)]
    for t in trials:
        t["seq"] += 1
    note = BLINDED_PREVIEW_NOTE if loaded.protocol.blinding else PREVIEW_NOTE
    from evo0_eval.cli.plan_schedule import print_plan

    as_json = format is PlanFormat.json
    print_plan(trials, as_json, reveal, f"{loaded.protocol.name} plan (preview)", note)


def _design(
    protocol, source: Path, p1, effect, target, objective, format, write, out, rings=None
) -> None:
    from evo0_eval.cli.plan_design import design_rows, print_design, write_design
    from evo0_eval.stats.designs import OBJECTIVES
    from evo0_eval.stats.planning import DEFAULT_STOP_EFFECT

    if objective not in OBJECTIVES:
        raise UserError(f"--objective must be one of {', '.join(OBJECTIVES)}", location="plan")
    if not 0 < target < 1 or not 0 <= p1 <= 1:
        raise UserError("--target-power must be in (0, 1), --baseline-rate in [0, 1]", "plan")
    eff = DEFAULT_STOP_EFFECT if effect is None else effect
    if not 0 < p1 + eff <= 1:
        raise UserError(f"--baseline-rate {p1:g} + --effect {eff:g} is not a rate", "plan")
    rows = design_rows(protocol, p1, eff, target, objective, rings)
    if write:
        path = write_design(source, rows, out)
        if format is PlanFormat.json:
            print_design(rows, as_json=True)
        else:
            typer.echo(
                f"wrote {path}: a new protocol version with the recommended stopping "
                "blocks (and trials raised to each design's n_max)"
            )
        return
    print_design(rows, as_json=format is PlanFormat.json)


def register(app: typer.Typer) -> None:
    app.command()(validate)
    app.command()(schema)
    app.command()(plan)
