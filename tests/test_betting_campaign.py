"""`stopping: {rule: betting}` in a running operator campaign (issue 23 section 2): the
partial credit of a ring or staged score decides the cell (a staged cell where neither
policy ever completes the last stage still stops once one of them passes more stages), the
remaining trials are skipped, and the decision is the replay of the stored outcomes."""

from __future__ import annotations

import json

from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.stats.betting import run_betting
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lookups
from tests.conftest import cli, write

PROTO = """\
name: bet
version: 1
seed: 5
blinding: false
policies: {{baseline: pi0, compare: [evo0]}}
stopping: {{rule: betting, n_max: 16}}
tasks:
  - {{id: t, title: T, instruction: do it, trials: 16, score: {score}}}
"""
RINGS = "{kind: rings, max: 5}"
STAGES = "{kind: stages, stages: [picked, placed]}"


def _answers(path, answer: dict[str, str], db: str) -> str:
    """stdin for every planned trial: Enter, the policy's score answers, no tags, no notes."""
    store = open_store(db)
    camp = open_campaign(store, load_protocol(path))
    with store.session() as s:
        order = lookups.pending_trials(s, camp.id)
    return "".join(f"\n{answer[t.policy]}\n\n\n" for t in order)


def _run(tmp_path, score: str, answer: dict[str, str]):
    path = write(tmp_path / "bet.yaml", PROTO.format(score=score))
    db = str(tmp_path / "t.db")
    r = cli("run", str(path), "--db", db, input=_answers(path, answer, db))
    assert r.returncode == 0, r.stderr
    st = json.loads(cli("status", "--db", db, "--format", "json").stdout)
    return r, st["cells"][0], db


def _decision(db):
    with open_store(db, create=False).session() as s:
        (dec,) = [e for e in s.query(m.Event).all() if e.kind == "decision"]
        return dec.payload


def test_a_ring_cell_stops_on_its_score_differences(tmp_path):
    # ring 5 against ring 1 every pair: X = 4/5, K crosses 1/alpha = 20 at pair 9
    assert run_betting([0.8] * 16, 16, 0.05).pairs == 9
    r, cell, db = _run(tmp_path, RINGS, {"evo0": "5", "pi0": "1"})
    decided = [ln for ln in r.stdout.splitlines() if "DECIDED after" in ln]
    assert decided == ["DECIDED after 9 pairs: evo0 is better; the cell stops"]
    assert cell["decision"] == "better" and cell["done"] == 18 and cell["skipped"] == 14
    dec = _decision(db)
    assert dec["rule"] == "betting" and dec["pairs"] == 9 and dec["statistic"] >= 20
    assert dec["p_value"] == dec["ville_p"] <= 0.05


def test_a_staged_cell_counts_the_stages_passed_not_only_the_overall_success(tmp_path):
    # neither policy ever places (overall success 0 vs 0: every pair a tie for the sign
    # rules), but evo0 always picks: X = 1/2 per pair, K crosses 20 at pair 14
    assert run_betting([0.5] * 16, 16, 0.05).pairs == 14
    r, cell, db = _run(tmp_path, STAGES, {"evo0": "y\nn", "pi0": "n"})
    assert "DECIDED after 14 pairs: evo0 is better; the cell stops" in r.stdout
    assert cell["decision"] == "better" and cell["skipped"] == 4
    assert _decision(db)["wins"] == 0  # no pair differs in overall success


def test_tied_ring_scores_never_decide(tmp_path):
    r, cell, _ = _run(tmp_path, RINGS, {"evo0": "3", "pi0": "3"})
    assert "DECIDED" not in r.stdout
    assert cell["decision"] == "futile" and cell["skipped"] > 0
