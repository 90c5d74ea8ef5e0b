"""The report flags a disturbance cell whose outcomes equal its base cell trial for trial
("this disturbance changed nothing for policy X"), and only such cells."""

from __future__ import annotations

import json

from evo0_eval.protocol.loader import load_protocol
from evo0_eval.store.reads.unchanged import unchanged_cells
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes.bulk import insert_campaign
from evo0_eval.transfer.importer import validate_file
from tests.conftest import write
from tests.report.conftest import invoke

PROTOCOL = """\
name: disturbed
version: "1"
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: can, title: Can, instruction: put the can, trials: 4}
conditions:
  - {id: base, title: Base}
  - id: cloth
    title: Cloth
    levels: [{id: blue, title: Blue}, {id: red, title: Red}]
"""
BASE = "ynyn"
# pi0/blue: identical to base; pi0/red: same count, different trials; evo0/blue: one trial less
OUTCOMES = {
    ("base", "base", "pi0"): BASE,
    ("cloth", "blue", "pi0"): BASE,
    ("cloth", "red", "pi0"): "nyny",
    ("base", "base", "evo0"): "yyyy",
    ("cloth", "blue", "evo0"): "yyy",
    ("cloth", "red", "evo0"): "yyyn",
}


def _db(tmp_path, db_url) -> str:
    write(tmp_path / "p.yaml", PROTOCOL)
    lines = ["task,condition,level,policy,initial,success"]
    for (cond, level, policy), marks in OUTCOMES.items():
        lines += [f"can,{cond},{level},{policy},{i + 1},{m}" for i, m in enumerate(marks)]
    f = write(tmp_path / "t.csv", "\n".join(lines) + "\n")
    loaded = load_protocol(tmp_path / "p.yaml")
    store = open_store(db_url)
    with store.session() as s:
        insert_campaign(s, loaded, validate_file(f, loaded.protocol), source=str(f))
    store.close()
    return db_url


def test_only_the_identical_cell_is_found(tmp_path, db_url):
    db = _db(tmp_path, db_url)
    store = open_store(db)
    with store.session() as s:
        assert unchanged_cells(s, 1, "base") == [("can", "cloth", "blue", "pi0", 4)]
    store.close()


def test_report_notes_say_so(tmp_path, db_url):
    db = _db(tmp_path, db_url)
    res = invoke("report", "--db", db, "--format", "json", "--out", "-")
    assert res.returncode == 0, res.stdout + res.stderr
    notes = [n for n in json.loads(res.stdout)["notes"] if "changed nothing" in n]
    assert notes == [
        "disturbed: can/cloth/blue: this disturbance changed nothing for policy "
        "pi0 (its 4 outcomes equal the base cell's trial for trial)"
    ]
