"""`plan`'s schedule output: a protocol's previewed plan or a campaign's stored trials, as a
table or JSON, with policies only where revealed, and for a revealed campaign the secret
that (with its protocol and seed) rebuilds the stored schedule.
"""

from __future__ import annotations

import json

import typer

from evo0_eval.cli.plain import console, safe_cell
from evo0_eval.errors import UserError


def print_campaign_plan(campaign: int, db, as_json: bool, reveal: bool) -> None:
    """A campaign's stored trials in order; policies only when reveal is asked for and the
    campaign is revealed (evo0_eval.blinding), else a one-line refusal."""
    from evo0_eval.blinding import hidden_message, is_revealed
    from evo0_eval.store.reads.summary import trial_list
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes import lookups

    with open_store(db, create=False) as store, store.session() as s:
        camp = lookups.get_campaign(s, campaign)
        if reveal and not is_revealed(s, camp):
            raise UserError(hidden_message(camp.id), location="--reveal")
        trials = trial_list(s, camp.id, with_policy=reveal)
        title = f"campaign {camp.id} plan ({camp.protocol_name} v{camp.protocol_version})"
        note = _secret_note(s, camp) if reveal else None
    for t in trials:
        t["seq"] += 1
    print_plan(trials, as_json, reveal, title, note)


def _secret_note(session, camp) -> str:
    """A revealed campaign's secret, and whether it (with the stored protocol and seed)
    rebuilds the stored schedule: what a reviewer needs to reproduce the campaign."""
    from evo0_eval.blinding import reproduction

    if camp.backend == "import":
        return "imported: its order and codes came with the file"
    same, total = reproduction(session, camp)
    key = f"secret {camp.code_secret}" if camp.code_secret else "no secret (an older campaign)"
    return (
        f"seed {camp.seed}, {key}: rebuilt from them, {same} of {total} planned trials "
        f"match the stored ones"
    )


def print_plan(
    trials: list[dict], as_json: bool, reveal: bool, title: str, note: str | None
) -> None:
    """The schedule as JSON (the note on stderr) or as a table with the note as caption."""
    if as_json:
        keys = ["task", "condition", "level", "initial", "code"] + (["policy"] if reveal else [])
        keys += [k for k in ("trial", "status") if trials and k in trials[0]]
        typer.echo(json.dumps([{k: t[k] for k in keys} for t in trials], indent=1))
        if note:
            typer.echo(f"note: {note}", err=True)
        return
    from rich.table import Table

    has_trial = bool(trials) and "trial" in trials[0]
    table = Table(
        "#",
        *(["trial"] if has_trial else []),
        "task",
        "condition",
        "level",
        "initial",
        "code",
        *(["policy"] if reveal else []),
        title=safe_cell(title),
        caption=safe_cell(note) if note else None,
    )
    for t in trials:
        row = [
            t["seq"],
            *([t["trial"]] if has_trial else []),
            t["task"],
            t["condition"],
            t["level"],
            t["initial"],
            t["code"],
            *([t["policy"]] if reveal else []),
        ]
        table.add_row(*map(safe_cell, row))
    console().print(table)
