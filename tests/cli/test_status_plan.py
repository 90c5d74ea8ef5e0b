"""`status` reads the pinned plan as plain JSON (protocol.stored): the same counts and
decisions as through the validated protocol, and a start without the protocol schema."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from evo0_eval import blinding
from evo0_eval.store.reads import summary
from evo0_eval.store.schema.db import open_store
from tests.conftest import PROTOCOLS, SMALL, cli, write
from tests.report.conftest import paper_outcome, record_all

STOPPING = SMALL.replace(
    '    setup: "Can on sticker {initial}."\n',
    '    setup: "Can on sticker {initial}."\n    stopping: {rule: anytime, n_max: 2}\n',
)


def _both_ways(db: str, monkeypatch) -> tuple[dict, dict]:
    with open_store(db, create=False) as store, store.session() as s:
        plain = blinding.status(s, None)
        with monkeypatch.context() as mp:
            mp.setattr(summary, "stored_plan", lambda text: None)  # force the validated path
            full = blinding.status(s, None)
    return plain, full


def _some_invalid(trial):  # every seventh trial invalidated (and replaced), the rest pending
    return "invalid" if trial.seq % 7 == 0 else None


@pytest.mark.parametrize("which", ["realworld", "robustness"])
def test_status_is_the_same_through_the_plain_plan(which, tmp_path, monkeypatch):
    db = f"sqlite:///{tmp_path / 'trials.db'}"
    record_all(
        db, PROTOCOLS / f"{which}.yaml", _some_invalid if which == "robustness" else paper_outcome
    )
    plain, full = _both_ways(db, monkeypatch)
    assert plain == full
    assert {c["decision"] for c in plain["cells"]} <= {"continue", "complete"}
    assert plain["planned"] == sum(c["planned"] for c in plain["cells"]) > 0


def test_a_stopping_rule_still_takes_the_validated_protocol(tmp_path, monkeypatch):
    db = f"sqlite:///{tmp_path / 'trials.db'}"
    record_all(db, write(tmp_path / "p.yaml", STOPPING), lambda t: None)
    calls = []
    real = summary.lookups.campaign_protocol
    monkeypatch.setattr(summary.lookups, "campaign_protocol", lambda c: calls.append(c) or real(c))
    with open_store(db, create=False) as store, store.session() as s:
        data = blinding.status(s, None)
    assert calls and {c["decision"] for c in data["cells"]} == {"continue"}


def test_status_starts_without_the_protocol_schema(tmp_path):
    db = f"sqlite:///{tmp_path / 'trials.db'}"
    record_all(db, PROTOCOLS / "realworld.yaml", paper_outcome)
    code = (
        "import sys\n"
        "from evo0_eval.cli.main import main\n"
        f"sys.argv = ['evo0-eval', 'status', '--db', {db!r}, '--format', 'json']\n"
        "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        "heavy = ('evo0_eval.protocol.schema', 'evo0_eval.protocol.loader', 'yaml', 'scipy',"
        " 'evo0_eval.stats', 'sqlalchemy.dialects.postgresql')\n"
        "print(sorted(m for m in heavy if m in sys.modules), file=sys.stderr)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["done"] == 150
    assert res.stderr.strip().splitlines()[-1] == "[]", res.stderr
    assert cli("status", "--db", db).returncode == 0
