"""route: serve the policy router for one campaign (see evo0_eval/router/), or with
`--stats` print the latency and faults it recorded (totals while the campaign is blinded)."""

from __future__ import annotations

from typing import Annotated

import typer

from evo0_eval.cli.options import DbOption
from evo0_eval.errors import UserError


def route(
    campaign: Annotated[
        int, typer.Option("--campaign", help="Campaign whose running trial picks the policy.")
    ],
    listen: Annotated[
        str, typer.Option(help="HOST:PORT the robot's openpi client connects to.")
    ] = "127.0.0.1:8000",
    policy: Annotated[
        list[str] | None,
        typer.Option(
            "--policy",
            help="Policy server ID=ws://HOST:PORT[#option=value&...] (one per policy of the campaign).",
        ),
    ] = None,
    db: DbOption = None,
    max_frame_mb: Annotated[
        float,
        typer.Option(min=0.001, max=4096, help="Largest request frame accepted from the robot."),
    ] = 16.0,
    flush_every: Annotated[
        int,
        typer.Option(
            min=1, help="Store a trial's latency record every N calls (also on each trial change)."
        ),
    ] = 50,
    api_key_env: Annotated[
        str,
        typer.Option(
            help="Env var with the API key robots must present (openpi: WebsocketClientPolicy(..., api_key=KEY)). Unset: a random key when --listen is not loopback, none on loopback."
        ),
    ] = "EVO0_EVAL_ROUTER_KEY",
    max_connections: Annotated[
        int,
        typer.Option(
            min=1,
            max=1024,
            help="Robot connections (handshakes included) at once; more are answered 503.",
        ),
    ] = 8,
    record: Annotated[
        bool,
        typer.Option(
            "--record",
            help="Keep each trial's episode (the protocol's record: cameras and fps; docs/episodes.md); on by itself when the protocol has record: {episodes: true}.",
        ),
    ] = False,
    record_dir: Annotated[
        str, typer.Option(help="Where recorded episodes go (export --dataset reads them).")
    ] = "reports/episodes",
    stats: Annotated[
        bool,
        typer.Option(
            "--stats",
            help="Print the recorded calls, latency and faults (totals while blinded, per trial once revealed), then exit.",
        ),
    ] = False,
) -> None:
    """Route a robot's openpi client to the server of the running trial's policy, blinded."""
    from evo0_eval.store.schema.db import open_store

    with open_store(db, create=False) as store:
        if stats:
            _print_stats(store, campaign)
            return
        from dataclasses import replace

        from evo0_eval.router.gate import LIMITS
        from evo0_eval.router.server import Router

        host, port = parse_listen(listen)
        key, key_line = robot_key(host, api_key_env)
        router = Router(
            store,
            campaign,
            parse_bindings(policy or []),
            max_frame_mb=max_frame_mb,
            flush_every=flush_every,
            log=lambda text: typer.echo(f"route: {text}"),
            api_key=key,
            limits=replace(LIMITS, max_connections=max_connections),
            record=_record(store, campaign, record, record_dir),
        )
        for line in router.identity.preflight():  # fingerprints before trial 1
            typer.echo(f"route: {line}", err=True)
        try:
            bound = router.listen(host, port)
        except OSError as exc:
            raise UserError(
                f"cannot listen on {host}:{port}: {exc.strerror or exc}", location="--listen"
            ) from None
        typer.echo(
            f"Routing campaign {campaign} ({len(router.bindings)} policy servers, blinded) "
            f"on ws://{host}:{bound}; Ctrl-C stops."
        )
        if key_line:
            typer.echo(key_line)
        try:
            router.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            router.shutdown()
        if router.identity.stopped:  # a policy server changed mid-campaign (router.identity)
            raise UserError(router.identity.stopped)
        typer.echo(
            "Router stopped; every trial's latency record is stored "
            f"(`evo0-eval route --campaign {campaign} --stats`)."
        )


def robot_key(host: str, env: str) -> tuple[str | None, str]:
    """(the key robots must present, the line that tells the operator so): the env var's
    value if set; else a random key unless the router listens on loopback only."""
    import os

    from evo0_eval.listening import is_loopback, new_token

    if os.environ.get(env):
        return os.environ[env], f"Robots must present the API key in ${env}."
    if is_loopback(host):
        return None, ""
    key = new_token()
    return key, (
        f"{host} is not loopback-only: robots must present this API key: {key}\n"
        f'  (openpi: WebsocketClientPolicy(host=..., port=..., api_key="{key}"); '
        f"set ${env} to keep one key across restarts)"
    )


def _record(store, campaign: int, flag: bool, directory: str):
    """The router records what the protocol's `record:` block names (a robot's camera keys
    are the protocol's to say); `--record` alone, without the block, is one line."""
    from evo0_eval.episodes import record_settings
    from evo0_eval.store.writes import lookups

    with store.session() as s:
        protocol = lookups.campaign_protocol(lookups.get_campaign(s, campaign))
    if flag and protocol.record is None:
        raise UserError(
            "the router records the cameras the protocol names: add record: "
            "{cameras: [IMAGE_KEY, ...], fps: N} to it (image keys as the robot's openpi "
            "client sends them, e.g. exterior_image_1_left)",
            location="--record",
        )
    return record_settings(protocol, flag, (), directory)


def parse_listen(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise UserError(
            f"{text!r} must look like HOST:PORT, e.g. 127.0.0.1:8000", location="--listen"
        )
    return host.strip("[]"), int(port)


def parse_bindings(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        pid, sep, uri = item.partition("=")
        if not sep or not pid.strip() or not uri.strip():
            raise UserError(f"{item!r} must look like ID=ws://HOST:PORT", location="--policy")
        if pid.strip() in out:
            raise UserError(f"policy {pid.strip()!r} is given twice", location="--policy")
        out[pid.strip()] = uri.strip()
    return out


def _print_stats(store, campaign_id: int) -> None:
    """Totals while the campaign is blinded (per-trial latency would split trials by
    policy); per trial, with the policy and each fault's full text, once it is revealed."""
    from evo0_eval.router.stats import route_view
    from evo0_eval.textsafe import visible

    with store.session() as s:
        view = route_view(s, campaign_id)
    tot = view["totals"]
    if not tot["trials"]:
        typer.echo(f"campaign {campaign_id}: no routed calls recorded")
        return
    if not view["revealed"]:
        mean = "-" if tot["mean_ms"] is None else f"{tot['mean_ms']:.2f}"
        typer.echo(
            f"campaign {campaign_id} is blinded and unfinished: totals only (per trial "
            f"once it finishes or after `evo0-eval unblind {campaign_id}`)"
        )
        typer.echo(f"{'trials':>7} {'calls':>6} {'mean ms':>8} {'faults':>6}")
        typer.echo(f"{tot['trials']:>7} {tot['calls']:>6} {mean:>8} {tot['faults']:>6}")
        return
    typer.echo(
        f"{'trial':>7} {'calls':>6} {'p50 ms':>8} {'p95 ms':>8} {'dur s':>8} {'faults':>6}"
        "  policy  fault"
    )
    for rec in view["trials"]:
        p50, p95, dur = rec.get("p50_ms"), rec.get("p95_ms"), rec.get("duration_s")
        typer.echo(
            f"{rec['trial']:>7} {rec.get('calls', 0):>6} "
            f"{'-' if p50 is None else f'{p50:.2f}':>8} {'-' if p95 is None else f'{p95:.2f}':>8} "
            f"{'-' if dur is None else f'{dur:.2f}':>8} "
            f"{rec.get('faults', 0):>6}  {visible(rec['policy'])}  {rec.get('fault', '')}"
        )
        for line in str(rec.get("detail") or "").splitlines():
            typer.echo(f"{'':>9}| {visible(line)}")


def register(app: typer.Typer) -> None:
    app.command()(route)
