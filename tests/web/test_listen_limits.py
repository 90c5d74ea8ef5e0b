"""Listening (issue 26, item 4 and item 10's console parts): any bind that is not
loopback-only needs the token, `--host` is honoured with `--lan`, a client's bytes never
cause a 500 (non-ASCII tokens and CSRF values, ids past the database's range), and the
body, header and connection limits hold: the body in-process, the headers on a real
loopback socket."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from tests.conftest import write
from tests.web.conftest import PROTOCOL


@pytest.fixture
def lan_console(tmp_path):
    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.web.serve import open_console

    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "small.yaml", PROTOCOL)))
    con = open_console(store, camp.id, "tester", lan=True)
    yield con
    con.lease.release()
    store.close()


def _client(app):
    from fastapi.testclient import TestClient

    return TestClient(app, raise_server_exceptions=False)


def test_a_non_ascii_token_or_csrf_value_is_refused_never_a_500(lan_console):
    c = _client(lan_console.app)
    assert c.get("/?token=é").status_code == 401
    assert c.get("/api/v1/next?token=%ff").status_code == 401
    assert c.get("/api/v1/next", headers={"authorization": "Bearer é".encode()}).status_code == 401
    assert c.get("/api/v1/next", headers={"cookie": "evo0_token=é".encode()}).status_code == 401
    auth = {"authorization": f"Bearer {lan_console.token}"}
    assert c.get("/", headers=auth).status_code == 200  # sets the session cookie
    for value in ("é", "%ff", "%C3%A9"):
        r = c.post(
            "/trials/1/start",
            headers={**auth, "content-type": "application/x-www-form-urlencoded"},
            content=f"csrf={value}",
        )
        assert r.status_code == 403, (value, r.status_code, r.text[:200])
    form = {**auth, "content-type": "application/x-www-form-urlencoded"}
    assert c.post("/trials/1/start", headers=form, content=b"csrf=\xff\xfe").status_code == 403
    r = c.post("/trials/1/start", headers=auth, files={"csrf": ("x.txt", b"abc")})
    assert r.status_code == 403  # a file where the CSRF value belongs


def test_an_id_past_the_database_range_is_422_not_a_500(lan_console):
    c = _client(lan_console.app)
    auth = {"authorization": f"Bearer {lan_console.token}"}
    for url in ("/?saved=99999999999999999999999", "/?undone=" + "9" * 5000):
        r = c.get(url, headers=auth)
        assert r.status_code == 422 and "out of range" in r.json()["detail"], r.text[:200]
    r = c.post("/api/v1/trials/99999999999999999999/invalid", headers=auth, json={"reason": "x"})
    assert r.status_code == 422 and r.json() == {"detail": "trial: is out of range"}


def test_a_body_over_the_limit_is_413_before_any_handler_reads_it(lan_console):
    limit = 1 << 20  # README: "Console limits"
    c = _client(lan_console.app)
    auth = {"authorization": f"Bearer {lan_console.token}", "content-type": "application/json"}
    big = b'{"reason": "' + b"x" * limit + b'"}'
    r = c.post("/api/v1/trials/1/invalid", headers=auth, content=big)
    assert r.status_code == 413 and "limit of 1048576 bytes" in r.json()["detail"]

    def chunked():  # no Content-Length: counted as it streams
        for _ in range(limit // 65536 + 2):
            yield b"x" * 65536

    r = c.post("/api/v1/trials/1/invalid", headers=auth, content=chunked())
    assert r.status_code == 413
    r = c.post("/api/v1/trials/1/invalid", headers={**auth, "content-length": "12x"}, content=b"{}")
    assert r.status_code == 400
    r = c.get("/api/v1/next", headers=auth)
    assert r.status_code == 200 and r.json()["trial"] == 1  # nothing was stored
    r = c.post("/api/v1/trials/1/invalid", headers=auth, json={"reason": "r" * 400})
    assert r.status_code == 200, r.text  # an ordinary body still passes


def _serve_in_process(monkeypatch, capsys, tmp_path, **options):
    """Run `serve` as the CLI does, with uvicorn.run replaced by a probe that answers
    requests on the app `serve` built (while the lease is held) and records its options."""
    import uvicorn
    from fastapi.testclient import TestClient

    from evo0_eval.cli.serve_cmds import serve

    seen: dict = {}

    def fake_run(app, **kwargs):
        printed = capsys.readouterr().out
        seen.update(kwargs, printed=printed)
        c = TestClient(app, base_url="http://localhost")
        seen["plain"] = c.get("/api/v1/next").status_code
        token = printed.split("?token=")[1].split()[0] if "?token=" in printed else None
        if token:
            seen["tokened"] = c.get(
                "/api/v1/next", headers={"authorization": f"Bearer {token}"}
            ).status_code

    monkeypatch.setattr(uvicorn, "run", fake_run)
    proto = write(tmp_path / "small.yaml", PROTOCOL)
    serve(
        protocol=str(proto),
        campaign=None,
        db=str(tmp_path / "s.db"),
        port=8765,
        operator="ana",
        station=None,
        tasks=None,
        allow_include_outside=False,
        **options,
    )
    return seen


def test_a_bind_beyond_loopback_needs_the_token_even_without_lan(monkeypatch, capsys, tmp_path):
    seen = _serve_in_process(monkeypatch, capsys, tmp_path, host="0.0.0.0", lan=False)
    assert seen["host"] == "0.0.0.0"
    assert seen["plain"] == 401, "a client naming Host: localhost wrote without a token"
    assert seen["tokened"] == 200
    from evo0_eval.web.limits import LIMITS

    assert seen["limit_concurrency"] == LIMITS.connections
    assert seen["timeout_keep_alive"] == LIMITS.keep_alive_s
    assert seen["h11_max_incomplete_event_size"] == LIMITS.header_bytes


def test_lan_honours_host_and_loopback_stays_tokenless(monkeypatch, capsys, tmp_path):
    seen = _serve_in_process(monkeypatch, capsys, tmp_path, host="127.0.0.1", lan=True)
    assert seen["host"] == "127.0.0.1"
    assert seen["plain"] == 401 and seen["tokened"] == 200
    seen = _serve_in_process(monkeypatch, capsys, tmp_path / "b", host=None, lan=True)
    assert seen["host"] == "0.0.0.0" and seen["plain"] == 401
    seen = _serve_in_process(monkeypatch, capsys, tmp_path / "c", host=None, lan=False)
    assert seen["host"] == "127.0.0.1" and seen["plain"] == 200 and "tokened" not in seen


@pytest.fixture
def live(console):
    """A real uvicorn server on 127.0.0.1 with `serve`'s options (a short header deadline)."""
    import uvicorn

    from evo0_eval.web.limits import Limits, uvicorn_options

    con, _ = console
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    opts = uvicorn_options("127.0.0.1", port, Limits(header_timeout_s=0.3))
    server = uvicorn.Server(uvicorn.Config(con.app, **opts))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    for _ in range(600):  # bounded wait for startup, not a timing assertion
        if server.started:
            break
        time.sleep(0.05)
    assert server.started
    yield port
    server.should_exit = True
    thread.join(30)
    sock.close()


def _closed_by_server(port: int, sent: bytes) -> bytes:
    """Send `sent`, then read until the server closes (the socket timeout only bounds a
    failing test)."""
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        if sent:
            s.sendall(sent)
        got = b""
        while chunk := s.recv(65536):
            got += chunk
        return got


def test_headers_that_never_finish_are_cut_off_and_oversized_ones_refused(live):
    assert _closed_by_server(live, b"") == b""
    assert _closed_by_server(live, b"GET /api/v1/status HTTP/1.1\r\nHost: localhost\r\n") == b""
    huge = (
        b"GET / HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\nX-Big: "
        + b"a" * (20 << 10)
        + b"\r\n\r\n"
    )
    assert _closed_by_server(live, huge).startswith(b"HTTP/1.1 431 ")
    ok = _closed_by_server(
        live, b"GET /api/v1/status HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n"
    )
    assert ok.startswith(b"HTTP/1.1 200 ")
