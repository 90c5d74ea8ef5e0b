"""Sequential stopping in a campaign: the protocol block, the operator through stdin
(a dominated cell stops early, a tied cell never decides), skipped trials and per-cell
decisions in `status`, invalid trials not counting, and a crash between the deciding
outcome and its skips resuming to the same decision."""

from __future__ import annotations

import json

import pytest

from evo0_eval import stopping
from evo0_eval.campaign import open_campaign
from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads import interim
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import invalidation, lookups, outcome_versions
from tests.conftest import cli, write

PROTO = """\
name: seq
version: 1
seed: 5
blinding: {blind}
policies: {{baseline: pi0, compare: [evo0]}}
stopping: {{rule: {rule}, n_max: 16}}
tasks:
  - {{id: pick, title: Pick, instruction: pick it, trials: 16}}
"""


def _proto(tmp_path, rule="anytime", blind="true", extra=""):
    return write(tmp_path / "seq.yaml", PROTO.format(rule=rule, blind=blind) + extra)


def _answers(path, wins: dict[str, bool], db: str) -> str:
    """stdin for every planned trial: Enter, y/n by policy, no tags, no notes. The campaign is
    created here, so its order is known (a blinded one's arms come from its secret, not from
    the seed); `run` resumes it."""
    store = open_store(db)
    camp = open_campaign(store, load_protocol(path))
    with store.session() as s:
        order = lookups.pending_trials(s, camp.id)
    return "".join(f"\n{'y' if wins[t.policy] else 'n'}\n\n\n" for t in order)


def _status(db):
    r = cli("status", "--db", db, "--format", "json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.mark.slow
@pytest.mark.parametrize("blind", ["true", "false"])
def test_a_dominated_cell_stops_early_and_the_rest_is_skipped(tmp_path, blind):
    path = _proto(tmp_path, blind=blind)
    db = str(tmp_path / "t.db")
    r = cli("run", str(path), "--db", db, input=_answers(path, {"evo0": True, "pi0": False}, db))
    assert r.returncode == 0, r.stderr
    assert "continue (pair 1/16)" in r.stdout
    decided = [ln for ln in r.stdout.splitlines() if "DECIDED after" in ln]
    assert len(decided) == 1 and "the cell stops" in decided[0]
    assert ("evo0 is better" in decided[0]) == (blind == "false")
    assert "pi0" not in decided[0] and "complete" in r.stdout
    st = _status(db)
    cell = st["cells"][0]
    assert cell["decision"] == "better" and cell["skipped"] > 0 and cell["pending"] == 0
    assert cell["done"] + cell["skipped"] == 32 and cell["done"] < 32
    store = open_store(db, create=False)
    with store.session() as s:
        events = s.query(m.Event).all()
        skips = [e for e in events if e.kind == "skip"]
        (dec,) = [e for e in events if e.kind == "decision"]
        assert len(skips) == cell["skipped"] and dec.payload["rule"] == "anytime"
        assert dec.payload["p_value"] <= 0.05 and skips[0].payload["statistic"] > 5
        assert s.query(m.Trial).count() == 32  # never deleted


@pytest.mark.slow
def test_a_tied_cell_never_decides(tmp_path):
    path = _proto(tmp_path)
    db = str(tmp_path / "t.db")
    r = cli("run", str(path), "--db", db, input=_answers(path, {"evo0": True, "pi0": True}, db))
    assert r.returncode == 0, r.stderr
    assert "DECIDED" not in r.stdout and "FUTILE: cannot be decided by 16 pairs" in r.stdout
    assert _status(db)["cells"][0]["decision"] == "futile"


@pytest.mark.slow
def test_without_futility_a_tie_runs_to_n_max(tmp_path):
    path = write(
        tmp_path / "seq.yaml",
        PROTO.format(rule="anytime", blind="true").replace(
            "n_max: 16}", "n_max: 16, futility: false}"
        ),
    )
    db = str(tmp_path / "t.db")
    r = cli("run", str(path), "--db", db, input=_answers(path, {"evo0": True, "pi0": True}, db))
    assert "n_max reached: not resolved" in r.stdout and "continue (pair 15/16)" in r.stdout
    assert _status(db)["cells"][0]["decision"] == "not_resolved"


def _campaign(tmp_path, rule="anytime", db="lib.db"):
    store = open_store(str(tmp_path / db))
    camp = open_campaign(store, load_protocol(_proto(tmp_path, rule=rule)))
    return store, camp


def _score_pairs(store, camp, pairs: int, settle: bool, wins=("evo0",)):
    """Score the first `pairs` pairs in plan order (evo0 wins), optionally settling."""
    lines = []
    with store.session() as s:
        trials = lookups.pending_trials(s, camp.id)
        seen = []
        for t in trials:
            if t.pair not in seen:
                seen.append(t.pair)
            if len(seen) > pairs:
                break
            if t.status != m.PENDING:
                continue  # skipped by a decision
            outcome_versions.record_outcome(s, t, Outcome(success=t.policy in wins), "ann")
            if settle:
                lines += stopping.settle(
                    s,
                    camp.id,
                    camp.protocol,
                    operator="ann",
                    touched=((t.task, t.condition, t.level), t.pair),
                )
    return lines


def _decisions(store, camp):
    with store.session() as s:
        return interim.decisions(s, camp.id), len(interim.skipped_trials(s, camp.id))


def test_a_crash_between_the_deciding_outcome_and_the_skips_resumes_to_the_same_decision(tmp_path):
    control, c1 = _campaign(tmp_path, db="a.db")
    lines = _score_pairs(control, c1, 8, settle=True)
    assert lines[-1] == "DECIDED after 6 pairs: the cell stops"
    crashed, c2 = _campaign(tmp_path, db="b.db")
    _score_pairs(crashed, c2, 6, settle=False)  # the outcomes committed, the process died
    assert _decisions(crashed, c2) == ([], 0)
    with crashed.session() as s:  # what every run does before its first trial
        assert stopping.settle(s, c2.id, c2.protocol, operator="ann") == [lines[-1]]
        assert stopping.settle(s, c2.id, c2.protocol, operator="ann") == []  # idempotent
    (d1,), n1 = _decisions(control, c1)
    (d2,), n2 = _decisions(crashed, c2)
    assert n1 == n2 == 20 and d1 == d2 and d1["pairs"] == 6 and d1["decision"] == "better"


def test_invalid_trials_never_count_and_the_replacement_keeps_the_pair(tmp_path):
    store, camp = _campaign(tmp_path)
    with store.session() as s:
        first = lookups.pending_trials(s, camp.id)[0]
        repl = invalidation.invalidate(s, first, "gripper fault", "ann")
        partner = next(
            t
            for t in lookups.pending_trials(s, camp.id)
            if t.pair == first.pair and t.id != repl.id
        )
        outcome_versions.record_outcome(
            s, partner, Outcome(success=partner.policy == "evo0"), "ann"
        )
        key = ((first.task, first.condition, first.level), first.pair)
        assert stopping.settle(s, camp.id, camp.protocol, operator="ann", touched=key) == []
        outcome_versions.record_outcome(s, repl, Outcome(success=repl.policy == "evo0"), "ann")
        assert stopping.settle(s, camp.id, camp.protocol, operator="ann", touched=key) == [
            "continue (pair 1/16)"
        ]
        (st,) = stopping.states(s, camp.id, camp.protocol)
        assert st.look.pairs == 1 and st.pairs[0][1] == 1


def test_a_lost_lease_writes_no_decision(tmp_path):
    from evo0_eval.store.leases import locks

    store, camp = _campaign(tmp_path)
    _score_pairs(store, camp, 6, settle=False)
    with store.session() as s:
        lease = locks.acquire(s, camp.id, holder="ann")
        lease.token = "someone-else"
        with pytest.raises(UserError):
            stopping.settle(s, camp.id, camp.protocol, operator="ann", lease=lease)
    assert _decisions(store, camp) == ([], 0)


def test_group_sequential_in_a_campaign_looks_at_the_planned_pairs(tmp_path):
    # Pocock spends 0.031 by the look at 8 pairs: 8 of 8 discordant pairs won (exact
    # two-sided 2/256) crosses. O'Brien-Fleming spends 0.0056 there, below 2/256, so its
    # exact paired boundary cannot be crossed at 8 pairs (the unpaired z of old stopped).
    store, camp = _campaign(tmp_path, rule="group-sequential, spending: pocock")
    lines = _score_pairs(store, camp, 16, settle=True)
    assert lines[:7] == [f"continue (pair {i}/16)" for i in range(1, 8)]
    assert lines[7] == "DECIDED after 8 pairs: the cell stops"
    (d,), skipped = _decisions(store, camp)
    assert d["ci"][0] > 0 and d["p_value"] <= 0.05 and skipped == 16
    assert "paired sign" in d["method"] and d["statistic"] == pytest.approx(8**0.5)
    store, camp = _campaign(tmp_path, rule="group-sequential", db="obf.db")
    lines = _score_pairs(store, camp, 16, settle=True)
    assert lines[7] == "continue (pair 8/16)"
    assert lines[15] == "DECIDED after 16 pairs: the cell stops"


@pytest.mark.parametrize(
    "block, message",
    [
        ("stopping: {rule: anytime, looks: [0.5, 1.0]}", "group-sequential only"),
        ("stopping: {rule: group-sequential, looks: [0.8, 0.5]}", "increasing"),
        ("stopping: {rule: sometimes}", "stopping.rule"),
    ],
)
def test_protocol_mistakes_are_one_line(tmp_path, block, message):
    text = PROTO.format(rule="none", blind="true").replace(
        "stopping: {rule: none, n_max: 16}", block
    )
    r = cli("validate", str(write(tmp_path / "p.yaml", text)))
    assert r.returncode == 1 and message in r.stderr and "Traceback" not in r.stderr


def test_a_tasks_own_n_max_must_fit_its_trials(tmp_path):
    text = PROTO.format(rule="anytime", blind="true") + (
        "  - {id: b, title: B, instruction: b, trials: 4, stopping: {rule: anytime, n_max: 9}}\n"
    )
    r = cli("validate", str(write(tmp_path / "p.yaml", text)))
    assert r.returncode == 1 and "n_max 9 exceeds task 'b'" in r.stderr
    assert "Traceback" not in r.stderr


def test_ring_cells_use_the_sign_rule_and_refuse_group_sequential(tmp_path):
    rings = PROTO.format(rule="group-sequential", blind="true").replace(
        "trials: 16}", "trials: 16, score: {kind: rings, max: 5}}"
    )
    r = cli("validate", str(write(tmp_path / "p.yaml", rings)))
    assert r.returncode == 1 and "ring-scored" in r.stderr and "rule: anytime" in r.stderr
    ok = rings.replace("rule: group-sequential", "rule: anytime")
    store = open_store(str(tmp_path / "r.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "q.yaml", ok)))
    with store.session() as s:
        for t in lookups.pending_trials(s, camp.id)[:12]:
            outcome_versions.record_outcome(
                s, t, Outcome(score=4 if t.policy == "evo0" else 2), "ann"
            )
        (st,) = stopping.states(s, camp.id, camp.protocol)
        assert st.look.state == "decided" and st.look.direction == 1


def test_the_report_uses_the_sequential_inference_for_a_stopped_cell(tmp_path):
    import numpy as np

    from evo0_eval.report.collect import collect_report
    from evo0_eval.service import coordinator
    from evo0_eval.store.reads.queries import ReportQueries

    store, camp = _campaign(tmp_path)
    _score_pairs(store, camp, 6, settle=True)
    (d,), _ = _decisions(store, camp)
    coordinator.unblind(store, camp.id, "ann", "interim review")  # the library hides it else
    with store.session() as s:
        source = ReportQueries(s)
        rep = collect_report(
            source, source.campaigns(None), baseline=None, rng=np.random.default_rng(0)
        )
    (row,) = [c for c in rep.comparisons if c.metric == "success"]
    assert row.p_value == d["p_value"] and row.test.startswith("sequential anytime")
    (note,) = [n for n in rep.notes if "pairs" in n and "sequential p" in n]
    assert "after 6 of 16 pairs" in note and "not the primary result" in note
    assert "Ville p" not in note  # 1/E = 0.11 > alpha beside a calibrated decision: not shown


def test_units_scope_and_family(tmp_path):
    two = (
        PROTO.format(rule="anytime", blind="true")
        + "  - {id: place, title: Place, instruction: place it, trials: 10,\n"
        "     stopping: {rule: none}}\n"
    )
    p = load_protocol(write(tmp_path / "u.yaml", two)).protocol
    units = {u.name: u for u in stopping.units(p)}
    assert units["pick"].active and not units["place"].active
    assert units["pick"].alpha == 0.05 and units["pick"].n_max == 16  # family of one
    assert units["place"].n_max == 10
    both = two.replace("     stopping: {rule: none}}", "     }")
    p2 = load_protocol(write(tmp_path / "v.yaml", both)).protocol
    assert [u.alpha for u in stopping.units(p2)] == [0.025, 0.025]  # Bonferroni over 2
    assert [u.n_max for u in stopping.units(p2)] == [16, 10]  # capped at the task's trials
    primary = both.replace("n_max: 16}", "n_max: 10, scope: primary}")
    p3 = load_protocol(write(tmp_path / "w.yaml", primary)).protocol
    (unit,) = stopping.units(p3)
    assert unit.name == "primary" and len(unit.cells) == 2 and unit.n_max == 20
