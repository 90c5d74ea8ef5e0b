"""`agree --sim CAMPAIGN --real CAMPAIGN|REFERENCE`: how well a sim campaign ranks the
policies as a real campaign (or a paper's published table) does. Reads go through
`store.reads.queries`; the computation is `evo0_eval.agree` (no SQL there)."""

from __future__ import annotations

import json
from enum import Enum
from typing import Annotated

import typer

from evo0_eval.cli.options import DbOption
from evo0_eval.errors import UserError


class AgreeFormat(str, Enum):
    table = "table"
    json = "json"


def agree(
    sim: Annotated[
        str, typer.Option("--sim", metavar="CAMPAIGN", help="Campaign id of the sim side.")
    ],
    real: Annotated[
        str,
        typer.Option(
            "--real",
            metavar="CAMPAIGN",
            help="Campaign id of the real side, or a shipped reference name such as evo0-paper.",
        ),
    ],
    format: Annotated[
        AgreeFormat, typer.Option("--format", help="Output format.")
    ] = AgreeFormat.table,
    db: DbOption = None,
) -> None:
    """Sim ↔ real agreement: Pearson, MMRV, Spearman, Kendall per task; sim − real per cell."""
    from evo0_eval.agree.match import agree as compute
    from evo0_eval.agree.match import campaign_counts, reference_counts
    from evo0_eval.agree.render import render_table

    sim_id = _campaign_id("--sim", sim)
    real_id = None if _is_reference(real) else _campaign_id("--real", real)
    sides = _read_campaigns(db, [sim_id] + ([real_id] if real_id is not None else []))
    if real_id is None:
        from evo0_eval.report.tables.reference import load_reference, reference_rows

        ref = load_reference(real)
        real_counts, notes = reference_counts(reference_rows(ref))
        real_label = f"reference {ref.name}"
    else:
        real_counts, notes = campaign_counts(sides[real_id][0], "real")
        real_label = sides[real_id][1]
    sim_counts, sim_notes = campaign_counts(sides[sim_id][0], "sim")
    result = compute(sim_counts, real_counts, sim_label=sides[sim_id][1], real_label=real_label)
    notes = sim_notes + notes
    result.notes = notes + result.notes
    if format is AgreeFormat.json:
        from evo0_eval.report.render.escape import json_text

        typer.echo(json_text(json.dumps(result.to_dict(), indent=2, ensure_ascii=False)))
    else:
        typer.echo(render_table(result))


def _is_reference(text: str) -> bool:
    return not text.strip().isdigit()


def _campaign_id(flag: str, text: str) -> int:
    if not text.strip().isdigit():
        raise UserError(f"expected a campaign id, got {text!r}", flag)
    return int(text)


def _read_campaigns(db: str | None, ids: list[int]) -> dict[int, tuple[dict, str]]:
    """Each campaign's cell counts and a label `#id name` (an unknown id is one line)."""
    from evo0_eval.store.reads.queries import ReportQueries
    from evo0_eval.store.schema.db import open_store

    with open_store(db, create=False) as store, store.session() as s:
        source = ReportQueries(s)
        records = source.campaigns(ids)
        from evo0_eval.blinding import require_revealed

        require_revealed(s, [r.id for r in records], location="agree")
        agg = source.counts([r.id for r in records], stages=False)
    return {r.id: (agg.of_campaign(r.id), f"#{r.id} {r.protocol_name}") for r in records}


def register(app: typer.Typer) -> None:
    app.command("agree")(agree)
