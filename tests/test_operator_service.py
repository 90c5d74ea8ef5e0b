"""One operator service (issue 21, section 1): the service is the only place a face writes
outcomes from; the report library refuses a hidden campaign as the CLI does; and the gaps
found on the way: a withdrawn decision reopens a finished campaign, the console's undo
carries the withdrawal lines, `amend --tags` takes a sim campaign's own tags, and the
console's start survives a restart of the console."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import evo0_eval
from evo0_eval.campaign import open_campaign
from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lifecycle, lookups, outcome_versions
from tests.conftest import cli
from tests.test_decisions_follow_data import _campaign, _score_until_stopped

ROOT = Path(evo0_eval.__file__).resolve().parent
# The store's writes of an outcome, a trial's state or the stopping state: a face reaches
# them only through evo0_eval.service.
WRITES = frozenset(
    {
        "record_outcome",
        "invalidate",
        "undo_last",
        "amend",
        "start_trial",
        "mark_finished",
        "finish",  # claims.finish
        "settle",  # stopping.settle writes the decisions and skips
        "rewrite_decisions",
        "record_unblind",
    }
)
FACES = ["web", "cli", "backends/operator.py", "backends/terminal.py", "backends/sim"]


def _face_files() -> list[Path]:
    out: list[Path] = []
    for face in FACES:
        path = ROOT / face
        out += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    return out


def _store_writes(path: Path) -> list[str]:
    """`x.record_outcome(...)` / `from ... import record_outcome` of a store or stopping
    module in `path`."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            mod = node.module
            if mod.startswith(("evo0_eval.store", "evo0_eval.stopping")):
                found += [f"{mod}.{a.name}" for a in node.names if a.name in WRITES]
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            owner = node.func.value
            name = owner.id if isinstance(owner, ast.Name) else ""
            if node.func.attr in WRITES and name in (
                "outcome_versions",
                "invalidation",
                "rollouts",
                "lifecycle",
                "claims",
                "stopping",
                "interim",
                "blinding_rows",
            ):
                found.append(f"{name}.{node.func.attr}:{node.lineno}")
    return found


def test_only_the_service_writes_outcomes_from_a_face():
    hits = {str(p.relative_to(ROOT)): w for p in _face_files() if (w := _store_writes(p))}
    assert hits == {}, f"faces writing around evo0_eval.service: {hits}"


def test_the_face_scan_finds_a_direct_write(tmp_path):
    """The scan itself can fail: a face that calls the store's writer is caught."""
    bad = tmp_path / "face.py"
    bad.write_text(
        "from evo0_eval.store.writes import outcome_versions\n"
        "def save(s, t, o):\n    outcome_versions.record_outcome(s, t, o, 'ann')\n"
    )
    assert _store_writes(bad) == ["outcome_versions.record_outcome:3"]


# -- the report library applies blinding ----------------------------------------------------
def _library_report(store, ids=None):
    from evo0_eval.report.collect import collect_report
    from evo0_eval.store.reads.queries import ReportQueries

    with store.session() as s:
        source = ReportQueries(s)
        return collect_report(
            source, source.campaigns(ids), baseline=None, rng=np.random.default_rng(0)
        )


def test_the_report_library_refuses_a_blinded_unfinished_campaign(tmp_path):
    store, camp, _ = _campaign(tmp_path, str(tmp_path / "t.db"))
    _score_until_stopped(store, camp)
    with pytest.raises(UserError, match=f"campaign {camp.id} is blinded and unfinished"):
        _library_report(store, [camp.id])
    cli_says = cli("report", "--campaign", str(camp.id), "--db", str(tmp_path / "t.db"))
    assert cli_says.returncode != 0 and "blinded and unfinished" in cli_says.stderr
    unblinded = cli("unblind", str(camp.id), "--reason", "r", "--db", str(tmp_path / "t.db"))
    assert unblinded.returncode == 0, unblinded.stderr
    report = _library_report(store, [camp.id])  # unblinded: the library reports it
    assert report.tables and report.tables[0].campaign_id == camp.id
    store.close()


def test_the_report_library_shows_an_unblinded_campaign_without_a_blinded_one(tmp_path):
    store, camp, _ = _campaign(tmp_path, str(tmp_path / "t.db"), blind="false")
    report = _library_report(store, [camp.id])
    assert report.tables[0].campaign_id == camp.id
    store.close()


# -- gaps ------------------------------------------------------------------------------------
def _finish_after_stopping(store, camp) -> int:
    """Score the pick cell until it stops and the place cell in full: the campaign finishes.
    Returns the deciding trial."""
    decider, _ = _score_until_stopped(store, camp)
    with store.session() as s:
        for t in lookups.pending_trials(s, camp.id):
            outcome_versions.record_outcome(s, t, Outcome(success=True), "ann")
        lifecycle.mark_finished(s, lookups.get_campaign(s, camp.id), "ann")
        assert lookups.get_campaign(s, camp.id).finished_at is not None
    return decider


def test_a_withdrawn_decision_makes_a_finished_campaign_unfinished(tmp_path):
    db = str(tmp_path / "t.db")
    store, camp, _ = _campaign(tmp_path, db, blind="false")
    decider = _finish_after_stopping(store, camp)
    with store.session() as s:
        skipped = lookups.count_status(s, camp.id, m.SKIPPED)
        flipped = "n" if s.get(m.Trial, decider).outcome.success else "y"
    assert skipped
    r = cli("amend", str(decider), "--score", flipped, "--reason", "misread", "--db", db)
    assert r.returncode == 0 and "decision withdrawn" in r.stdout, r.stdout + r.stderr
    with store.session() as s:
        camp_row = lookups.get_campaign(s, camp.id)
        assert lookups.count_status(s, camp.id, m.PENDING) == skipped
        assert camp_row.finished_at is None  # pending trials again: not finished
        kinds = [e.kind for e in s.query(m.Event).filter_by(campaign_id=camp.id)]
    assert kinds.index("unfinished") > kinds.index("finished")
    again = cli("run", str(tmp_path / "follow.yaml"), "--db", db, input="quit\n")
    assert "is finished" not in again.stdout + again.stderr  # `run` resumes it
    store.close()


def test_the_console_undo_answer_carries_the_withdrawal_lines(tmp_path):
    from evo0_eval.web.serve import open_console

    store, camp, _ = _campaign(tmp_path, str(tmp_path / "t.db"))
    con = open_console(store, camp.id, "tester")
    try:
        for _ in range(40):
            nxt = con.service.next_view()
            policy = con.service.service.arm(nxt["trial"])
            saved = con.service.record(nxt["trial"], Outcome(success=policy == "evo0"), None, None)
            if any("DECIDED" in ln for ln in saved.outcome["stopping"]):
                break
        undone = con.service.undo()
        (line,) = undone["stopping"]
        assert "decision withdrawn" in line and "better" not in line  # blinded: no direction
    finally:
        con.lease.release()
        store.close()


SIM = Path(__file__).resolve().parents[1] / "protocols" / "sim" / "smoke.yaml"


def test_amend_takes_a_sim_campaigns_own_failure_tags(tmp_path):
    db = str(tmp_path / "t.db")
    store = open_store(db)
    camp = open_campaign(store, load_protocol(SIM), backend_name="sim")
    with store.session() as s:
        trial = next(t for t in lookups.pending_trials(s, camp.id) if t.task == "transparent")
        outcome_versions.record_outcome(s, trial, Outcome(success=False, tags=("dropped",)), "sim")
        tid = trial.id
    r = cli("amend", str(tid), "--tags", "off_target", "--reason", "video", "--db", db)
    assert r.returncode == 0, r.stderr
    with store.session() as s:
        assert s.get(m.Trial, tid).outcome.tags == ["off_target"]
    bad = cli("amend", str(tid), "--tags", "no_such_tag", "--reason", "video", "--db", db)
    assert bad.returncode != 0 and "--tags" in bad.stderr and "Traceback" not in bad.stderr
    store.close()


def test_the_consoles_start_survives_a_restart_of_the_console(tmp_path):
    """The console started the rollout; the page is reloaded by a console process started
    afresh (a new service over the same database): the outcome is timed from that start."""
    from datetime import timedelta

    from sqlalchemy import select

    from evo0_eval.web.service import ConsoleService

    store, camp, _ = _campaign(tmp_path, str(tmp_path / "t.db"), blind="false")
    first = ConsoleService(store, camp.id, "tester")
    nxt = first.next_view()
    first.start(nxt["trial"])
    with store.session() as s:  # the rollout took 30 s
        ev = s.scalars(select(m.Event).where(m.Event.kind == "start")).one()
        ev.at = ev.at - timedelta(seconds=30)
        s.commit()
    second = ConsoleService(store, camp.id, "tester")
    page = second.next_view(page=True)
    assert page["trial"] == nxt["trial"] and page["started_at"] is not None
    saved = second.record(nxt["trial"], Outcome(success=True), None, None)
    assert 30 <= saved.outcome["duration_s"] < 300
    store.close()


def test_the_terminal_and_the_console_share_one_start_rule(tmp_path):
    """A start the terminal stored does not time the console's outcome (and the terminal's
    own start times its outcome: duration_s is stored by both faces)."""
    from evo0_eval.service import OperatorService

    store, camp, _ = _campaign(tmp_path, str(tmp_path / "t.db"), blind="false")
    term = OperatorService(store, camp.id, "ann", face="terminal")
    console = OperatorService(store, camp.id, "ann", face="console")
    t = term.current()
    term.start(t.id)
    assert console.started_at(t.id) is None and term.started_at(t.id) is not None
    saved = console.record(t.id, Outcome(success=True))
    assert "duration_s" not in saved.stored.outcome.extra
    t2 = term.current()
    term.start(t2.id)
    assert term.record(t2.id, Outcome(success=True)).stored.outcome.extra["duration_s"] >= 0
    store.close()


def test_an_action_is_stored_whole_or_not_at_all(tmp_path, monkeypatch):
    """record -> stopping rule -> finish is one transaction: a failure in the stopping rule
    after the outcome's write leaves the outcome unstored and the trial pending."""
    from evo0_eval import stopping
    from evo0_eval.service import OperatorService

    store, camp, _ = _campaign(tmp_path, str(tmp_path / "t.db"), blind="false")
    svc = OperatorService(store, camp.id, "ann", face="terminal")
    t = svc.current()

    def broken(*a, **kw):
        raise RuntimeError("the rule broke after the outcome was written")

    monkeypatch.setattr(stopping, "settle", broken)
    with pytest.raises(RuntimeError):
        svc.record(t.id, Outcome(success=True))
    with store.session() as s:
        assert s.get(m.Trial, t.id).status == m.PENDING
        assert s.query(m.Outcome).count() == 0
    monkeypatch.undo()
    assert svc.record(t.id, Outcome(success=True)).stored.trial.id == t.id
    store.close()


TWO = """\
name: two
version: 1
seed: 1
blinding: true
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 1}
"""


def test_an_undo_after_the_finish_makes_the_campaign_unfinished_and_hidden_again(tmp_path):
    """The console's done page offers undo: the reopened trial is pending, so the campaign is
    no longer finished, and a blinded one hides its policies again."""
    from evo0_eval.service import OperatorService
    from tests.conftest import write

    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "two.yaml", TWO)))
    svc = OperatorService(store, camp.id, "ann", face="console")
    while (t := svc.current()) is not None:
        saved = svc.record(t.id, Outcome(success=True))
    last = saved.stored.trial.id
    assert saved.finished and svc.revealed() and svc.trial(last).policy is not None
    undone = svc.undo()
    with store.session() as s:
        assert lookups.get_campaign(s, camp.id).finished_at is None
    assert not svc.revealed() and svc.current().policy is None
    assert svc.record(undone.trial.id, Outcome(success=False)).finished  # finished again
    store.close()
