"""Hostile protocols, round two (issue 26, item 10): what still escaped as a traceback, or as an
error without a real FILE:LINE:COL, after round one.

`!!timestamp abc` and `!!bool abc` raised AttributeError and KeyError from PyYAML's
constructors; an include name longer than the file system allows raised ENAMETOOLONG; an
error of the whole protocol (pydantic's model checks) in a file with `include:` pointed at
`<protocol>:1:1`, a file that does not exist.
"""

from __future__ import annotations

import copy

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.protocol import fuzzkit
from tests.protocol.fuzzkit import HOSTILE_ROUND2, LOCATED, check, located_in, tree


@pytest.mark.parametrize("name, files, needle", HOSTILE_ROUND2, ids=[h[0] for h in HOSTILE_ROUND2])
def test_round_two_hostile_is_one_line_located_in_a_real_file(tmp_path, name, files, needle):
    target = tree(files, tmp_path)
    result = check(target)
    assert result.kind == "errors", (result.kind, result.detail)
    assert len(result.lines) == 1, result.lines
    line = result.lines[0]
    assert LOCATED.match(line) and needle in line, line
    assert located_in(line, tmp_path / "protocols"), line
    assert len(line) < 400, line


def test_validate_prints_the_line_in_process(tmp_path):
    """The CLI itself: one line on stderr, exit 1, no traceback (typer's runner, in process)."""
    from typer.testing import CliRunner

    from evo0_eval.cli.main import app

    target = tree({"p.yaml": fuzzkit.MINI + "sim: {when: !!timestamp abc}\n"}, tmp_path)
    res = CliRunner().invoke(app, ["validate", str(target)])
    assert res.exit_code == 1 and isinstance(res.exception, SystemExit | None), res.exception
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "invalid timestamp 'abc'" in lines[0], res.stderr


# The sim protocols include the real-world ones: mutating them exercises merged locations.
INCLUDING = [n for n in fuzzkit.SHIPPED if "include" in (fuzzkit.PROTOCOLS / n).read_text()]


@pytest.fixture(scope="module")
def shipped_tree(tmp_path_factory):
    base = tmp_path_factory.mktemp("fuzz2")
    tree({}, base)
    return base / "protocols"


@st.composite
def mutated_including(draw):
    name = draw(st.sampled_from(INCLUDING))
    data = fuzzkit.shipped_data(name)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from([p for p, _ in fuzzkit.paths_of(data)]))
        op = draw(st.sampled_from(["drop", "duplicate", "retype", "swap", "hostile"]))
        try:
            data = fuzzkit.mutate(
                data, path, op, copy.deepcopy(draw(st.sampled_from(fuzzkit.HOSTILE_SCALARS)))
            )
        except (KeyError, IndexError, TypeError):
            break
    return name, fuzzkit.dump(data)


@settings(
    max_examples=80,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(case=mutated_including())
def test_fuzzed_including_protocols_point_at_real_files(shipped_tree, case):
    name, text = case
    target = shipped_tree / name
    original = target.read_text()
    target.write_text(text)
    try:
        result = check(target)
        assert result.kind in ("ok", "errors"), (result.kind, result.detail)
        assert all(located_in(line, shipped_tree) for line in result.lines), result.lines
    finally:
        target.write_text(original)
