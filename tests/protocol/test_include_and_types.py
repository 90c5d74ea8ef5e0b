"""Include confinement, --allow-include-outside, short excerpts, strict types, ASCII ring scores."""

from __future__ import annotations

import pytest

from evo0_eval.errors import ProtocolErrors
from evo0_eval.protocol import load_protocol
from evo0_eval.protocol.schema import RingsScore
from evo0_eval.scoring import ScoreError, parse_ring, parse_tags, parse_yes_no
from tests.conftest import SMALL, cli, write

SECRET = "root_secret_hash_0123456789abcdef"


def errors_of(path, **kw) -> list[str]:
    with pytest.raises(ProtocolErrors) as info:
        load_protocol(path, **kw)
    return info.value.lines


@pytest.mark.slow
def test_include_outside_the_tree_is_refused_unless_allowed(tmp_path):
    write(tmp_path / "shared" / "base.yaml", SMALL)
    proto = write(tmp_path / "proj" / "p.yaml", "include: ../shared/base.yaml\nversion: 2\n")
    lines = errors_of(proto)
    assert len(lines) == 1 and lines[0].startswith(
        f"{proto}:1:10: include '../shared/base.yaml' is outside the protocol's directory"
    )
    assert "--allow-include-outside" in lines[0]
    assert load_protocol(proto, allow_include_outside=True).protocol.version == "2"
    r = cli("validate", str(proto))
    assert r.returncode == 1 and "outside" in r.stderr and "Traceback" not in r.stderr
    r = cli("validate", str(proto), "--allow-include-outside")
    assert r.returncode == 0 and "ok: small version 2" in r.stdout
    r = cli("plan", str(proto), "--allow-include-outside", "--format", "json")
    assert r.returncode == 0 and r.stdout.startswith("[")


def test_a_symlink_inside_the_tree_cannot_point_outside(tmp_path):
    write(tmp_path / "outside.yaml", SMALL)
    (tmp_path / "proj").mkdir()
    (tmp_path / "proj" / "link.yaml").symlink_to(tmp_path / "outside.yaml")
    proto = write(tmp_path / "proj" / "p.yaml", "include: link.yaml\n")
    assert "outside" in errors_of(proto)[0]


def test_a_marker_file_widens_the_tree_to_its_directory(tmp_path):
    write(tmp_path / "protocols" / "base.yaml", SMALL)
    proto = write(tmp_path / "protocols" / "sim" / "p.yaml", "include: ../base.yaml\nversion: 3\n")
    assert "outside" in errors_of(proto)[0]
    (tmp_path / "protocols" / ".evo0-protocols").write_text("")
    assert load_protocol(proto).protocol.version == "3"
    escape = write(tmp_path / "protocols" / "sim" / "q.yaml", "include: ../../x.yaml\n")
    write(tmp_path / "x.yaml", SMALL)
    assert "outside" in errors_of(escape)[0]


def test_an_allowed_foreign_file_is_never_echoed(tmp_path):
    shadow = write(
        tmp_path / "etc" / "shadow", "".join(f"user{i}_{'k' * 60}: {SECRET}\n" for i in range(5))
    )
    proto = write(tmp_path / "proj" / "p.yaml", f"include: {shadow}\n" + SMALL)
    lines = errors_of(proto, allow_include_outside=True)
    assert len(lines) == 5 and all("unknown key" in line for line in lines)
    assert all(SECRET not in line and "k" * 45 not in line for line in lines), lines
    # a plain file of lines is one scalar: refused as not a mapping, without its text
    write(tmp_path / "etc" / "passwd", f"root:x:0:0:{SECRET}:/root:/bin/bash\n")
    proto2 = write(
        tmp_path / "proj" / "q.yaml", f"include: {tmp_path / 'etc' / 'passwd'}\n" + SMALL
    )
    lines = errors_of(proto2, allow_include_outside=True)
    assert len(lines) == 1 and "is not a mapping" in lines[0] and SECRET not in lines[0]


def test_pattern_errors_quote_a_short_excerpt(tmp_path):
    long_id = "bad id " + "z" * 500
    proto = write(tmp_path / "p.yaml", SMALL.replace("id: ring", f"id: '{long_id}'"))
    lines = errors_of(proto)
    assert len(lines) == 1 and "tasks[0].id" in lines[0]
    assert "z" * 50 not in lines[0] and len(lines[0]) < 300, lines


@pytest.mark.parametrize(
    "old, new, needle",
    [
        (
            "trials: 2\n    score",
            "trials: true\n    score",
            "tasks[0].trials: Input should be a valid integer",
        ),
        (
            "trials: 2\n    score",
            "trials: '2'\n    score",
            "tasks[0].trials: Input should be a valid integer",
        ),
        (
            "trials: 2\n    score",
            "trials: 2.0\n    score",
            "tasks[0].trials: Input should be a valid integer",
        ),
        ("max: 5", "max: '5'", "tasks[0].score.max: Input should be a valid integer"),
        ("seed: 7", "seed: 7.0", "seed: Input should be a valid integer"),
        ("seed: 7", "seed: false", "seed: Input should be a valid integer"),
        ("seed: 7", "seed: 7\nblinding: 'yes'", "blinding: Input should be a valid boolean"),
        ("seed: 7", "seed: 7\nblinding: 1", "blinding: Input should be a valid boolean"),
    ],
)
def test_strict_types(tmp_path, old, new, needle):
    assert old in SMALL
    lines = errors_of(write(tmp_path / "p.yaml", SMALL.replace(old, new, 1)))
    assert len(lines) == 1 and needle in lines[0], lines


def test_ints_still_count_as_floats_and_shipped_json_round_trips(tmp_path):
    from evo0_eval.protocol.loader import protocol_from_json

    body = (
        SMALL
        + "  - id: pos\n    title: Pos\n    levels: [{id: l1, title: L1, magnitude: 10, unit: mm}]\n"
    )
    loaded = load_protocol(write(tmp_path / "p.yaml", body))
    assert loaded.protocol.condition("pos").levels[0].magnitude == 10.0
    assert protocol_from_json(loaded.canonical_json) == loaded.protocol  # ring label keys as text


@pytest.mark.parametrize("text", ["５", "\u0663", "\u09e9", "+3", "1_0", "3.0", " -1", "²"])
def test_ring_scores_take_ascii_digits_only(text):
    with pytest.raises(ScoreError, match="must be an integer"):
        parse_ring(RingsScore(kind="rings", max=5), text)


def test_ring_scores_accept_plain_digits():
    spec = RingsScore(kind="rings", max=5)
    assert [parse_ring(spec, t) for t in ("0", " 5 ", "03")] == [0, 5, 3]
    with pytest.raises(ScoreError, match="outside 0..5"):
        parse_ring(spec, "6")


def test_huge_bad_answers_are_not_echoed_whole():
    huge = "q" * 30_000_000
    for parse in (
        parse_yes_no,
        lambda t: parse_ring(RingsScore(kind="rings", max=5), t),
        lambda t: parse_tags(["no_grasp"], t),
    ):
        with pytest.raises(ScoreError) as info:
            parse(huge)
        assert len(str(info.value)) < 200
