"""export -> import round-trips campaigns where features meet (issue 21, item 4): a stopping
rule that skipped trials, invalid trials with their replacements, staged and ring tasks,
stations, and a sim campaign whose failure tags are the sim's own (`off_target`, ...), not
the protocol's `failure_tags`. The imported campaign holds the same trials and outcomes, and
its JSON report equals the original's, codes, ids and times aside."""

from __future__ import annotations

import json

import pytest

from evo0_eval import stopping
from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import invalidation, lifecycle, lookups, outcome_versions
from tests.conftest import write
from tests.report.conftest import invoke, scrub_import

PROTO = """\
name: joints
version: 1
seed: 5
blinding: false
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp, dropped]
stopping: {rule: anytime, n_max: 16}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 16}
  - id: ring
    title: Ring
    instruction: centre it
    trials: 4
    score: {kind: rings, max: 5}
  - id: staged
    title: Staged
    instruction: pick then place
    trials: 4
    score: {kind: stages, stages: [picked, placed]}
"""


def _outcome(t: m.Trial) -> Outcome:
    """evo0 wins `pick` every time (its cell stops early); the others vary with the initial."""
    good = t.policy == "evo0"
    if t.task == "ring":
        return Outcome(
            score=5 if good else t.initial_index % 5,
            tags=() if good or t.initial_index % 5 == 4 else ("no_grasp",),
        )
    if t.task == "staged":
        first = good or t.initial_index % 2 == 0
        return Outcome(
            stages=(first, first and good),
            success=first and good,
            tags=() if first and good else ("dropped",),
        )
    return Outcome(success=good, tags=() if good else ("no_grasp",), notes=f"n{t.id}")


def _operator_campaign(tmp_path, db: str) -> int:
    """Scored trial by trial through the repo, as a face does, settling the rule after each
    outcome; one invalid trial per task with a replacement, two stations."""
    loaded = load_protocol(write(tmp_path / "joints.yaml", PROTO))
    store = open_store(db)
    camp = open_campaign(store, loaded, operator="ann")
    invalidated: set[str] = set()
    with store.session() as s:
        while (t := lookups.next_pending(s, camp.id)) is not None:
            if t.task not in invalidated:  # each task's first trial: before any stop
                invalidated.add(t.task)
                invalidation.invalidate(s, t, f"e-stop on {t.task}", "ann")
                continue
            outcome_versions.record_outcome(
                s, t, _outcome(t), "ann", station="bench-a" if t.seq % 2 else "bench-b"
            )
            stopping.settle(
                s,
                camp.id,
                loaded.protocol,
                operator="ann",
                touched=((t.task, t.condition, t.level), t.pair),
            )
        lifecycle.mark_finished(s, lookups.get_campaign(s, camp.id), "ann")
    store.close()
    return camp.id


TRIAL_KEYS = (
    "task",
    "condition",
    "level",
    "initial",
    "policy",
    "status",
    "success",
    "score",
    "stages",
    "tags",
    "notes",
    "operator",
    "binding",
    "artifact",
    "invalid_reason",
    "station",
)


def _trials(db: str, campaign: int) -> list[tuple]:
    """Every trial in execution order, with the seq of the trial it replaces."""
    res = invoke("export", "--db", db, "--campaign", str(campaign), "--format", "jsonl")
    assert res.returncode == 0, res.stderr
    rows = [json.loads(line) for line in res.stdout.splitlines()]
    seq = {r["trial"]: r["seq"] for r in rows}
    return [tuple(json.dumps(r[k]) for k in TRIAL_KEYS) + (seq.get(r["replaces"]),) for r in rows]


def _report(db: str, campaign: int) -> dict:
    res = invoke(
        "report", "--db", db, "--campaign", str(campaign), "--format", "json", "--out", "-"
    )
    assert res.returncode == 0, res.stderr
    return scrub_import(json.loads(res.stdout))


def _round_trip(tmp_path, db: str, campaign: int, protocol: str, fmt: str) -> tuple[str, int]:
    out = tmp_path / f"export.{fmt}"
    res = invoke(
        "export", "--db", db, "--campaign", str(campaign), "--format", fmt, "--out", str(out)
    )
    assert res.returncode == 0, res.stderr
    fresh = str(tmp_path / f"fresh-{fmt}.db")
    res = invoke("import", str(out), "--protocol", protocol, "--db", fresh)
    assert res.returncode == 0, res.stderr
    return fresh, 1


@pytest.mark.parametrize("fmt", ["csv", "jsonl"])
def test_stopped_invalid_staged_and_ring_campaign_round_trips(tmp_path, fmt):
    db = str(tmp_path / "a.db")
    cid = _operator_campaign(tmp_path, db)
    before = _trials(db, cid)
    statuses = [row[TRIAL_KEYS.index("status")] for row in before]
    assert '"skipped"' in statuses and '"invalid"' in statuses  # the joints under test
    assert sum(row[-1] is not None for row in before) >= 2  # replacements
    fresh, new = _round_trip(tmp_path, db, cid, str(tmp_path / "joints.yaml"), fmt)
    assert _trials(fresh, new) == before
    report = _report(db, cid)
    assert "sequential" in json.dumps(report)  # the decision is in the report
    assert _report(fresh, new) == report


@pytest.mark.sim
@pytest.mark.parametrize("fmt", ["csv", "jsonl"])
def test_a_sim_campaign_with_its_own_failure_tags_round_trips(tmp_path, fmt):
    from tests.backends.sim.conftest import write_protocol

    # failure_tags [no_grasp, timeout]: a failed shelf placement is tagged by the sim itself
    path = write_protocol(tmp_path, ("can_shelf", "middle_bottle"), trials=3)
    db = str(tmp_path / "sim.db")
    res = invoke("run", str(path), "--backend", "sim", "--db", db, "--workers", "1")
    assert res.returncode == 0, res.stderr
    before = _trials(db, 1)
    tags = {t for row in before for t in json.loads(row[TRIAL_KEYS.index("tags")])}
    assert tags - {"no_grasp", "timeout"}, tags  # a sim tag the protocol does not list
    fresh, new = _round_trip(tmp_path, db, 1, str(path), fmt)
    assert _trials(fresh, new) == before
    assert _report(fresh, new) == _report(db, 1)
