"""tests/pg.py finds runuser and initdb outside $PATH: a root shell reached by `su` without
`-` (or `env -i PATH=/usr/bin:/bin`) lacks /usr/sbin, where Debian keeps runuser, and the
PostgreSQL tests used to error there instead of starting the server."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from tests import pg


def _tool(folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    exe = folder / name
    exe.write_text("#!/bin/sh\nexit 0\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


@pytest.fixture
def sbin_only(tmp_path, monkeypatch) -> Path:
    """A PATH with nothing on it, and a stand-in for /usr/sbin holding runuser and initdb."""
    empty, sbin = tmp_path / "bin", tmp_path / "sbin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    monkeypatch.setattr(pg, "SYSTEM_DIRS", (str(sbin),))
    monkeypatch.setattr(pg, "PG_BIN_DIRS", [])
    return sbin


def test_runuser_is_found_in_a_system_folder_missing_from_path(sbin_only):
    runuser = _tool(sbin_only, "runuser")
    assert pg.find_tool("runuser") == str(runuser)
    assert pg.find_tool("no-such-tool") is None


def test_initdb_and_pg_ctl_are_found_outside_path(sbin_only):
    assert pg.pg_bin() is None
    _tool(sbin_only, "initdb")
    assert pg.pg_bin() is None  # pg_ctl must sit beside it
    _tool(sbin_only, "pg_ctl")
    assert pg.pg_bin() == sbin_only


def test_the_server_runs_initdb_through_the_runuser_it_found(sbin_only, monkeypatch):
    runuser = _tool(sbin_only, "runuser")
    monkeypatch.setattr(pg.os, "geteuid", lambda: 0)
    calls = []
    monkeypatch.setattr(pg.subprocess, "run", lambda cmd, **kw: calls.append(cmd))
    server = pg.PgServer(sbin_only)
    try:
        server._run("initdb", "-D", "x")
    finally:
        os.rmdir(server.root)
    assert calls == [[str(runuser), "-u", "postgres", "--", str(sbin_only / "initdb"), "-D", "x"]]


@pytest.mark.skipif(
    os.geteuid() != 0 or not Path("/usr/sbin/runuser").exists(),
    reason="only a root shell on a system with /usr/sbin/runuser",
)
def test_the_real_runuser_is_found_with_a_plain_path(monkeypatch):
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    assert pg.find_tool("runuser") in ("/usr/sbin/runuser", "/sbin/runuser")
