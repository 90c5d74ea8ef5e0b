"""Drivers of the real faces through their public entry points only, so the test survives
refactors behind them: the terminal session and every other command through the CLI in
process (`tests.conftest.cli`: the scripted-input contract of `run`), the web console and
REST API through FastAPI's TestClient on the app `serve` builds, and stations as consoles
that hold cell claims. The truth the blinded faces hide (which policy a trial runs) is read
with plain SQL on the tables, never through the store's modules."""

from __future__ import annotations

import contextlib
import functools
import json
import re
import subprocess
from datetime import datetime
from pathlib import Path

from sqlalchemy import create_engine, text

from tests.model_based.model import Model
from tests.model_based.protocols import STAGES

OPERATOR = "ann"


class Lab:
    """One campaign on one SQLite file: the protocol on disk, the CLI and raw reads."""

    def __init__(self, folder: Path, yaml_text: str):
        self.folder = folder
        self.proto = folder / "matrix.yaml"
        self.proto.write_text(yaml_text)
        self.db = str(folder / "lab.db")
        self.engine = None
        self.cid = 1

    def cli(self, *args: str, input: str | None = None, db: str | None = None):
        return run_cli(*args, "--db", db or self.db, input=input, cwd=self.folder)

    def _engine(self):
        if self.engine is None:
            self.engine = create_engine(f"sqlite:///{self.db}")
        return self.engine

    def sql(self, query: str, **params) -> list[tuple]:
        with self._engine().connect() as c:
            return [tuple(r) for r in c.execute(text(query), params)]

    def close(self) -> None:
        if self.engine is not None:
            self.engine.dispose()

    def plan_rows(self) -> list[tuple]:
        return self.sql(
            "SELECT id, task, condition, level, policy, pair FROM trials "
            "WHERE campaign_id = :c ORDER BY seq",
            c=self.cid,
        )

    def order(self) -> list[int]:
        return [
            r[0]
            for r in self.sql(
                "SELECT id FROM trials WHERE campaign_id = :c ORDER BY seq", c=self.cid
            )
        ]

    def max_trial(self) -> int:
        return self.sql("SELECT max(id) FROM trials")[0][0]

    def status(self) -> dict:
        r = self.cli("status", "--format", "json")
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)

    def export(self, fmt: str = "jsonl", db: str | None = None, campaign: int | None = None):
        return self.cli(
            "export",
            "--campaign",
            str(campaign or self.cid),
            "--format",
            fmt,
            "--out",
            "-",
            db=db,
        )

    def expire_claims(self, station: str) -> None:
        """A station killed: its claim is no longer renewed (as if its lease ran out)."""
        with self._engine().begin() as c:
            c.execute(
                text("UPDATE cell_claims SET expires_at = :t WHERE station = :s"),
                {"t": datetime(2000, 1, 1), "s": station},
            )


@functools.cache
def _command():
    import typer

    from evo0_eval.cli.main import app

    return typer.main.get_command(app)


def run_cli(*args: str, input: str | None, cwd: Path) -> subprocess.CompletedProcess:
    """The CLI in this process, as `main()` runs it (a UserError is its one `error:` line and
    exit 1; any other exception propagates: a traceback is a bug), with the click command
    built once: `tests.conftest.cli` builds it and collects garbage on every call, which a
    test of a few hundred commands cannot afford on two cores."""
    from click.testing import CliRunner

    from evo0_eval.errors import UserError

    with contextlib.chdir(cwd):
        res = CliRunner().invoke(_command(), list(args), input=input, prog_name="evo0-eval")
    stderr, code = res.stderr, res.exit_code
    if isinstance(res.exception, UserError):
        stderr, code = stderr + f"evo0-eval: error: {res.exception}\n", 1
    elif res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return subprocess.CompletedProcess(["evo0-eval", *args], code, res.stdout, stderr)


# ---------------------------------------------------------------------- the terminal


def score_lines(model: Model, tid: int, o: dict, previous: dict | None) -> list[str]:
    """One trial's lines of the scripted-input contract: rollout done, the score, the tags
    (only after a trial that was not a full success), the notes. After an undo in the same
    session the prompts keep the previous answers on Enter: `none` and `-` clear them."""
    kind = model.kind(tid)
    if kind == "binary":
        lines = ["", "y" if o["success"] else "n"]
    elif kind == "rings":
        lines = ["", str(o["score"])]
    else:
        lines = [""]
        for passed in o["stages"]:
            lines.append("y" if passed else "n")
            if not passed:
                break
    top = model.task(model.trials[tid].cell).rings_max
    full = o["success"] is True or (kind == "rings" and o["score"] == top)
    if not full:
        had = bool(previous and previous["tags"])
        lines.append(",".join(o["tags"]) if o["tags"] or not had else "none")
    had_notes = bool(previous and previous["notes"])
    lines.append(o["notes"] if o["notes"] or not had_notes else "-")
    return lines


class TerminalSession:
    """One `run` of the terminal session: actions typed in order, then `quit` (the next
    `run` resumes). The model is told each action as it is typed; `check` compares what the
    session printed with what the model expected it to do."""

    def __init__(self, lab: Lab, model: Model):
        self.lab, self.model = lab, model
        self.lines: list[str] = []
        self.saved: list[int] = []
        self.undone: list[int] = []
        self.invalid: list[int] = []
        self.previous: dict[int, dict] = {}
        self.errors: list[str] = []  # the error lines the actions typed must print

    def record(self, tid: int, outcome: dict) -> None:
        self.lines += score_lines(self.model, tid, outcome, self.previous.pop(tid, None))
        self.model.record(tid, outcome)
        self.saved.append(tid)

    def invalidate(self, tid: int, reason: str) -> None:
        self.lines.append(f"invalid {reason}")
        self.model.invalidate(tid, reason, self.lab.max_trial() + 1 + len(self.invalid))
        self.invalid.append(tid)

    def undo(self) -> int | None:
        self.lines.append("undo")
        last = self.model.last_written()
        if last is not None:
            self.previous[last] = dict(self.model.trials[last].outcome)
            self.model.undo(last)
            self.undone.append(last)
        else:
            self.errors.append("error: nothing to undo yet")
        return last

    def run(self):
        text_in = "".join(line + "\n" for line in [*self.lines, "quit"])
        r = self.lab.cli("run", str(self.lab.proto), "--operator", OPERATOR, input=text_in)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr
        errors = [ln for ln in r.stderr.splitlines() if "error:" in ln]
        assert errors == self.errors, (text_in, r.stderr, r.stdout[-3000:])
        got = [int(x) for x in re.findall(r"^Saved\. Trial (\d+):", r.stdout, re.M)]
        assert got == self.saved, (got, self.saved, r.stdout[-3000:])
        undone = [int(x) for x in re.findall(r"Undone: trial (\d+) ", r.stdout)]
        assert undone == self.undone, (undone, self.undone)
        marked = [int(x) for x in re.findall(r"^Trial (\d+) marked invalid", r.stdout, re.M)]
        assert marked == self.invalid, (marked, self.invalid)
        return r


# ---------------------------------------------------------------------- the web console


def api_score(model: Model, tid: int, o: dict):
    kind = model.kind(tid)
    if kind == "binary":
        return bool(o["success"])
    if kind == "rings":
        return int(o["score"])
    return list(o["stages"])


def open_console(lab: Lab, store, operator: str, station: str | None = None):
    """The console `serve` runs (its lease or station claim taken) and a TestClient on it."""
    from fastapi.testclient import TestClient

    from evo0_eval.web import serve

    con = serve.open_console(store, lab.cid, operator, station=station)
    client = TestClient(con.app)
    client.__enter__()
    return con, client


def close_console(con, client) -> None:
    with contextlib.suppress(Exception):
        client.__exit__(None, None, None)
    con.lease.release()


def open_store(db: str):
    try:
        from evo0_eval.store import open_store as opener
    except ImportError:  # before the store's modules were grouped (the mutation checks)
        from evo0_eval.store.db import open_store as opener
    return opener(db)


def stages_of(o: dict) -> list[str] | None:
    return None if o["stages"] is None else list(STAGES)
