"""The order is a campaign secret (issue 26 §1): a blinded campaign's policy order within pairs
is drawn from its secret, so `plan PROTOCOL --reveal` with the printed seed (the red team's
repro) does not name its arms, while the stored secret rebuilds the campaign exactly."""

import json
import re

from sqlalchemy import select

from evo0_eval.blinding import rebuilt_schedule, reproduction
from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.schedule import planner
from evo0_eval.schedule.planner import ORDER_SECRET, ORDER_SEED, plan
from evo0_eval.store.reads import blinding_rows
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import invalidation, lookups
from tests.conftest import cli, write

PROTO = """\
name: secret
version: 1
seed: 42
policies: {baseline: orca, compare: [heron]}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 30}
  - {id: place, title: Place, instruction: place it, trials: 30}
"""


def stored(db, campaign_id=1):
    store = open_store(db, create=False)
    with store.session() as s:
        return [
            (t.task, t.condition, t.level, t.initial, t.policy)
            for t in s.scalars(
                select(m.Trial).where(m.Trial.campaign_id == campaign_id).order_by(m.Trial.seq)
            )
        ]


def test_plan_reveal_with_the_printed_seed_does_not_name_the_arms(tmp_path):
    proto = write(tmp_path / "secret.yaml", PROTO)
    db = str(tmp_path / "t.db")
    r = cli("run", str(proto), "--db", db, input="quit\n")
    assert r.returncode == 0, r.stderr
    seed = re.search(r"Campaign 1 created: .* seed (\d+),", r.stdout).group(1)
    shown = cli("plan", str(proto), "--format", "json", "--reveal", "--seed", seed)
    assert shown.returncode == 0 and "matches no campaign" in shown.stderr
    preview = json.loads(shown.stdout)
    trials = stored(db)
    assert len(preview) == len(trials) == 120
    # The scenes follow the seed (the operator sees them anyway); the arms do not.
    assert [t[:4] for t in trials] == [
        (p["task"], p["condition"], p["level"], p["initial"]) for p in preview
    ]
    agree = sum(t[4] == p["policy"] for t, p in zip(trials, preview))
    assert agree < len(trials) * 0.85  # chance is about a half; 100 % was the leak
    # Nor does any other seed's preview (the seed does not reach the arms at all).
    for other in ("0", "1", "7"):
        alt = json.loads(
            cli("plan", str(proto), "--format", "json", "--reveal", "--seed", other).stdout
        )
        assert [p["policy"] for p in alt] != [t[4] for t in trials]


def test_the_stored_secret_rebuilds_the_campaign_exactly(tmp_path):
    proto = write(tmp_path / "secret.yaml", PROTO)
    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(proto))
    with store.session() as s:
        row = lookups.get_campaign(s, camp.id)
        assert blinding_rows.arm_order(s, camp.id) == ORDER_SECRET
        rebuilt = [
            (t.task, t.condition, t.level, t.initial, t.initial_index, t.policy, t.code, t.pair)
            for t in rebuilt_schedule(s, row)
        ]
        assert rebuilt == blinding_rows.planned_rows(s, camp.id)
        assert rebuilt == [
            (t.task, t.condition, t.level, t.initial, t.initial_index, t.policy, t.code, t.pair)
            for t in plan(camp.protocol, row.seed, row.code_secret, order=ORDER_SECRET)
        ]
        # A replacement moves later trials down; the planned trials still rebuild exactly.
        invalidation.invalidate(s, lookups.next_pending(s, camp.id), "gripper fault", "ann")
        assert reproduction(s, row) == (120, 120)
        # Another secret, same seed: other arms.
        other = plan(camp.protocol, row.seed, "ab" * 32, order=ORDER_SECRET)
        assert [t.policy for t in other] != [r[5] for r in rebuilt]


def test_unblind_reveals_the_secret_and_plan_campaign_checks_it(tmp_path):
    proto = write(tmp_path / "secret.yaml", PROTO)
    db = str(tmp_path / "t.db")
    assert cli("run", str(proto), "--db", db, input="quit\n").returncode == 0
    hidden = cli("plan", "--campaign", "1", "--reveal", "--db", db)
    assert hidden.returncode == 1 and "secret" not in hidden.stdout + hidden.stderr.replace(
        "blinded", ""
    )
    r = cli("unblind", "1", "--reason", "review", "--operator", "dana", "--db", db)
    store = open_store(db, create=False)
    with store.session() as s:
        secret = lookups.get_campaign(s, 1).code_secret
    assert r.returncode == 0 and secret in r.stdout, r.stdout
    shown = cli("plan", "--campaign", "1", "--reveal", "--db", db, "--format", "json")
    assert shown.returncode == 0, shown.stderr
    assert secret in shown.stderr and "120 of 120 planned trials match" in shown.stderr
    assert [(p["task"], p["initial"], p["policy"]) for p in json.loads(shown.stdout)] == [
        (t[0], t[3], t[4]) for t in stored(db)
    ]


def test_unblinded_and_older_campaigns_keep_the_seed_order(tmp_path, monkeypatch):
    """`blinding: false` keeps the preview exact; a campaign whose `created` event predates
    the arm order (no `order` key) still rebuilds from its seed."""
    proto = write(tmp_path / "open.yaml", PROTO.replace("seed: 42", "seed: 42\nblinding: false"))
    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(proto))
    seeded = [(t.task, t.initial, t.policy) for t in plan(camp.protocol)]
    assert [(t[0], t[3], t[4]) for t in stored(str(tmp_path / "t.db"))] == seeded
    blind = write(tmp_path / "old.yaml", PROTO.replace("name: secret", "name: old"))
    monkeypatch.setattr(planner, "arm_order", lambda protocol, backend: ORDER_SEED)  # repo asks it
    old = open_campaign(store, load_protocol(blind))
    with store.session() as s:
        created = s.scalars(
            select(m.Event).where(m.Event.campaign_id == old.id, m.Event.kind == "created")
        ).one()
        created.payload = {k: v for k, v in created.payload.items() if k != "order"}
        s.commit()
        assert blinding_rows.arm_order(s, old.id) == ORDER_SEED
        assert reproduction(s, lookups.get_campaign(s, old.id)) == (120, 120)


def test_campaigns_from_before_secrets_rebuild_with_their_seed_codes():
    from tests.schedule.test_planner import PINNED, make_protocol

    trials = plan(make_protocol([3], 1, 1), 42, seed_codes=True)
    assert [(t.task, t.level, t.initial, t.policy, t.code) for t in trials[:4]] == PINNED
