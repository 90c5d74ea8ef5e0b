"""The ring kind's edges, each one a mutation the kind's main tests let through
(scripts/mutation_check.py): the field limits, ring 0 and max as answers and labels, the
three-digit input bound, label order in the prompt, the import message's excerpt, and the
API's refusal of booleans."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from evo0_eval.scores import RingsScore, RowScore, ScoreError

from .test_kinds import FakeTerm, _row


def test_the_default_is_five_rings_and_the_limits_are_one_to_ten():
    assert RingsScore(kind="rings").max == 5
    assert RingsScore(kind="rings", max=1).max == 1
    assert RingsScore(kind="rings", max=10).max == 10
    for bad in (0, 11, "5", 5.0):  # strict: a string or float is not a ring count
        with pytest.raises(ValidationError):
            RingsScore(kind="rings", max=bad)


def test_ring_zero_and_max_are_answers_and_labels():
    kind = RingsScore(kind="rings", max=3, labels={0: "missed", 3: "bullseye"})
    assert kind.parse_ring("0") == 0 and kind.parse_ring("3") == 3
    for bad in ("4", "-1"):
        with pytest.raises(ScoreError):
            kind.parse_ring(bad)
    with pytest.raises(ValidationError, match="ring label 4 is outside 0..3"):
        RingsScore(kind="rings", max=3, labels={4: "beyond"})


def test_at_most_three_digits_are_read():
    kind = RingsScore(kind="rings", max=10)
    assert kind.parse_ring("010") == 10
    with pytest.raises(ScoreError, match="must be an integer"):
        kind.parse_ring("0005")


def test_the_prompt_lists_every_label_from_the_innermost_ring_down():
    kind = RingsScore(kind="rings", max=5, labels={5: "a", 4: "b", 1: "c", 0: "d"})
    term = FakeTerm(["4"])
    assert kind.ask(term).score == 4
    said = [line.strip() for line in term.said]
    assert said[:4] == ["5 = a", "4 = b", "1 = c", "0 = d"]


def test_an_imported_score_is_shown_in_an_excerpt_of_forty_characters():
    kind = RingsScore(kind="rings", max=5)
    exact = "x" * 38  # repr adds two quotes: 40 characters, shown whole
    with pytest.raises(ScoreError) as shown:
        kind.from_row(_row(score=exact))
    assert repr(exact) in str(shown.value)
    longer = "y" * 39
    with pytest.raises(ScoreError) as cut:
        kind.from_row(_row(score=longer))
    assert repr(longer) not in str(cut.value) and str(cut.value).endswith("…")
    assert len(str(cut.value).split("not ", 1)[1]) == 40
    assert kind.from_row(_row(score="5")) == {"score": 5}
    assert isinstance(_row(score="5"), RowScore)


def test_the_api_refuses_a_boolean_as_a_ring():
    kind = RingsScore(kind="rings", max=5)
    for bad in (True, False, 2.0, None):
        with pytest.raises(ScoreError, match="a ring score is an integer 0..5"):
            kind.parse_api(bad)
    assert kind.parse_api(3).score == 3 and kind.parse_api("3").score == 3
