"""Each score kind owns its behaviour: parse, prompts, validate, describe, metrics, full marks,
scene checks and import columns; the registry names the kinds and suggests a near miss."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from evo0_eval import scores
from evo0_eval.protocol.tasks import Task
from evo0_eval.scores import BinaryScore, Outcome, RingsScore, RowScore, ScoreError, StagesScore

RINGS = RingsScore(kind="rings", max=3, labels={0: "dropped", 3: "bullseye"})
STAGES = StagesScore(kind="stages", stages=["picked", "placed"])


def _row(success="", score="", stages=None) -> RowScore:
    def flag(text, what):
        return scores.parse_yes_no(str(text))

    def stage_results(value, names):
        return tuple(flag(v, n) for v, n in zip(value, names))

    return RowScore(success, score, stages, flag, stage_results)


class FakeTerm:
    """The two calls a kind's prompts make, answering from a script."""

    def __init__(self, answers):
        self.answers, self.said, self.prompts = list(answers), [], []

    def say(self, text):
        self.said.append(text)

    def ask_until(self, prompt, parse):
        self.prompts.append(prompt)
        while True:
            try:
                return parse(self.answers.pop(0))
            except ScoreError:
                continue


def test_registry_lists_the_kinds_in_union_order():
    assert scores.kinds() == ("binary", "rings", "stages")
    assert scores.kind_class("rings") is RingsScore
    assert scores.spec_classes() == (BinaryScore, RingsScore, StagesScore)


@pytest.mark.parametrize(
    "name,hint",
    [
        ("ringz", "did you mean 'rings'?"),
        ("stage", "'stages'"),
        ("xyz", "known: binary, rings, stages"),
    ],
)
def test_unknown_kind_suggests_the_nearest(name, hint):
    with pytest.raises(ScoreError, match="unknown score kind") as exc:
        scores.kind_class(name)
    assert hint in str(exc.value) and "\n" not in str(exc.value)


def test_a_kind_registers_once():
    with pytest.raises(ValueError, match="already registered"):
        scores.base.register(RingsScore)


def test_binary():
    spec = BinaryScore()
    assert spec.parse_text(" Yes ") == Outcome(success=True)
    with pytest.raises(ScoreError, match="answer y or n"):
        spec.parse_text("maybe")
    spec.check(Outcome(success=False))
    with pytest.raises(ScoreError, match="success and nothing else"):
        spec.check(Outcome(success=True, score=1))
    assert spec.describe(Outcome(success=False)) == "failure"
    assert spec.metrics == ("success",) and spec.max_score is None and not spec.ordinal
    assert spec.full_marks(Outcome(success=True)) and not spec.full_marks(Outcome(success=False))
    assert spec.ask(FakeTerm(["perhaps", "n"])) == Outcome(success=False)
    assert spec.from_checks({"success": 1}, tags=("t",)) == Outcome(success=True, tags=("t",))
    assert spec.scene_problem("s", {"success"}, None) is None
    assert "needs a rings score" in spec.scene_problem("s", {"ring"}, None)
    assert spec.from_row(_row(success="y")) == {"success": True}
    with pytest.raises(ScoreError, match="only success"):
        spec.from_row(_row(success="y", score="2"))


def test_rings():
    assert RINGS.parse_text("3") == Outcome(score=3)
    for bad, msg in (("4", "outside 0..3"), ("٣", "integer"), ("", "enter a ring score")):
        with pytest.raises(ScoreError, match=msg):
            RINGS.parse_text(bad)
    RINGS.check(Outcome(score=0))
    with pytest.raises(ScoreError, match="in 0..3"):
        RINGS.check(Outcome(score=5))
    with pytest.raises(ScoreError, match="no stages"):
        RINGS.check(Outcome(score=1, stages=(True,)))
    assert RINGS.describe(Outcome(score=2)) == "2/3"
    assert RINGS.metrics == ("score",) and RINGS.max_score == 3 and RINGS.ordinal
    assert RINGS.full_marks(Outcome(score=3)) and not RINGS.full_marks(Outcome(score=2))
    term = FakeTerm(["9", "2"])
    assert RINGS.ask(term) == Outcome(score=2)
    assert term.said == ["  3 = bullseye", "  0 = dropped"] and term.prompts == [
        "ring score [0-3] >"
    ]
    assert RINGS.from_checks({"ring": 2}) == Outcome(score=2)
    assert RINGS.scene_problem("s", {"ring"}, SimpleNamespace(rings_mm=(1, 2, 3))) is None
    assert "has 2 rings" in RINGS.scene_problem("s", {"ring"}, SimpleNamespace(rings_mm=(1, 2)))
    assert "cannot score rings" in RINGS.scene_problem("s", {"success"}, None)
    assert RINGS.from_row(_row(score="2")) == {"score": 2}
    with pytest.raises(ScoreError, match="no success column"):
        RINGS.from_row(_row(success="y", score="2"))
    with pytest.raises(ScoreError, match="integer 0..3, not '1_0'"):
        RINGS.from_row(_row(score="1_0"))


def test_stages():
    assert STAGES.parse_text("picked=y;placed=n") == Outcome(success=False, stages=(True, False))
    with pytest.raises(ScoreError, match="cannot succeed when 'picked' failed"):
        STAGES.parse_text("n,y")
    with pytest.raises(ScoreError, match="expected 2 stage results"):
        STAGES.parse_text("y")
    STAGES.check(Outcome(success=True, stages=(True, True)))
    with pytest.raises(ScoreError, match="must equal the last stage"):
        STAGES.check(Outcome(success=True, stages=(True, False)))
    with pytest.raises(ScoreError, match="needs its stages"):
        STAGES.check(Outcome(success=True))
    assert STAGES.describe(Outcome(success=False, stages=(True, False))) == "picked=y, placed=n"
    assert STAGES.metrics == ("picked", "placed") and STAGES.stage_names() == ("picked", "placed")
    assert STAGES.per_stage and not STAGES.ordinal and STAGES.max_score is None
    term = FakeTerm(["n"])  # the second stage is answered for the operator
    assert STAGES.ask(term) == Outcome(success=False, stages=(False, False))
    assert term.said == ["placed: n (an earlier stage failed)"]
    assert STAGES.from_checks({"picked": 0, "placed": 1}) == Outcome(
        success=False, stages=(False, False)
    )
    assert "cannot score stage 'placed' (it can: picked)" in STAGES.scene_problem(
        "s", {"picked", "ring"}, None
    )
    assert STAGES.from_row(_row(stages=["y", "n"])) == {"stages": (True, False), "success": False}


def test_the_protocol_union_is_built_from_the_registry():
    t = Task(
        id="t", title="T", instruction="i", trials=1, score={"kind": "stages", "stages": ["a"]}
    )
    assert isinstance(t.score, StagesScore)
    assert isinstance(Task(id="t", title="T", instruction="i", trials=1).score, BinaryScore)
