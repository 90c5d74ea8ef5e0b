"""serve: the web console and REST API for a campaign (FastAPI is imported only here)."""

from __future__ import annotations

from typing import Annotated

import typer

from evo0_eval.cli.options import (
    AllowIncludeOutsideOption,
    DbOption,
    StationOption,
    TasksOption,
    station_tasks,
)
from evo0_eval.errors import UserError


def serve(
    protocol: Annotated[
        str | None,
        typer.Argument(
            help="Protocol YAML (its campaign is created or resumed).", show_default=False
        ),
    ] = None,
    campaign: Annotated[
        int | None,
        typer.Option("--campaign", help="Serve this campaign id instead of a protocol's."),
    ] = None,
    db: DbOption = None,
    host: Annotated[
        str | None,
        typer.Option(
            help="Address to bind (default 127.0.0.1; 0.0.0.0 with --lan). Any address that is not loopback is served behind the token.",
            show_default=False,
        ),
    ] = None,
    port: Annotated[int, typer.Option(min=1, max=65535, help="Port to listen on.")] = 8765,
    lan: Annotated[
        bool,
        typer.Option(
            "--lan",
            help="Serve behind a random token (on 0.0.0.0 unless --host says otherwise); prints the URL and a QR code.",
        ),
    ] = False,
    operator: Annotated[
        str | None, typer.Option(help="Who is scoring (default: login name).")
    ] = None,
    station: StationOption = None,
    tasks: TasksOption = None,
    allow_include_outside: AllowIncludeOutsideOption = False,
) -> None:
    """Score a campaign from a phone, tablet or script: web console, dashboard, REST API."""
    if (protocol is None) == (campaign is None):
        raise UserError("give a PROTOCOL or --campaign ID (one of them)", location="serve")
    try:
        import fastapi  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError as exc:
        raise UserError(
            f"the web console needs the 'web' extra ({exc.name} is missing): "
            f"pip install 'evo0-eval[web]'"
        ) from None
    from evo0_eval.cli.options import operator_name
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.web.serve import listen_host
    from evo0_eval.web.serve import serve as run_server

    who = operator_name(operator)
    with open_store(db, create=protocol is not None) as store:
        if protocol is not None:
            from pathlib import Path

            from evo0_eval.campaign import open_campaign
            from evo0_eval.cli.protocol_cmds import load_checked

            loaded = load_checked(Path(protocol), allow_include_outside=allow_include_outside)
            camp = open_campaign(store, loaded, backend_name="operator", operator=who)
            if camp.created:
                from evo0_eval.textsafe import one_line

                typer.echo(
                    f"Campaign {camp.id} created: {one_line(loaded.protocol.name)} "
                    f"v{one_line(camp.row.protocol_version)}, seed {camp.seed}, "
                    f"{camp.pending} trials."
                )
            campaign_id, spec = camp.id, camp.protocol
        else:
            from evo0_eval.store.writes import lookups

            with store.session() as s:
                row = lookups.get_campaign(s, campaign)  # type: ignore[arg-type]  # given: checked above
                campaign_id, spec = row.id, lookups.campaign_protocol(row)
        run_server(
            store,
            campaign_id,
            who,
            host=listen_host(host, lan),
            port=port,
            lan=lan,
            echo=typer.echo,
            station=station,
            tasks=station_tasks(station, tasks, spec),
        )


def register(app: typer.Typer) -> None:
    app.command()(serve)
