"""`evo0-eval serve` as a real process: --lan prints a tokened URL and a QR code, every
request without the token is 401, and Ctrl-C releases the campaign's lease for `run`."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys

import httpx
import pytest

from tests.conftest import cli, write
from tests.web.conftest import PROTOCOL


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_serve_lan_token_qr_and_lease_release(tmp_path):
    proto = write(tmp_path / "small.yaml", PROTOCOL)
    db = str(tmp_path / "t.db")
    port = free_port()
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "evo0_eval",
            "serve",
            str(proto),
            "--db",
            db,
            "--lan",
            "--port",
            str(port),
            "--operator",
            "ana",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        lines = []
        while "Ctrl-C stops" not in (line := p.stdout.readline()):
            assert line, "serve exited early:\n" + "".join(lines)
            lines.append(line)
        out = "".join(lines)
        token = re.search(r"\?token=([\w-]+)", out).group(1)
        assert "Campaign 1 created" in out and "12 pending" in out
        assert sum("█" in ln or "▀" in ln or "▄" in ln for ln in lines) >= 10  # the QR code
        base = f"http://127.0.0.1:{port}"
        assert httpx.get(base + "/api/v1/next").status_code == 401
        r = httpx.get(base + "/api/v1/next", headers={"authorization": f"Bearer {token}"})
        assert r.status_code == 200 and r.json()["trial"] == 1
        held = cli("run", str(proto), "--db", db, input="")
        assert held.returncode == 1 and "web console (ana)" in held.stderr
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=30)
        p.stdout.close()
    resumed = cli("run", str(proto), "--db", db, input="quit\n")
    assert "Resuming campaign 1" in resumed.stdout, resumed.stderr


@pytest.mark.slow
def test_help_does_not_import_the_web_stack():
    code = (
        "import sys; from evo0_eval.cli.main import app; "
        "print([m for m in ('fastapi', 'starlette', 'uvicorn', 'jinja2', 'qrcode', 'multipart') "
        "if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "[]", out.stderr
    r = cli("serve", "--help")
    assert r.returncode == 0 and "--lan" in r.stdout and "--campaign" in r.stdout
