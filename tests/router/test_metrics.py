"""Execution metrics of routed trials: each trial's rollout duration, policy calls and latency
p50/p95 are stored by the router, shown per cell in the report's "duration" table and
exported as columns once the campaign is revealed, and never while it is blinded (nor the
servers' fingerprints)."""

from __future__ import annotations

import csv
import io
import json

import pytest

from evo0_eval.backends.operator import OperatorBackend
from evo0_eval.backends.terminal import Terminal
from evo0_eval.campaign import run_campaign
from evo0_eval.store.reads.identities import identities
from evo0_eval.store.reads.route_events import route_stats
from tests.conftest import cli
from tests.router.conftest import RobotAtPrompts
from tests.router.peers import droid_observation

CALLS = 3
METRICS = ("duration_s", "policy_calls", "latency_p50_ms", "latency_p95_ms", "clamps")


def _export(db: str) -> list[dict]:
    res = cli("export", "--db", db, "--format", "csv")
    assert res.returncode == 0, res.stderr
    return list(csv.DictReader(io.StringIO(res.stdout)))


def _blinded_views(db: str, campaign_id: int, fingerprints: list[str]) -> None:
    """What anyone may read mid-campaign: no metric per trial, no fingerprint anywhere."""
    rows = _export(db)
    assert rows and all(row[k] == "" for row in rows for k in METRICS)
    shown = [
        cli("export", "--db", db, "--format", "jsonl").stdout,
        cli("status", "--db", db, "--format", "json").stdout,
        cli("route", "--campaign", str(campaign_id), "--db", db, "--stats").stdout,
        cli("report", "--db", db, "--format", "json", "--out", "-").stdout,
    ]
    assert "blinded" in shown[2] and "p50" not in shown[2]
    for text in shown:
        for fp in fingerprints:
            assert fp not in text and fp[:12] not in text


def test_routed_trials_metrics_are_stored_reported_and_exported(tmp_path, campaign, router):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    store, camp = campaign
    db = str(tmp_path / "t.db")
    router.identity.preflight()
    with store.session() as s:
        fingerprints = [x.fingerprint for x in identities(s, camp.id)]
    assert len(fingerprints) == 2
    robot = WebsocketClientPolicy(host="127.0.0.1", port=router.port)
    rollouts = []

    def rollout():
        rollouts.append(None)
        if len(rollouts) == 2:  # trial 1 is scored, the campaign still blinded
            _blinded_views(db, camp.id, fingerprints)
        for i in range(CALLS):
            robot.infer(droid_observation(i))

    out = io.StringIO()
    term = Terminal(RobotAtPrompts(out, rollout), out, io.StringIO(), interactive=False)
    assert run_campaign(store, camp, OperatorBackend("ann", term=term)).status == "finished"
    robot._ws.close()
    router.shutdown()
    with store.session() as s:
        records = route_stats(s, camp.id)
    assert len(records) == 6
    for rec in records.values():
        assert rec["calls"] == CALLS and rec["duration_s"] > 0
        assert rec["duration_s"] * 1000 >= CALLS * rec["p50_ms"] * 0.5  # spans the calls

    stats = cli("route", "--campaign", str(camp.id), "--db", db, "--stats").stdout.splitlines()
    assert "dur s" in stats[0] and len(stats) == 7  # per trial, once revealed
    for line in stats[1:]:
        trial, _calls, _p50, _p95, dur = line.split()[:5]
        assert float(dur) == pytest.approx(records[int(trial)]["duration_s"], abs=0.01)
    rows = _export(db)  # finished: revealed
    assert len(rows) == 6
    for row in rows:
        rec = records[int(row["trial"])]
        assert int(row["policy_calls"]) == CALLS and row["clamps"] == ""
        assert float(row["duration_s"]) == rec["duration_s"]
        assert float(row["latency_p50_ms"]) == rec["p50_ms"]
        assert float(row["latency_p95_ms"]) == rec["p95_ms"]

    report = json.loads(cli("report", "--db", db, "--format", "json", "--out", "-").stdout)
    durations = report["durations"]
    assert {(r["task"], r["policy"]) for r in durations} == {
        (task, policy) for task in ("pick", "place") for policy in ("pi0", "evo0")
    }
    for r in durations:
        mine = [rec for rec in records.values() if _cell(rows, rec) == (r["task"], r["policy"])]
        assert r["trials"] == len(mine) and r["calls_median"] == CALLS
        assert r["calls_total"] == CALLS * len(mine)
        assert 0 < r["duration_q1_s"] <= r["duration_median_s"] <= r["duration_q3_s"]
        assert 0 < r["p50_median_ms"] <= r["p95_median_ms"]
    (prov,) = report["provenance"]["protocols"]
    assert sorted(x["fingerprint"] for x in prov["servers"]) == sorted(fingerprints)
    md = cli("report", "--db", db, "--format", "md", "--out", "-").stdout
    assert "### routed: duration" in md and "Calls per trial" in md
    text = cli("report", "--db", db, "--format", "table", "--out", "-").stdout
    assert "routed: duration" in text
    assert (
        cli("report", "--db", db, "--format", "csv", "--out", str(tmp_path / "csv")).returncode == 0
    )
    table = list(csv.DictReader((tmp_path / "csv" / "report-durations.csv").open()))
    assert [(r["task"], r["policy"], r["calls_total"]) for r in table] == [
        (r["task"], r["policy"], str(r["calls_total"])) for r in durations
    ]


def _cell(rows: list[dict], rec: dict) -> tuple[str, str]:
    row = next(r for r in rows if int(r["trial"]) == rec["trial"])
    return row["task"], row["policy"]


def test_clamps_counted_by_the_safety_limits_join_the_duration_table_and_export(tmp_path):
    from evo0_eval.scoring import Outcome
    from evo0_eval.store.reads.safety import trial_counts
    from tests.router.test_safety_router import BAD, good, robot, setup

    store, camp, router, port, peers, service, _ = setup(
        tmp_path, "clamp", [good(), BAD["range"](), good()]
    )
    db = str(tmp_path / "t.db")
    try:
        first = service.current()
        service.start(first.id)
        client = robot(port)
        for _ in range(3):
            client.infer(droid_observation())
        client._ws.close()
        router.shutdown()
        service.record(first.id, Outcome(success=True))
        while (trial := service.current()) is not None:  # the rest: no routed calls
            service.start(trial.id)
            service.record(trial.id, Outcome(success=True))
        rows = {int(r["trial"]): r for r in _export(db)}
        report = json.loads(cli("report", "--db", db, "--format", "json", "--out", "-").stdout)
        with store.session() as s:  # the safety limits' own per-trial counter
            clamped = trial_counts(s, [camp.id])[first.id]["clamped"]
    finally:
        for p in peers.values():
            p.kill()
        store.close()
    assert clamped >= 1 and rows[first.id]["clamps"] == str(clamped)
    assert rows[first.id]["policy_calls"] == "3"
    assert all(r["clamps"] == "" for tid, r in rows.items() if tid != first.id)
    (cell,) = [
        r for r in report["durations"] if (r["task"], r["policy"]) == (first.task, first.policy)
    ]
    assert (cell["clamps_total"], cell["clamped_trials"]) == (clamped, 1)
