"""Run the console: take the campaign's lease (the same one `run` takes, so a terminal
session and a console never hold one campaign at once), build the app and serve it until
Ctrl-C; with `lan`, bind every interface behind a random token, printed as a URL and a QR."""

from __future__ import annotations

import secrets
import socket
import sys
from collections.abc import Callable
from dataclasses import dataclass

from evo0_eval.store.db import Store


@dataclass
class Console:
    app: object
    service: object
    lease: object
    token: str | None


def holder_name(operator: str) -> str:
    return f"web console ({operator})"


def open_console(store: Store, campaign_id: int, operator: str, *, lan: bool = False,
                 allowed_hosts: list[str] | None = None, station: str | None = None,
                 tasks: tuple[str, ...] = ()) -> Console:
    """Take the lease (a UserError names the holder) and build the app; the caller enters
    `console.lease` (heartbeat) for as long as it serves. With `station`, the lease is that
    station's claim on one cell at a time (store/claims.py), beside other stations."""
    from evo0_eval.store import claims, locks
    from evo0_eval.web.app import create_app
    from evo0_eval.web.service import ConsoleService

    with store.session() as s:
        lease = (locks.acquire(s, campaign_id, holder=holder_name(operator)) if station is None
                 else claims.join(s, campaign_id, station, tasks))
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


def serve(store: Store, campaign_id: int, operator: str, *, host: str, port: int, lan: bool,
          echo: Callable[[str], None] = print, station: str | None = None,
          tasks: tuple[str, ...] = ()) -> None:
    import uvicorn

    # Loopback: only requests addressed to this machine's loopback names (DNS rebinding);
    # on the LAN the token guards every request whatever Host it names.
    hosts = None if lan else sorted({"127.0.0.1", "localhost", host})
    console = open_console(store, campaign_id, operator, lan=lan, allowed_hosts=hosts,
                           station=station, tasks=tasks)
    with console.lease:
        url = console_url(host, port, console.token)
        status = console.service.status()
        state = "finished" if status["finished"] else f"{status['pending']} pending"
        echo(f"Console for campaign {campaign_id} ({console.service.name}, {state}) at {url}")
        if console.token:
            echo("Open it on the phone or tablet on this network (scan the code):")
            print_qr(url)
        echo("Ctrl-C stops the console; every saved trial is stored.")
        uvicorn.run(console.app, host=host, port=port, log_level="warning",
                    server_header=False, date_header=False)
