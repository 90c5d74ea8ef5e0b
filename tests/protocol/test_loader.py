from pathlib import Path

import pytest

from evo0_eval.errors import ProtocolErrors
from evo0_eval.protocol import load_protocol
from evo0_eval.protocol.schema import RingsScore, StagesScore
from tests.conftest import PROTOCOLS, SMALL, write


def errors_of(path: Path) -> list[str]:
    with pytest.raises(ProtocolErrors) as info:
        load_protocol(path)
    return info.value.lines


def test_shipped_realworld_matches_table_one():
    p = load_protocol(PROTOCOLS / "realworld.yaml").protocol
    assert [(t.id, t.trials) for t in p.tasks] == [
        ("centering", 15),
        ("peg_in_hole", 15),
        ("middle_bottle", 15),
        ("can_shelf", 10),
        ("transparent", 20),
    ]
    ring = p.tasks[0].score
    assert isinstance(ring, RingsScore) and ring.max == 5 and "grasp" in ring.labels[0]
    assert all(t.score.kind == "binary" for t in p.tasks[1:])
    assert p.policies.baseline == "pi0" and p.policies.compare == ["evo0"]


def test_shipped_robustness_matches_table_two():
    p = load_protocol(PROTOCOLS / "robustness.yaml").protocol
    levels = [(c.key[1], c.key[2]) for c in p.cells()]
    assert levels == [
        ("base", "base"),
        ("distractor", "distractor"),
        ("background", "blue_cloth"),
        ("position", "back_10mm"),
        ("position", "back_20mm"),
        ("position", "back_30mm"),
        ("height", "up_5mm"),
        ("height", "up_10mm"),
        ("height", "up_15mm"),
        ("camera", "tilt_up_10deg"),
        ("camera", "tilt_down_10deg"),
    ]
    assert all(c.task.trials == 10 for c in p.cells())
    distractor = p.cells()[1].score
    assert isinstance(distractor, StagesScore) and distractor.stages == ["picked_correct", "placed"]
    assert p.condition("position").levels[2].magnitude == 30


def test_every_error_has_a_location_and_did_you_mean(tmp_path):
    f = write(
        tmp_path / "bad.yaml",
        """\
        name: bad
        version: 1
        policies: {baseline: a, compare: [b]}
        tasks:
          - id: t1
            title: T
            instruction: i
            trials: 0
            score: {kind: rings, max: 11}
            setpu: x
          - id: t1
            title: T
            instruction: i
            trials: 1
            score: {kind: stages, stages: []}
        conditons: []
        """,
    )
    lines = errors_of(f)
    text = "\n".join(lines)
    assert f"{f}:8:13: tasks[0].trials" in text
    assert f"{f}:9:31: tasks[0].score.max" in text
    assert "unknown key 'setpu' in tasks[0] (did you mean 'setup'?)" in text
    assert f"{f}:11:9: duplicate task id 't1'" in text
    assert "tasks[1].score.stages" in text
    assert "unknown key 'conditons' (did you mean 'conditions'?)" in text
    assert all(line.startswith(f"{f}:") for line in lines)


@pytest.mark.parametrize(
    "body, needle",
    [
        ("name: x\nversion: 1\npolicies: {baseline: a, compare: [a]}\ntasks: []\n", "listed twice"),
        (
            "name: x\nversion: 1\npolicies: {baseline: a, compare: [b]}\ntasks:\n  - {id: t, title: T, instruction: i, trials: 2, score: {kind: rings, max: 0}}\n",
            "score.max",
        ),
        (
            "name: x\nversion: 1\npolicies: {baseline: a, compare: [b]}\ntasks:\n  - {id: t, title: T, instruction: i, trials: 2, score: {kind: percent}}\n",
            "unknown score kind",
        ),
        (
            "name: x\nversion: 1\npolicies: {baseline: a, compare: [b]}\ntasks:\n  - {id: t, title: T, instruction: i, trials: two}\n",
            "valid integer",
        ),
        (
            "name: x\nversion: 1\npolicies: {baseline: a}\ntasks:\n  - {id: t, title: T, instruction: i, trials: 2}\n",
            "policies.compare: required",
        ),
        ("name: x\nversion: 1\n  bad: [\n", "YAML syntax error"),
        ("name: x\nname: y\n", "duplicate key 'name'"),
    ],
)
def test_specific_errors(tmp_path, body, needle):
    lines = errors_of(write(tmp_path / "p.yaml", body))
    assert any(needle in line for line in lines), lines


def test_include_local_keys_win_and_lists_merge_by_id(tmp_path):
    write(tmp_path / "base.yaml", SMALL)
    f = write(
        tmp_path / "variant.yaml",
        """\
        include: base.yaml
        version: 2
        tasks:
          - id: pick
            trials: 3
          - id: extra
            title: Extra
            instruction: more
            trials: 1
        """,
    )
    p = load_protocol(f).protocol
    assert p.name == "small" and p.version == "2"
    assert [(t.id, t.trials) for t in p.tasks] == [("ring", 2), ("pick", 3), ("extra", 1)]
    assert p.task("pick").setup == "Can on sticker {initial}."


def test_include_errors_point_into_the_right_file(tmp_path):
    write(
        tmp_path / "base.yaml",
        SMALL.replace('trials: 2\n    setup: "Can', 'trials: -1\n    setup: "Can'),
    )
    f = write(tmp_path / "variant.yaml", "include: base.yaml\nversion: 2\n")
    lines = errors_of(f)
    assert any(
        line.startswith(f"{tmp_path / 'base.yaml'}:") and "trials" in line for line in lines
    ), lines


def test_include_cycle_and_missing_file(tmp_path):
    write(tmp_path / "a.yaml", "include: b.yaml\nname: a\n")
    write(tmp_path / "b.yaml", "include: a.yaml\n")
    assert any("include cycle" in line for line in errors_of(tmp_path / "a.yaml"))
    write(tmp_path / "c.yaml", "include: nowhere.yaml\n")
    assert any(
        "included file not found: nowhere.yaml" in line and ":1:" in line
        for line in errors_of(tmp_path / "c.yaml")
    )


def test_initial_conditions_must_match_trials(tmp_path):
    body = SMALL.replace(
        'trials: 2\n    setup: "Can', 'trials: 2\n    initial_conditions: [A]\n    setup: "Can'
    )
    assert any(
        "initial_conditions has 1 labels" in line
        for line in errors_of(write(tmp_path / "p.yaml", body))
    )


def test_sha_changes_with_content_and_not_with_comments(tmp_path):
    a = load_protocol(write(tmp_path / "a.yaml", SMALL))
    b = load_protocol(write(tmp_path / "b.yaml", "# comment\n" + SMALL))
    c = load_protocol(write(tmp_path / "c.yaml", SMALL.replace("center it", "centre it")))
    assert a.sha256 == b.sha256 != c.sha256


def test_cells_respect_condition_task_lists(small_protocol):
    p = load_protocol(small_protocol).protocol
    assert [c.key for c in p.cells()] == [
        ("ring", "base", "base"),
        ("pick", "base", "base"),
        ("pick", "distractor", "distractor"),
    ]
