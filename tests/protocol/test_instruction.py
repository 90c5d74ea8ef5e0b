"""`instruction:` on a condition level: validated where it is written, resolved per cell
(`Cell.instruction`), and left out of the canonical JSON while unset."""

from __future__ import annotations

import pytest

from evo0_eval.errors import ProtocolErrors
from evo0_eval.protocol.loader import load_protocol
from tests.conftest import PROTOCOLS, write

HEAD = """\
name: worded
version: "1"
policies: {baseline: a, compare: [b]}
tasks:
  - {id: pick, title: Pick, instruction: pick up the can, trials: 2}
"""
TWO_TASKS = HEAD + "  - {id: place, title: Place, instruction: put the can down, trials: 2}\n"


def _load(tmp_path, text):
    return load_protocol(write(tmp_path / "p.yaml", text))


def _errors(tmp_path, text) -> list[str]:
    with pytest.raises(ProtocolErrors) as info:
        _load(tmp_path, text)
    return info.value.lines


def test_each_cell_gets_its_levels_words_and_the_base_keeps_the_tasks(tmp_path):
    p = _load(
        tmp_path,
        TWO_TASKS
        + """\
conditions:
  - {id: base, title: Base}
  - id: language
    title: Language
    levels:
      - {id: distract, title: Distractor, instruction: "{instruction}, then wave"}
      - {id: braces, title: Braces, instruction: "{{instruction}} {instruction}"}
  - {id: german, title: German, tasks: [pick], instruction: heb die Dose auf}
""",
    ).protocol
    got = {c.key: c.instruction for c in p.cells()}
    assert got[("pick", "base", "base")] == "pick up the can"
    assert got[("place", "language", "distract")] == "put the can down, then wave"
    assert got[("pick", "language", "braces")] == "{instruction} pick up the can"
    assert got[("pick", "german", "german")] == "heb die Dose auf"


@pytest.mark.parametrize(
    "level,needle",
    [
        ('instruction: "  "', "instruction must be visible text"),
        ('instruction: "a\\0b"', "instruction must be visible text"),
        ('instruction: ""', "at least 1 character"),
        ('instruction: "{task} now"', "unknown placeholder {task}; use {instruction}"),
        ('instruction: "{instruction!r}"', "may not have a format spec or conversion"),
        ('instruction: "x{"', "write {{ and }} for literal braces"),
        ("instruction: 5", "valid string"),
    ],
)
def test_a_bad_instruction_is_one_line_at_its_place(tmp_path, level, needle):
    text = (
        HEAD
        + f"conditions:\n  - id: c\n    title: C\n    levels:\n      - {{id: l, title: L, {level}}}\n"
    )
    errors = _errors(tmp_path, text)
    assert len(errors) == 1, errors
    assert errors[0].startswith(f"{tmp_path / 'p.yaml'}:10:") and needle in errors[0], errors


def test_a_whole_instruction_under_a_condition_of_two_tasks_is_refused(tmp_path):
    text = TWO_TASKS + (
        "conditions:\n  - id: c\n    title: C\n    levels:\n"
        "      - {id: l, title: L, instruction: grab the tin}\n"
    )
    (line,) = _errors(tmp_path, text)
    assert line.startswith(f"{tmp_path / 'p.yaml'}:11:")
    assert "conditions[0].levels[0].instruction: a whole instruction" in line
    assert "runs 2 tasks (pick, place)" in line
    # the same words restricted to one task, or written around {instruction}, are fine
    _load(tmp_path, text.replace("    levels:", "    tasks: [pick]\n    levels:"))
    _load(tmp_path, text.replace("grab the tin", '"{instruction} quickly"'))


def test_unset_instructions_and_photos_leave_the_hash_alone_set_ones_change_it(tmp_path):
    text = (PROTOCOLS / "robustness.yaml").read_text()
    plain = _load(tmp_path, text)
    assert '"instruction":null' not in plain.canonical_json
    assert '"reference_photo"' not in plain.canonical_json
    worded = text + (
        "  - id: language\n    title: Language\n    levels:\n"
        "      - {id: para, title: Paraphrase, instruction: place the can onto the shelf}\n"
    )
    assert _load(tmp_path, worded).sha256 != plain.sha256
    photo = text.replace("    trials: 10\n", "    trials: 10\n    reference_photo: rig.png\n")
    assert _load(tmp_path, photo).sha256 != plain.sha256


def test_a_pinned_protocol_keeps_its_instructions(tmp_path):
    from evo0_eval.protocol.loader import protocol_from_json

    loaded = _load(
        tmp_path,
        HEAD + "conditions:\n  - {id: c, title: C, instruction: '{instruction} slowly'}\n",
    )
    again = protocol_from_json(loaded.canonical_json)
    assert [c.instruction for c in again.cells()] == ["pick up the can slowly"]


def test_the_shipped_language_example_loads_with_its_words():
    from tests.conftest import REPO

    p = load_protocol(REPO / "examples" / "language-robustness.yaml").protocol
    assert {c.key.level: c.instruction for c in p.cells()} == {
        "base": "put the can on the shelf",
        "paraphrase": "place the tin on the shelf",
        "distractor_words": "put the can on the shelf, and ignore the red bottle next to it",
        "chinese": "把罐子放到架子上",
    }
    assert p.tasks[0].reference_photo == "rig/can_frontal.png"


def test_a_conditions_instruction_is_its_levels_default(tmp_path):
    p = _load(
        tmp_path,
        HEAD
        + """\
conditions:
  - id: lang
    title: Lang
    instruction: "{instruction} now"
    levels:
      - {id: plain, title: Plain}
      - {id: own, title: Own, instruction: grab it}
""",
    ).protocol
    assert [c.instruction for c in p.cells()] == ["pick up the can now", "grab it"]
