"""The report shows how often the safety limits acted per cell and policy (clamped and held
chunks, stops, kinds of violation), counting an invalid (stopped) trial too; a campaign
whose limits never acted says so; the JSON carries the rows."""

from __future__ import annotations

import json

from evo0_eval.scoring import Outcome
from evo0_eval.service import Conflict
from evo0_eval.service import safety as svc_safety
from tests.conftest import cli
from tests.router.peers import droid_observation
from tests.router.test_safety_router import BAD, good, robot, setup


def _score_rest(service) -> None:
    while (trial := service.current()) is not None:
        service.start(trial.id)
        service.record(trial.id, Outcome(success=True))


def test_the_report_counts_clamps_and_stops_per_cell_and_policy(tmp_path):
    store, camp, router, port, peers, service, _script = setup(
        tmp_path, "clamp", [good(), BAD["range"](), BAD["nan"]()]
    )
    try:
        first = service.current()
        service.start(first.id)
        client = robot(port)
        for _ in range(3):
            client.infer(droid_observation())
        client._ws.close()
        router.shutdown()
        service.record(first.id, Outcome(success=True))
        second = service.current()
        service.start(second.id)
        svc_safety.estop(store, camp.id, "hand in the workspace", "ann", "cli")
        try:
            service.record(second.id, Outcome(success=False))
        except Conflict:
            pass  # invalidated, not scored
        svc_safety.resume(store, camp.id, "ann")
        _score_rest(service)
        out = tmp_path / "rep"
        r = cli("report", "--db", str(tmp_path / "t.db"), "--format", "json", "--out", str(out))
        assert r.returncode == 0, r.stderr
        data = json.loads(next(out.glob("*.json")).read_text())
    finally:
        for p in peers.values():
            p.kill()
        store.close()
    rows = {(r["task"], r["policy"]): r for r in data["safety"]}
    rec = rows[(first.task, first.policy)]
    assert rec["clamped"] == 1 and rec["held"] == 1 and rec["chunks"] == 3
    assert rec["violations"] == {"nonfinite": 1, "range": 1, "step": 1}
    stopped = rows[(second.task, second.policy)]
    assert stopped["stopped"] == 1 and stopped["touched"] >= 1
    notes = "\n".join(data["notes"])
    assert f"{first.task}, {first.policy}: the safety limits acted in" in notes
    assert "1 of 3 chunks clamped, 1 held" in notes


def test_a_campaign_whose_limits_never_acted_says_so(tmp_path):
    store, _camp, router, port, peers, service, _ = setup(tmp_path, "clamp", [good()])
    try:
        trial = service.current()
        service.start(trial.id)
        robot(port).infer(droid_observation())
        router.shutdown()
        service.record(trial.id, Outcome(success=True))
        _score_rest(service)
        r = cli("report", "--db", str(tmp_path / "t.db"), "--format", "md", "--out", "-")
    finally:
        for p in peers.values():
            p.kill()
        store.close()
    assert r.returncode == 0, r.stderr
    assert "the safety limits never had to act (1 chunks checked)" in r.stdout
