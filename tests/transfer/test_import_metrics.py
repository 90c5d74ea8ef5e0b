"""export → import keeps each trial's execution metrics (duration, policy calls, latency,
clamps), so the imported campaign's duration table equals the original's; a bad metric value
is one line naming the row, and nothing is imported."""

from __future__ import annotations

import csv
import json
from datetime import datetime, timedelta

from evo0_eval.protocol.loader import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads import blinding_rows
from evo0_eval.store.reads.execution import METRIC_COLUMNS
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lifecycle, lookups, outcome_versions
from tests.conftest import PROTOCOLS
from tests.report.conftest import invoke

T0 = datetime(2025, 7, 1, 9, 0, 0)
PROTOCOL = PROTOCOLS / "robustness.yaml"


def _campaign(db: str) -> None:
    store = open_store(db)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(PROTOCOL))
        for i, t in enumerate(lookups.pending_trials(s, camp.id)[:6]):
            extra = {
                "duration_s": 12.5 + i,
                "policy_calls": 40 + i,
                "latency_p50_ms": 30.0 + i,
                "latency_p95_ms": 55.5 + i,
            }
            if i % 2:
                extra["clamps"] = i
            staged = t.condition == "distractor"
            stages = (True, i % 3 == 0) if staged else None
            o = Outcome(success=i % 3 == 0, stages=stages, extra=extra)
            start = T0 + timedelta(minutes=i)
            outcome_versions.record_outcome(s, t, o, "alice", start, start + timedelta(seconds=40))
        blinding_rows.record_unblind(s, camp, "coordinator", "exported for analysis")
    store.close()


def _metrics(path) -> list[dict]:
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "done"]
    return [{k: r[k] for k in ("seq", *METRIC_COLUMNS)} for r in rows]


def _durations(db: str, campaign: str):
    res = invoke("report", "--db", db, "--campaign", campaign, "--format", "json", "--out", "-")
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)["durations"]


def test_metrics_survive_export_and_import(tmp_path):
    db = f"sqlite:///{tmp_path / 'e.db'}"
    _campaign(db)
    first, second = tmp_path / "a.csv", tmp_path / "b.csv"
    assert invoke("export", "--db", db, "--format", "csv", "--out", str(first)).returncode == 0
    res = invoke("import", str(first), "--protocol", str(PROTOCOL), "--db", db)
    assert res.returncode == 0, res.stderr
    out = invoke("export", "--db", db, "--campaign", "2", "--format", "csv", "--out", str(second))
    assert out.returncode == 0, out.stderr
    a, b = _metrics(first), _metrics(second)
    assert len(a) == 6 and a == b
    assert {r["clamps"] for r in a} == {"", "1", "3", "5"}
    assert _durations(db, "1") == _durations(db, "2")


def test_a_bad_metric_is_one_line_and_nothing_is_imported(tmp_path):
    db = f"sqlite:///{tmp_path / 'e.db'}"
    _campaign(db)
    first = tmp_path / "a.csv"
    assert invoke("export", "--db", db, "--format", "csv", "--out", str(first)).returncode == 0
    text = first.read_text().splitlines()
    header = text[0].split(",")
    column = header.index("policy_calls")
    for n, line in enumerate(text[1:], start=2):
        if line.count(",") == len(header) - 1 and ",done," in line:
            fields = line.split(",")
            fields[column] = "-3"
            text[n - 1] = ",".join(fields)
            break
    first.write_text("\n".join(text) + "\n")
    res = invoke("import", str(first), "--protocol", str(PROTOCOL), "--db", db)
    assert res.returncode != 0
    assert f"a.csv:{n}: policy_calls must be a number ≥ 0" in res.stderr
    assert "Traceback" not in res.stderr
    assert "campaign 2" not in res.stdout
