"""Each score kind owns its web-console forms (spec JSON, API value, API and form parsers,
prefill), and the trial page picks the kind's partial by name, falling back to a text box:
so a new kind is its module (plus, only for a new widget, one template)."""

from __future__ import annotations

from pathlib import Path

import pytest

from evo0_eval.scores import BinaryScore, Outcome, RingsScore, ScoreError, ScoreSpec, StagesScore

BINARY = BinaryScore()
RINGS = RingsScore(kind="rings", max=3, labels={3: "bullseye", 0: "dropped"})
STAGES = StagesScore(kind="stages", stages=["picked", "placed"])
INCLUDE = '{% include ["score/" ~ spec.kind ~ ".html", "score/_text.html"] %}'


def test_web_spec_carries_what_each_kinds_inputs_need():
    assert BINARY.web_spec() == {"kind": "binary"}
    assert RINGS.web_spec() == {
        "kind": "rings",
        "max": 3,
        "labels": {"0": "dropped", "3": "bullseye"},
    }
    assert STAGES.web_spec() == {"kind": "stages", "stages": ["picked", "placed"]}


def test_api_value_and_parse_api_round_trip():
    for spec, outcome in [
        (BINARY, Outcome(success=False)),
        (RINGS, Outcome(score=2)),
        (STAGES, Outcome(success=False, stages=(True, False))),
    ]:
        assert spec.parse_api(spec.api_value(outcome)) == outcome
    assert STAGES.parse_api(["y", "n"]) == Outcome(success=False, stages=(True, False))
    with pytest.raises(ScoreError, match="true or false"):
        BINARY.parse_api(1)
    with pytest.raises(ScoreError, match="integer 0..3"):
        RINGS.parse_api(True)
    with pytest.raises(ScoreError, match="list of 2 booleans"):
        STAGES.parse_api("y,n")
    with pytest.raises(ScoreError, match="'placed' cannot succeed"):
        STAGES.parse_api([False, True])


def test_parse_form_reads_each_kinds_inputs_and_prefill_reselects_them():
    cases = [
        (BINARY, {"success": "y"}, Outcome(success=True)),
        (RINGS, {"score": "3"}, Outcome(score=3)),
        (
            STAGES,
            {"stage_picked": "n", "stage_placed": "y"},  # placed is not asked
            Outcome(success=False, stages=(False, False)),
        ),
    ]
    for spec, form, outcome in cases:
        assert spec.parse_form(form) == outcome
        assert spec.parse_form(spec.prefill(outcome)) == outcome
    with pytest.raises(ScoreError, match="choose success or failure"):
        BINARY.parse_form({})
    with pytest.raises(ScoreError, match="answer stage 'placed'"):
        STAGES.parse_form({"stage_picked": "y"})
    assert STAGES.prefill(Outcome(success=True)) == {}


def test_only_staged_kinds_read_stage_rows():
    assert [s.needs_stage_rows for s in (BINARY, RINGS, STAGES)] == [False, False, True]


def test_base_defaults_go_through_the_kinds_text_form():
    """A kind that adds no console code still scores through its parse_text."""
    assert ScoreSpec.parse_form(RINGS, {"score": "1"}) == Outcome(score=1)
    assert ScoreSpec.parse_api(BINARY, "n") == Outcome(success=False)
    with pytest.raises(ScoreError, match="a rings score is a string"):
        ScoreSpec.parse_api(RINGS, 2)
    assert ScoreSpec.prefill(RINGS, Outcome(score=1)) == {}


def test_trial_page_picks_the_kinds_partial_or_the_text_box():
    pytest.importorskip("fastapi")
    from evo0_eval.web.pages import TEMPLATES

    assert INCLUDE in (Path(TEMPLATES.env.loader.searchpath[0]) / "trial.html").read_text()
    template = TEMPLATES.env.from_string(INCLUDE)
    rings = template.render(spec=RINGS.web_spec(), values={"score": "2"})
    assert 'id="score-rings"' in rings and 'value="2" checked' in rings and "bullseye" in rings
    stages = template.render(spec=STAGES.web_spec(), values={})
    assert stages.count('class="choices two stage"') == 2
    other = template.render(spec={"kind": "newkind"}, values={"score": "7 of 9"})
    assert 'id="score-newkind"' in other and 'name="score" value="7 of 9"' in other
