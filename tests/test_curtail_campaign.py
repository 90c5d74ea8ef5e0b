"""`stopping: {rule: curtail}` in a running operator campaign: once no completion of the
remaining pairs can change the fixed sign test's verdict, the cell stops and its remaining
trials are skipped (recomputed from the stored outcomes, like the other rules)."""

from __future__ import annotations

import json

from evo0_eval.protocol import load_protocol
from evo0_eval.protocol.analysis_plan import Stopping
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from tests.conftest import cli, write
from tests.test_stopping import PROTO, _answers


def test_a_decided_curtailed_cell_skips_its_remaining_trials(tmp_path):
    path = write(tmp_path / "seq.yaml", PROTO.format(rule="curtail", blind="false"))
    assert load_protocol(path).protocol.stopping.rule == "curtail"
    db = str(tmp_path / "t.db")
    r = cli("run", str(path), "--db", db, input=_answers(path, {"evo0": True, "pi0": False}, db))
    assert r.returncode == 0, r.stderr
    decided = [ln for ln in r.stdout.splitlines() if "DECIDED after" in ln]
    # 13 wins of 16: even 3 more losses leave 2 P(Bin(16, 1/2) >= 13) = 0.021 <= 0.05
    assert decided == ["DECIDED after 13 pairs: evo0 is better; the cell stops"]
    st = json.loads(cli("status", "--db", db, "--format", "json").stdout)
    cell = st["cells"][0]
    assert cell["decision"] == "better" and cell["done"] == 26 and cell["skipped"] == 6
    with open_store(db, create=False).session() as s:
        (dec,) = [e for e in s.query(m.Event).all() if e.kind == "decision"]
        assert dec.payload["rule"] == "curtail" and dec.payload["p_value"] < 0.05


def test_a_tied_curtailed_cell_stops_as_soon_as_it_cannot_reject(tmp_path):
    path = write(tmp_path / "seq.yaml", PROTO.format(rule="curtail", blind="true"))
    db = str(tmp_path / "t.db")
    r = cli("run", str(path), "--db", db, input=_answers(path, {"evo0": True, "pi0": True}, db))
    assert r.returncode == 0, r.stderr
    # all concordant: after 4 ties, 12 wins of 12 would still reject (2/4096); after 5, 11 of
    # 11 would too (2/2048 = 0.001): futility comes when even r wins of r cannot (r <= 5)
    assert "FUTILE: cannot be decided by 16 pairs" in r.stdout
    st = json.loads(cli("status", "--db", db, "--format", "json").stdout)
    assert st["cells"][0]["decision"] == "futile" and st["cells"][0]["skipped"] > 0


def test_curtail_takes_no_looks():
    assert Stopping(rule="curtail").active
    try:
        Stopping(rule="curtail", looks=[0.5, 1.0])
    except ValueError as e:
        assert "looks are for rule: group-sequential only" in str(e)
    else:
        raise AssertionError("looks accepted")
