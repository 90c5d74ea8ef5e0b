"""The sim's built-in scoring sanity check: a scene successful at reset, or one where a robot
standing still succeeds, stops the run in one line before anything is stored; a sane scene
is checked once per process; and a level's `instruction:` is what the sim's policy is told.

The two broken scenes below are TEST DOUBLES, deliberately wrong, registered only for the
test that uses them (the shipped registry never holds them)."""

from __future__ import annotations

import io
from typing import Literal

import numpy as np
import pytest
from rich.console import Console

from evo0_eval.backends.sim.runner import run_sim_campaign
from evo0_eval.backends.sim.scenes import SCENES
from evo0_eval.backends.sim.scenes.centering import Centering, CenteringSim
from evo0_eval.errors import UserError
from evo0_eval.policies.base import Observation, Policy
from tests.backends.sim.conftest import new_campaign, outcomes

pytestmark = pytest.mark.sim


class SuccessAtResetSim(CenteringSim):
    scene: Literal["test_double_success_at_reset"] = "test_double_success_at_reset"  # type: ignore[assignment]


class SuccessAtReset(Centering):
    """TEST DOUBLE, broken on purpose: its checks say success before anything has moved."""

    name = "test_double_success_at_reset"
    config_model = SuccessAtResetSim

    def checks(self, env, memo):
        return {"ring": 5, "grasped": True, "success": True}, {}


class StillWinsSim(CenteringSim):
    scene: Literal["test_double_still_wins"] = "test_double_still_wins"  # type: ignore[assignment]


class StillWins(Centering):
    """TEST DOUBLE, broken on purpose: success once half a second of sim time has passed,
    whatever the robot did (false at reset, true for a policy that holds still)."""

    name = "test_double_still_wins"
    config_model = StillWinsSim

    def checks(self, env, memo):
        done = env.data.time > 0.5
        return {"ring": 5 if done else 0, "grasped": done, "success": done}, {}


@pytest.fixture
def doubles(monkeypatch):
    for cls in (SuccessAtReset, StillWins):
        monkeypatch.setitem(SCENES._members, cls.name, cls)  # removed again after the test


def _protocol(tmp_path, scene: str, extra: str = "") -> object:
    path = tmp_path / f"{scene}.yaml"
    path.write_text(
        "name: sane\nversion: '1'\nseed: 3\npolicies: {baseline: a, compare: [b]}\n"
        "sim:\n  policies: {a: 'scripted:oracle', b: 'scripted:oracle'}\n"
        "tasks:\n  - {id: t, title: T, instruction: do it, trials: 1,\n"
        f"     score: {{kind: rings, max: 5}}, sim: {{scene: {scene}}}}}\n" + extra
    )
    return path


def _run(tmp_path, scene: str, extra: str = "", db: str = "t.db"):
    store, cid, protocol = new_campaign(tmp_path, _protocol(tmp_path, scene, extra), db=db)
    summary = run_sim_campaign(
        store, cid, protocol, bindings={}, console=Console(file=io.StringIO())
    )
    return store, cid, summary


@pytest.mark.parametrize(
    "scene,why",
    [
        ("test_double_success_at_reset", "success is already true at reset"),
        ("test_double_still_wins", "a policy that holds still succeeds (after "),
    ],
)
def test_a_scene_that_cannot_tell_policies_apart_stops_the_run_in_one_line(
    tmp_path, doubles, scene, why
):
    with pytest.raises(UserError) as info:
        _run(tmp_path, scene)
    line = str(info.value)
    assert "\n" not in line and why in line
    assert line.startswith(f"task t: scene {scene!r} fails the scoring sanity check: ")
    assert info.value.location == "task t"
    from evo0_eval.store.schema.db import open_store

    with open_store(str(tmp_path / "t.db"), create=False) as store:
        cid = 1
        assert outcomes(store, cid) == []  # nothing was stored


def test_a_sane_scene_is_checked_once_per_process_and_the_run_goes_on(tmp_path, monkeypatch):
    from evo0_eval.backends.sim import sanity
    from evo0_eval.backends.sim.episode import SimWorker, TrialSpec

    calls: list[str] = []
    real = sanity.scene_problem
    monkeypatch.setattr(sanity, "_PASSED", set())
    monkeypatch.setattr(sanity, "scene_problem", lambda w, s: calls.append(s.task) or real(w, s))
    store, _cid, summary = _run(tmp_path, "centering")
    assert summary.done == 2 and calls == ["t"]
    worker = SimWorker(_pinned(store), 3, {"a": "scripted:oracle"})
    try:
        sanity.check_scenes(worker, [TrialSpec(9, 9, "c", "t", None, None, 0, "a")])
        assert calls == ["t"]  # the same scene, seed and layout: not asked again
        sanity.check_scenes(worker, [TrialSpec(9, 9, "c", "t", None, None, 1, "a")])
        assert calls == ["t", "t"]  # another initial condition is another question
    finally:
        worker.close()
        store.close()


def _pinned(store):
    from evo0_eval.store.writes import lookups

    with store.session() as s:
        return lookups.campaign_protocol(lookups.get_campaign(s, 1))


class Listener(Policy):
    """Records the instruction it is reset with and observes; then stands still."""

    needs_images = False
    heard: list[str] = []  # one list for the test, on purpose

    def reset(self, task: str, instruction: str) -> None:
        self.heard.append(instruction)

    def act(self, observation: Observation) -> np.ndarray:
        self.heard.append(observation.instruction)
        return np.asarray(observation.state, float)


def test_the_sim_policy_is_told_the_levels_instruction(tmp_path):
    from evo0_eval.backends.sim.episode import SimWorker, TrialSpec

    extra = (
        "conditions:\n  - {id: base, title: Base, sim: {disturbance: none}}\n"
        "  - {id: lang, title: Lang, instruction: '{instruction} slowly'}\n"
    )
    _store, _cid, protocol = new_campaign(tmp_path, _protocol(tmp_path, "centering", extra))
    worker = SimWorker(protocol, 3, {"a": "x"}, policies={"a": Listener()})
    try:
        for cond, want in (("lang", "do it slowly"), ("base", "do it")):
            Listener.heard = []
            worker.run(TrialSpec(1, 1, "c", "t", cond, cond, 0, "a"))
            assert Listener.heard and set(Listener.heard) == {want}
    finally:
        worker.close()
        _store.close()
