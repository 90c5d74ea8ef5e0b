"""Hostile protocols: every one is ONE located line, in bounded time and memory, never a traceback.

The corpus (tests/protocol/fuzzkit.py) is the red team's classes of issue 14: alias bombs,
tags, deep nesting, huge numbers, devices and files outside the tree as includes, format specs
in templates, wrong container types, lax types. A hypothesis fuzzer mutates the shipped
protocols structurally on top of it; benches/bench_fuzz_protocols.py runs the same at scale.
"""

from __future__ import annotations

import copy
import os
import resource
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.protocol import fuzzkit
from tests.protocol.fuzzkit import HOSTILE, LOCATED, MINI, check, check_files, tree


@pytest.mark.parametrize("name, files, needle", HOSTILE, ids=[h[0] for h in HOSTILE])
def test_hostile_is_one_located_line(name, files, needle):
    result = check_files(files)
    assert result.kind == "errors", (result.kind, result.detail)
    assert len(result.lines) == 1, result.lines
    line = result.lines[0]
    assert LOCATED.match(line) and needle in line, line
    assert len(line) < 400, line  # no user value is echoed whole


def test_shipped_protocols_still_load():
    for name in fuzzkit.SHIPPED:
        result = check_files({name: (fuzzkit.PROTOCOLS / name).read_text()})
        assert result.kind == "ok", (name, result.lines, result.detail)


@pytest.fixture(scope="module")
def shipped_tree(tmp_path_factory):
    base = tmp_path_factory.mktemp("fuzz")
    tree({}, base)
    return base / "protocols"


OPS = st.sampled_from(["drop", "duplicate", "retype", "swap", "hostile"])
SCALARS = st.sampled_from(fuzzkit.HOSTILE_SCALARS)


@st.composite
def mutated(draw):
    """(shipped file name, YAML text) with one to three structural mutations applied."""
    name = draw(st.sampled_from(fuzzkit.SHIPPED))
    data = fuzzkit.shipped_data(name)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in fuzzkit.paths_of(data)]
        path = draw(st.sampled_from(paths))
        try:
            data = fuzzkit.mutate(data, path, draw(OPS), copy.deepcopy(draw(SCALARS)))
        except (KeyError, IndexError, TypeError):
            break  # an earlier mutation removed the path's parent
    return name, fuzzkit.dump(data)


@pytest.mark.slow
@settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(case=mutated())
def test_fuzzed_shipped_protocols_fail_cleanly(shipped_tree, case):
    name, text = case
    target = shipped_tree / name
    original = target.read_text()
    target.write_text(text)
    try:
        result = check(target)
    finally:
        target.write_text(original)
    assert result.kind in ("ok", "errors"), (result.kind, result.detail, text[:2000])
    assert result.well_formed, result.lines
    assert len(result.lines) == len(set(result.lines))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(junk=st.text(max_size=300), where=st.integers(0, len(MINI)))
def test_random_text_spliced_into_a_protocol_fails_cleanly(junk, where):
    result = check_files({"p.yaml": MINI[:where] + junk + MINI[where:]})
    assert result.kind in ("ok", "errors"), (result.kind, result.detail)
    assert result.well_formed, result.lines


def _limited():
    """Child-side bounds: 1 GiB of address space, 60 s of CPU. A bomb that escaped the caps
    would die with MemoryError (a traceback) or a signal, and the test would see it."""
    resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
    resource.setrlimit(resource.RLIMIT_CPU, (60, 60))


def cli_bounded(*args, cwd=None):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run(
        [sys.executable, "-m", "evo0_eval", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=120,
        preexec_fn=_limited,
    )


BOMBS = [
    "alias_bomb",
    "alias_long_text",
    "deep_flow",
    "format_width",
    "executor_width",
    "huge_int",
    "include_urandom",
]


@pytest.mark.slow
@pytest.mark.parametrize("name", BOMBS)
def test_cli_bombs_are_bounded(tmp_path, name):
    files = next(f for n, f, _ in HOSTILE if n == name)
    target = tree(files, tmp_path)
    r = cli_bounded("validate", str(target))
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and LOCATED.match(lines[0]), lines


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom", "fifo", "dir"])
def test_includes_read_only_regular_files_even_when_allowed_outside(tmp_path, device):
    target = tmp_path / device
    if device == "fifo":
        os.mkfifo(target)  # nobody writes: reading it would block forever
    elif device == "dir":
        target.mkdir()
    else:
        target = device
    proto = tmp_path / "p.yaml"
    proto.write_text(f"include: {target}\n" + MINI)
    r = cli_bounded("validate", str(proto), "--allow-include-outside")
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert r.stderr.strip() == f"{target}:1:1: not a regular file"
