"""The report's rater agreement section and `analysis.primary_rater` (issue 24 section 2):
kappa and the disagreements by trial in text and JSON, the report's refusal of a hidden
campaign kept, and a rater-primary analysis that leaves unreviewed trials out and says so."""

from __future__ import annotations

import json

import pytest

from evo0_eval.scoring import Outcome
from evo0_eval.service.review import ReviewService
from evo0_eval.store.reads import reviews as review_reads
from evo0_eval.store.schema.db import open_store
from tests.conftest import cli, write

PROTO = """\
name: agree
version: 1
seed: 5
policies: {baseline: orca, compare: [heron]}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 4, setup: "sticker {initial}"}
"""
RATED = PROTO.replace("tasks:", "analysis: {primary_rater: bea}\ntasks:")


def campaign(tmp_path, text: str = PROTO, finish: bool = True) -> str:
    """ann scores every trial a success (all 8, or 6 and stops: still hidden)."""
    proto = write(tmp_path / "agree.yaml", text)
    db = str(tmp_path / "t.db")
    script = "\ny\n\n" * (8 if finish else 6) + ("" if finish else "quit\n")
    r = cli("run", str(proto), "--db", db, "--operator", "ann", input=script)
    assert r.returncode == 0, r.stderr
    return db


def rate(db: str, rater: str, verdicts: dict[int, bool]) -> None:
    """`rater` reviews the trials in `verdicts` (trial id -> success), in the rater's order."""
    with open_store(db) as store:
        svc = ReviewService(store, 1, rater, seed=1)
        svc.open()
        with store.session() as s:
            slots = review_reads.order(s, 1, rater)
        for slot in slots:
            if slot.trial_id in verdicts:
                svc.record(slot.code, Outcome(success=verdicts[slot.trial_id]))


def report_json(db: str, tmp_path) -> dict:
    out = tmp_path / "out"
    r = cli("report", "--db", db, "--format", "json", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return json.loads((out / "report.json").read_text())


def hand_kappa(first: list[bool], second: list[bool]) -> float:
    n = len(first)
    po = sum(a == b for a, b in zip(first, second)) / n
    pe = sum(
        (sum(a == c for a in first) / n) * (sum(b == c for b in second) / n) for c in (True, False)
    )
    return (po - pe) / (1 - pe)


def test_agreement_and_disagreements_in_json_and_text(tmp_path):
    db = campaign(tmp_path)
    # bea fails trials 2 and 5; cy agrees everywhere but reviews only four
    rate(db, "bea", {t: t not in (2, 5) for t in range(1, 9)})
    rate(db, "cy", {1: True, 2: True, 3: True, 4: True})
    data = report_json(db, tmp_path)
    rows = {r["rater"]: r for r in data["agreement"]}
    assert set(rows) == {"bea", "cy"}
    bea = rows["bea"]
    assert (bea["scale"], bea["metric"], bea["weights"], bea["n"]) == (
        "binary",
        "success",
        "none",
        8,
    )
    assert bea["agreement"] == pytest.approx(6 / 8)
    # the operator gave one category only: chance agreement is the rater's success share
    assert bea["kappa"] == pytest.approx(
        hand_kappa([True] * 8, [t not in (2, 5) for t in range(1, 9)])
    )
    assert rows["cy"]["kappa"] is None and rows["cy"]["undefined"]  # both constant: undefined
    assert [(d["trial"], d["rater"], d["first"], d["second"]) for d in data["disagreements"]] == [
        (2, "bea", "success", "failure"),
        (5, "bea", "success", "failure"),
    ]
    # the operator's analysis is untouched by any review
    assert sum(c["n"] for c in data["cells"]) == 8
    assert all(c["value"] == 1.0 for c in data["cells"])
    text = cli("report", "--db", db, "--out", str(tmp_path / "o2"))
    assert text.returncode == 0, text.stderr
    assert (
        "rater agreement" in text.stdout and "trials the raters scored differently" in text.stdout
    )
    assert "undefined" in text.stdout


def test_a_hidden_campaign_refuses_the_agreement_with_the_report(tmp_path):
    db = campaign(tmp_path, finish=False)
    rate(db, "bea", {1: False, 2: True})
    r = cli(
        "report", "--db", db, "--campaign", "1", "--format", "json", "--out", str(tmp_path / "o")
    )
    assert r.returncode == 1 and "blinded and unfinished" in r.stderr
    assert r.stderr.count("\n") == 1 and not (tmp_path / "o" / "report.json").exists()


def test_the_primary_rater_s_scores_drive_the_analysis_and_unreviewed_trials_are_named(tmp_path):
    db = campaign(tmp_path, RATED)
    rate(db, "bea", {1: False, 2: True, 3: False, 4: True, 5: True, 6: True})
    data = report_json(db, tmp_path)
    cells = {c["policy"]: c for c in data["cells"]}
    assert sum(c["n"] for c in cells.values()) == 6  # trials 7 and 8: not reviewed, left out
    with open_store(db) as store, store.session() as s:
        from evo0_eval.store.schema import models as m

        policy = {t.id: t.policy for t in s.query(m.Trial)}
    expect = {
        p: (
            sum(1 for t in range(1, 7) if policy[t] == p and t not in (1, 3)),
            sum(1 for t in range(1, 7) if policy[t] == p),
        )
        for p in ("orca", "heron")
    }
    for p, (k, n) in expect.items():
        assert cells[p]["n"] == n and cells[p]["value"] == pytest.approx(k / n)
    note = next(n for n in data["notes"] if "primary_rater" in n)
    assert "bea's review scores" in note and "6 of 8" in note and "trials 7, 8" in note
    assert "not filled in with the operator's scores" in note
    assert data["provenance"]["protocols"][0]["operators"] == ["bea"]


def test_a_primary_rater_with_no_reviews_has_nothing_to_analyse(tmp_path):
    db = campaign(tmp_path, RATED)
    data = report_json(db, tmp_path)
    assert sum(c["n"] for c in data["cells"]) == 0 and data["empty"] is True
    assert any("0 of 8 scored trials reviewed" in n for n in data["notes"])
    assert data["agreement"] == [] and data["disagreements"] == []


def test_primary_rater_is_declared_in_the_protocol_and_the_default_keeps_its_hash(tmp_path):
    from evo0_eval.protocol.loader import load_protocol

    plain = load_protocol(write(tmp_path / "a.yaml", PROTO))
    said = load_protocol(
        write(
            tmp_path / "b.yaml",
            PROTO.replace("tasks:", "analysis: {primary_rater: operator}\ntasks:"),
        )
    )
    rated = load_protocol(write(tmp_path / "c.yaml", RATED))
    assert plain.sha256 == said.sha256 != rated.sha256
    assert rated.protocol.analysis.primary_rater == "bea"
    bad = write(
        tmp_path / "d.yaml", PROTO.replace("tasks:", 'analysis: {primary_rater: " "}\ntasks:')
    )
    r = cli("validate", str(bad))
    assert r.returncode == 1 and "primary_rater" in r.stderr and "Traceback" not in r.stderr


def test_rings_get_quadratic_weights_and_stages_one_kappa_per_stage(tmp_path):
    """report.agreement over the SMALL protocol's ring and staged cells (pure: plain pairs)."""
    from evo0_eval.protocol.loader import load_protocol
    from evo0_eval.report.agreement import agreement_rows
    from evo0_eval.store.reads.review_rows import ReviewPair
    from tests.conftest import SMALL
    from tests.stats.test_agreement import hand_kappa as by_definition

    protocol = load_protocol(write(tmp_path / "s.yaml", SMALL)).protocol
    rings = [(5, 5), (4, 3), (3, 3), (0, 1), (2, 4), (5, 4)]
    stages = [
        ((True, True), (True, False)),
        ((True, False), (True, False)),
        ((False, False), (True, True)),
        ((True, True), (True, True)),
    ]
    pairs = [
        ReviewPair(
            1, i, "ring", "base", "base", "bea", "ann", (None, a, None), (None, b, None), False
        )
        for i, (a, b) in enumerate(rings)
    ] + [
        ReviewPair(
            1,
            100 + i,
            "pick",
            "distractor",
            "distractor",
            "bea",
            "ann",
            (all(a), None, a),
            (all(b), None, b),
            i == 0,
        )
        for i, (a, b) in enumerate(stages)
    ]
    rows, disagreements = agreement_rows(pairs, {1: protocol}, {1: "small"}, {1: 0.05})
    by = {(r.scale, r.metric): r for r in rows}
    ring = by[("rings 0..5", "ring")]
    assert ring.weights == "quadratic" and ring.n == 6
    assert ring.kappa == pytest.approx(
        by_definition(
            [a for a, _ in rings], [b for _, b in rings], range(6), lambda i, j: (i - j) ** 2
        )
    )
    for position, stage in enumerate(("picked_correct", "placed")):
        row = by[("stages picked_correct, placed", stage)]
        first = [a[position] for a, _ in stages]
        second = [b[position] for _, b in stages]
        assert row.weights == "none" and row.n == 4 and row.stale == 1
        assert row.kappa == pytest.approx(by_definition(first, second, (False, True)))
    assert [d.trial for d in disagreements] == [1, 3, 4, 5, 100, 102]
    assert disagreements[4].stale and "picked_correct" in disagreements[4].first
