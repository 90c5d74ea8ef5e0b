"""Run the console: take the campaign's lease (the same one `run` takes, so a terminal
session and a console never hold one campaign at once), build the app and serve it until
Ctrl-C. A bind that is not loopback-only (`--lan`, or any `--host` but 127.0.0.1/::1/
localhost) is served behind a random token, printed as a URL (and, with `--lan`, a QR code):
the network must never reach a console that only checks the Host header."""

from __future__ import annotations

import secrets
import socket
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from evo0_eval.store.schema.db import Store

if TYPE_CHECKING:  # imported where used: fastapi and the service are heavy
    from fastapi import FastAPI

    from evo0_eval.store.leases.locks import Lease
    from evo0_eval.web.service import ConsoleService


@dataclass
class Console:
    app: FastAPI
    service: ConsoleService
    lease: Lease
    token: str | None


def holder_name(operator: str) -> str:
    return f"web console ({operator})"


def open_console(
    store: Store,
    campaign_id: int,
    operator: str,
    *,
    lan: bool = False,
    allowed_hosts: list[str] | None = None,
    station: str | None = None,
    tasks: tuple[str, ...] = (),
) -> Console:
    """Take the lease (a UserError names the holder) and build the app; the caller enters
    `console.lease` (heartbeat) for as long as it serves. With `station`, the lease is that
    station's claim on one cell at a time (store/leases/claims.py), beside other stations."""
    from evo0_eval.store.leases import claims, locks
    from evo0_eval.web.app import create_app
    from evo0_eval.web.service import ConsoleService

    with store.session() as s:
        lease = (
            locks.acquire(s, campaign_id, holder=holder_name(operator))
            if station is None
            else claims.join(s, campaign_id, station, tasks)
        )
    try:
        service = ConsoleService(store, campaign_id, operator, lease)
        token = secrets.token_urlsafe(24) if lan else None
        app = create_app(service, token=token, allowed_hosts=allowed_hosts)
        return Console(app, service, lease, token)
    except BaseException:
        lease.release()
        raise


def lan_address() -> str:
    """This machine's address on its LAN (a UDP socket's route choice; nothing is sent)."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("10.255.255.255", 1))
            return s.getsockname()[0]
    except OSError:
        return socket.gethostname()


def console_url(host: str, port: int, token: str | None) -> str:
    shown = lan_address() if host in ("0.0.0.0", "::") else host
    return f"http://{shown}:{port}/" + (f"?token={token}" if token else "")


def print_qr(url: str, out=None) -> None:
    import qrcode

    qr = qrcode.QRCode(border=1)
    qr.add_data(url)
    qr.make(fit=True)
    qr.print_ascii(out=out or sys.stdout, invert=True)


def listen_host(host: str | None, lan: bool) -> str:
    """The address to bind: `--host` when given (with or without `--lan`), else every
    interface with `--lan` and loopback without."""
    return host if host else ("0.0.0.0" if lan else "127.0.0.1")


def serve(
    store: Store,
    campaign_id: int,
    operator: str,
    *,
    host: str,
    port: int,
    lan: bool,
    echo: Callable[[str], None] = print,
    station: str | None = None,
    tasks: tuple[str, ...] = (),
) -> None:
    import uvicorn

    from evo0_eval.listening import is_loopback
    from evo0_eval.web.limits import uvicorn_options

    tokened = lan or not is_loopback(host)
    # Loopback without a token: only requests addressed to this machine's loopback names
    # (DNS rebinding); with the token, it guards every request whatever Host it names.
    hosts = None if tokened else sorted({"127.0.0.1", "localhost", host})
    console = open_console(
        store, campaign_id, operator, lan=tokened, allowed_hosts=hosts, station=station, tasks=tasks
    )
    with console.lease:
        url = console_url(host, port, console.token)
        status = console.service.status()
        state = "finished" if status["finished"] else f"{status['pending']} pending"
        echo(f"Console for campaign {campaign_id} ({console.service.name}, {state}) at {url}")
        if lan:
            echo("Open it on the phone or tablet on this network (scan the code):")
            print_qr(url)
        elif console.token:
            echo(f"{host} is not loopback-only: every request needs the token in this URL.")
        echo("Ctrl-C stops the console; every saved trial is stored.")
        uvicorn.run(console.app, **uvicorn_options(host, port))
