"""`report --sim-twin CAMPAIGN` end to end: a real campaign and a sim-like twin campaign
recorded through the store's public functions; the PPI++ rows are checked against
stats.ppi on the pairs built here by hand, and a twin of another protocol is one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evo0_eval.scoring import Outcome
from evo0_eval.stats.binary import wilson
from evo0_eval.stats.ppi import ppi_difference, ppi_mean
from tests.conftest import write
from tests.report.conftest import invoke, record_all

PROTO = """\
name: {name}
version: "1"
seed: 3
blinding: false
policies: {{baseline: pi0, compare: [evo0]}}
tasks:
  - {{id: peg, title: Peg, instruction: insert, trials: {n}}}
"""
OTHER = """\
name: other
version: "1"
seed: 3
blinding: false
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: drawer, title: Drawer, instruction: open, trials: 12}
"""
RATE = {"pi0": 0.3, "evo0": 0.7}


def _hard(i: int) -> float:
    """How hard initial condition i is (shared by real and sim: their correlation)."""
    return float(np.random.default_rng(i).random())


def real(t) -> Outcome:
    return Outcome(success=_hard(t.initial_index) < RATE[t.policy])


def twin(t) -> Outcome:
    # the twin is biased (succeeds more) and noisy, but ranks initial conditions the same way
    noise = np.random.default_rng(1000 + t.initial_index).normal(0, 0.1)
    return Outcome(success=_hard(t.initial_index) + noise < RATE[t.policy] + 0.15)


@pytest.fixture
def dbs(tmp_path):
    db = f"sqlite:///{tmp_path / 'r.db'}"
    rid = record_all(db, write(tmp_path / "real.yaml", PROTO.format(name="real", n=12)), real)
    tid = record_all(db, write(tmp_path / "sim.yaml", PROTO.format(name="sim", n=60)), twin)
    oid = record_all(db, write(tmp_path / "other.yaml", OTHER), real)
    return db, rid, tid, oid


def _expected(policy: str):
    y = [float(bool(real(_T(i, policy)).success)) for i in range(12)]
    f_all = [float(bool(twin(_T(i, policy)).success)) for i in range(60)]
    return ppi_mean(y, f_all[:12], f_all[12:]), y


class _T:
    def __init__(self, i, policy):
        self.initial_index, self.policy, self.task = i, policy, "peg"


def test_report_sim_twin_json(dbs):
    db, rid, tid, _ = dbs
    res = invoke(
        "report",
        "--db",
        db,
        "--campaign",
        str(rid),
        "--sim-twin",
        str(tid),
        "--format",
        "json",
        "--out",
        "-",
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    rows = {r["policy"]: r for r in data["sim_assisted"]}
    assert set(rows) == {"pi0", "evo0", "evo0 - pi0"}
    for policy in ("pi0", "evo0"):
        e, y = _expected(policy)
        r = rows[policy]
        assert (r["task"], r["condition"], r["level"], r["twin_campaign"]) == (
            "peg",
            None,
            None,
            tid,
        )
        assert r["estimate"] == pytest.approx(e.estimate)
        assert (r["ci_low"], r["ci_high"]) == pytest.approx((e.ci_low, e.ci_high))
        assert (r["classic_ci_low"], r["classic_ci_high"]) == pytest.approx(wilson(int(sum(y)), 12))
        assert r["effective_trials"] == pytest.approx(e.effective_trials)
        assert r["effective_trials"] > 12  # the twin is informative here
        assert r["label"] == "sim-assisted (PPI++), exploratory"
    d = ppi_difference(_expected("evo0")[0], _expected("pi0")[0])
    assert rows["evo0 - pi0"]["estimate"] == pytest.approx(d.estimate)
    assert rows["evo0 - pi0"]["ci_low"] == pytest.approx(d.ci_low)
    # the pre-registered primary is untouched by the twin
    plain = json.loads(
        invoke(
            "report", "--db", db, "--campaign", str(rid), "--format", "json", "--out", "-"
        ).stdout
    )
    assert plain["pooled"] == data["pooled"] and plain["comparisons"] == data["comparisons"]
    assert plain["sim_assisted"] == []


def test_report_sim_twin_text_is_labelled(dbs):
    db, rid, tid, _ = dbs
    res = invoke(
        "report",
        "--db",
        db,
        "--campaign",
        str(rid),
        "--sim-twin",
        str(tid),
        "--format",
        "md",
        "--out",
        "-",
    )
    assert res.returncode == 0, res.stderr
    assert "sim-assisted (PPI++), exploratory" in res.stdout
    assert "worth" in res.stdout


def test_sim_twin_of_another_protocol_is_one_line(dbs):
    db, rid, _, oid = dbs
    res = invoke("report", "--db", db, "--campaign", str(rid), "--sim-twin", str(oid))
    assert res.returncode == 1
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--sim-twin" in lines[0] and "not a twin" in lines[0]
    assert "Traceback" not in res.stderr
    res = invoke("report", "--db", db, "--campaign", str(rid), "--sim-twin", "999")
    assert res.returncode == 1 and "Traceback" not in res.stderr


def test_analysis_sim_twin_in_the_protocol(tmp_path):
    """`analysis: {sim_twin: ID}` declares the twin before the data; the report uses it
    without the flag, and the protocol without it keeps its canonical form."""
    from evo0_eval.protocol.loader import load_protocol

    db = f"sqlite:///{tmp_path / 'a.db'}"
    tid = record_all(db, write(tmp_path / "sim.yaml", PROTO.format(name="sim", n=60)), twin)
    text = PROTO.format(name="real", n=12) + f"analysis: {{sim_twin: {tid}}}\n"
    rid = record_all(db, write(tmp_path / "real.yaml", text), real)
    res = invoke("report", "--db", db, "--campaign", str(rid), "--format", "json", "--out", "-")
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)["sim_assisted"]
    assert {r["policy"] for r in rows} == {"pi0", "evo0", "evo0 - pi0"}
    assert all(r["twin_campaign"] == tid for r in rows)
    text = PROTO.format(name="real", n=12) + "analysis: {alpha: 0.05}\n"
    plain = load_protocol(write(tmp_path / "p.yaml", text))
    assert "sim_twin" not in plain.canonical_json
    declared = load_protocol(tmp_path / "real.yaml")
    assert f'"sim_twin":{tid}' in declared.canonical_json.replace(" ", "")


def test_hidden_twin_is_refused(tmp_path):
    """A blinded, unfinished twin is refused in one line, like any hidden campaign."""
    from evo0_eval.protocol.loader import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes import lifecycle

    db = f"sqlite:///{tmp_path / 'h.db'}"
    rid = record_all(db, write(tmp_path / "real.yaml", PROTO.format(name="real", n=12)), real)
    blinded = PROTO.format(name="sim", n=60).replace("blinding: false\n", "")
    store = open_store(db)
    with store.session() as s:
        tid = lifecycle.create_campaign(s, load_protocol(write(tmp_path / "sim.yaml", blinded))).id
    store.close()
    res = invoke("report", "--db", db, "--campaign", str(rid), "--sim-twin", str(tid))
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert "--sim-twin" in res.stderr
