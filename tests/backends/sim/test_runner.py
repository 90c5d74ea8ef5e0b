"""The campaign runner: deterministic, worker-count independent, invalid on policy faults,
stops cleanly on Ctrl-C, and bindings resolve command line first."""

from __future__ import annotations

import io
import os
import signal

import numpy as np
import pytest
from rich.console import Console
from sqlalchemy import select

from evo0_eval.backends.sim.bindings import resolve_bindings
from evo0_eval.backends.sim.runner import run_sim_campaign
from evo0_eval.errors import UserError
from evo0_eval.policies import registry
from evo0_eval.policies.base import Policy
from evo0_eval.store.schema import models as m
from tests.backends.sim.conftest import new_campaign, outcomes, write_protocol
from tests.backends.sim.records import trial_records

pytestmark = pytest.mark.sim
SCENES = ("centering", "peg_in_hole", "can_frontal")


def run(tmp_path, protocol_path, db, workers=1, bindings=None, **kw):
    kw.setdefault("max_consecutive_invalid", 10_000)  # these tests keep invalid trials coming
    store, cid, protocol = new_campaign(tmp_path, protocol_path, db=db)
    out = io.StringIO()
    summary = run_sim_campaign(
        store,
        cid,
        protocol,
        bindings=bindings or {},
        workers=workers,
        video_dir=tmp_path / "videos",
        console=Console(file=out),
        **kw,
    )
    return store, cid, summary, out.getvalue()


def test_same_seed_same_outcomes_and_workers_do_not_matter(tmp_path):
    path = write_protocol(tmp_path, SCENES, trials=3)
    a = run(tmp_path, path, "a.db")
    b = run(tmp_path, path, "b.db")
    c = run(tmp_path, path, "c.db", workers=2)
    ra, rb, rc = (outcomes(x[0], x[1]) for x in (a, b, c))
    assert len(ra) == 18 and ra == rb == rc
    assert a[2].done == 18 and a[2].invalid == 0 and a[2].remaining == 0
    assert "pi0 ← scripted:noisy" in a[3] and "(test double)" in a[3]
    with a[0].session() as s:
        trial = s.scalars(select(m.Trial).where(m.Trial.policy == "evo0")).first()
        assert trial.binding == "scripted:oracle" and trial.outcome.operator == "sim"
        assert trial.outcome.extra["test_double"] is True


def test_a_different_seed_gives_different_layouts(tmp_path):
    path = write_protocol(tmp_path, ("centering",), trials=4)
    store, cid, _, _ = run(tmp_path, path, "a.db")
    extra = tmp_path / "seeded.yaml"
    extra.write_text(path.read_text().replace("seed: 11", "seed: 12"))
    store2, cid2, _, _ = run(tmp_path, extra, "b.db")

    def distances(st, c):
        with st.session() as s:
            return [
                t.outcome.extra["distance_mm"]
                for t in s.scalars(
                    select(m.Trial)
                    .where(m.Trial.campaign_id == c, m.Trial.policy == "pi0")
                    .order_by(m.Trial.initial_index)
                )
            ]

    assert distances(store, cid) != distances(store2, cid2)


@pytest.mark.parametrize(
    "mode,reason",
    [("raise", "policy raised RuntimeError"), ("nan", "NaN"), ("shape", "shape (4,)")],
)
def test_faulty_policy_makes_trials_invalid_and_the_campaign_goes_on(tmp_path, mode, reason):
    path = write_protocol(tmp_path, ("can_frontal",), trials=2)
    store, _cid, summary, text = run(
        tmp_path, path, "f.db", bindings={"pi0": f"scripted:faulty?mode={mode}&after=2"}
    )
    assert summary.invalid == 2 and summary.done == 2 and summary.remaining == 2
    with store.session() as s:
        bad = s.scalars(select(m.Trial).where(m.Trial.status == m.INVALID)).all()
        assert all(reason in t.invalid_reason and t.policy == "pi0" for t in bad)
        assert all(t.outcome_id is None for t in bad)
        repl = s.scalars(select(m.Trial).where(m.Trial.status == m.PENDING)).all()
        assert sorted(t.replaces_id for t in repl) == sorted(t.id for t in bad)
    assert reason in text


class _CtrlC(Policy):
    """Oracle that presses Ctrl-C once, in the middle of its second trial."""

    needs_images = False
    is_test_double = True
    episodes = 0

    def __init__(self, uri):
        from evo0_eval.policies.scripted import PickPlaceDouble

        self.uri, self.inner, self.steps = uri, PickPlaceDouble(uri), 0

    def reset(self, task, instruction):
        type(self).episodes += 1
        self.inner.reset(task, instruction)
        self.steps = 0

    def act(self, observation):
        self.steps += 1
        if type(self).episodes == 2 and self.steps == 10:
            os.kill(os.getpid(), signal.SIGINT)
        return self.inner.act(observation)


def test_ctrl_c_stops_after_the_current_trial_and_stores_it_whole(tmp_path):
    if "ctrlc" not in registry.schemes():
        registry.register_scheme("ctrlc", _CtrlC)
    _CtrlC.episodes = 0
    path = write_protocol(tmp_path, ("can_frontal",), trials=3)
    store, _cid, summary, text = run(
        tmp_path, path, "c.db", bindings={"pi0": "ctrlc:x", "evo0": "ctrlc:x"}
    )
    assert summary.interrupted and summary.done == 2 and summary.remaining == 4
    assert "Stopping after the current trial" in text
    with store.session() as s:
        # Nothing partial: exactly one outcome (and one score event) per done trial, none for
        # the trial that was being played when Ctrl-C came, nor for any pending one.
        done = s.scalars(select(m.Trial).where(m.Trial.status == m.DONE)).all()
        assert len(done) == 2 and all(t.outcome.extra["steps"] > 10 for t in done)
        stored = s.scalars(select(m.Outcome)).all()
        assert sorted(o.trial_id for o in stored) == sorted(t.id for t in done)
        scored = s.scalars(select(m.Event).where(m.Event.kind == "score")).all()
        assert sorted(e.trial_id for e in scored) == sorted(t.id for t in done)
        pending = s.scalars(select(m.Trial).where(m.Trial.status == m.PENDING)).all()
        assert len(pending) == 4 and all(t.outcome_id is None for t in pending)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_bindings_command_line_wins_and_every_policy_needs_one(tmp_path):
    from evo0_eval.protocol.loader import load_protocol

    protocol = load_protocol(write_protocol(tmp_path, ("centering",))).protocol
    binds = resolve_bindings(protocol, {"pi0": "scripted:oracle"})
    assert binds == {"pi0": "scripted:oracle", "evo0": "scripted:oracle"}
    with pytest.raises(UserError, match="did you mean 'evo0'"):
        resolve_bindings(protocol, {"evo": "scripted:oracle"})
    bare = protocol.model_copy(update={"sim": None})
    with pytest.raises(UserError, match="no sim binding for policy 'pi0'"):
        resolve_bindings(bare, {})


def test_ring_scores_use_the_full_scale(tmp_path):
    path = write_protocol(tmp_path, ("centering",), trials=6)
    store, cid, _, _ = run(tmp_path, path, "r.db")
    scores = [o[6] for o in outcomes(store, cid)]
    assert set(scores) <= set(range(6)) and max(scores) == 5
    assert np.mean([s for s, o in zip(scores, outcomes(store, cid)) if o[4] == "pi0"]) < 5


NOISY_AND_FAULTY = {
    "pi0": "scripted:noisy?lateral_mm=6&depth_mm=25&seed=3",
    "evo0": "scripted:faulty?mode=nan&after=1",
}


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_two_workers_store_every_field_exactly_as_one(tmp_path, method):
    """Not only success/score: every stored field of every trial (binding, status, invalid
    reason, seq, tags, stages, extra minus timings; codes are per campaign) with a noisy double whose outcomes
    vary, and a faulty one that leaves invalid trials and their replacements."""
    import multiprocessing as mp

    if method not in mp.get_all_start_methods():
        pytest.skip(f"no {method} start method on this platform")
    path = write_protocol(tmp_path, ("centering", "can_frontal"), trials=3)
    one = run(tmp_path, path, "one.db", bindings=NOISY_AND_FAULTY)
    two = run(
        tmp_path,
        path,
        f"two_{method}.db",
        workers=2,
        bindings=NOISY_AND_FAULTY,
        start_method=method,
    )
    a, b = trial_records(one[0], one[1]), trial_records(two[0], two[1])
    assert a == b
    statuses = {r["status"] for r in a}
    assert statuses == {"done", "invalid", "pending"}, statuses  # every path was exercised
    noisy = [r["outcome"] for r in a if r["policy"] == "pi0"]
    assert len({repr(o["extra"]) for o in noisy}) == len(noisy)  # the double really varies


def test_an_unknown_start_method_is_one_line(tmp_path):
    path = write_protocol(tmp_path, ("centering",))
    with pytest.raises(UserError, match="start method 'thread' is not available"):
        run(tmp_path, path, "m.db", workers=2, start_method="thread")


def test_a_campaign_runs_the_protocol_it_pinned(tmp_path):
    path = write_protocol(tmp_path, ("centering",))
    store, cid, protocol = new_campaign(tmp_path, path, db="pin.db")
    other = protocol.model_copy(update={"name": "edited"})
    with pytest.raises(UserError, match="created from another version of this protocol"):
        run_sim_campaign(store, cid, other, bindings={}, console=Console(file=io.StringIO()))


def test_each_policy_is_built_once_and_the_probe_instance_is_the_one_that_plays(tmp_path):
    from evo0_eval.backends.sim.bindings import probe_policies
    from evo0_eval.policies.scripted import make_scripted

    built = []

    def counting(uri, **options):
        built.append(uri)
        return make_scripted("scripted:oracle")

    if "counted" not in registry.schemes():
        registry.register_scheme("counted", lambda uri, **kw: counting_factory[0](uri, **kw))
    counting_factory[:] = [counting]
    path = write_protocol(tmp_path, ("centering",), trials=2)
    store, cid, protocol = new_campaign(tmp_path, path, db="once.db")
    binds = {"pi0": "counted:a", "evo0": "counted:b"}
    probed = probe_policies(binds, {})
    assert dict(probed) == {"pi0": True, "evo0": True} and built == ["counted:a", "counted:b"]
    summary = run_sim_campaign(
        store, cid, protocol, bindings=binds, probed=probed, console=Console(file=io.StringIO())
    )
    assert summary.done == 4 and built == ["counted:a", "counted:b"]  # not rebuilt to play


counting_factory: list = []
