import json
import subprocess
import sys

import pytest

from evo0_eval.stats import compare_binary
from tests.conftest import cli


@pytest.fixture
def env(tmp_path):
    return {"XDG_CACHE_HOME": str(tmp_path)}


def _json(env, *args):
    r = cli("stats", *args, "--format", "json", env=env)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_ci_json(env):
    doc = _json(env, "ci", "10/15")
    assert {"k", "n", "rate", "ci_low", "ci_high", "method"} <= set(doc)
    assert (doc["k"], doc["n"]) == (10, 15) and doc["ci_low"] < 10 / 15 < doc["ci_high"]
    wider = _json(env, "ci", "10/15", "--alpha", "0.01")
    assert wider["ci_low"] < doc["ci_low"]


def test_compare_json_is_the_reports_comparison(env):
    doc = _json(env, "compare", "10/15", "3/15")
    ref = compare_binary(10, 15, 3, 15)
    assert doc["p_value"] == pytest.approx(ref.p_value) and doc["test"] == ref.test
    assert (doc["diff"], doc["diff_ci_low"], doc["diff_ci_high"]) == pytest.approx(
        (ref.diff, ref.diff_ci_low, ref.diff_ci_high)
    )
    assert doc["p_value"] == pytest.approx(0.0127, abs=1e-4)  # README: the paper's peg-in-hole


def test_paired_json(env):
    doc = _json(env, "paired", "--b", "8", "--c", "1", "--n", "15")
    assert {"diff", "diff_ci_low", "diff_ci_high", "p_value", "test"} <= set(doc)
    assert doc["p_value"] == pytest.approx(0.0390625)  # 2 * P(Bin(9, .5) <= 1)
    assert doc["diff"] == pytest.approx(7 / 15)
    assert doc["diff_ci_low"] < doc["diff"] < doc["diff_ci_high"]


@pytest.mark.slow
def test_power_json(env):
    doc = _json(env, "power", "--p1", "0.3", "--p2", "0.8")
    assert doc["n"] == 15 and doc["power_achieved"] >= 0.8 and "exact" in doc["method"]
    paired = _json(env, "power", "--p1", "0.6", "--p2", "0.3", "--paired", "--discordant", "0.4")
    assert paired["n"] > 5 and paired["paired"] is True and "McNemar" in paired["method"]


@pytest.mark.slow
def test_mde_json_and_table(env):
    doc = _json(env, "mde", "--p1", "0.3", "--n", "15")
    assert doc["p2_up"] == pytest.approx(0.8, abs=0.01) and doc["p2_down"] is None
    assert doc["n"] == 15 and "method" in doc
    table = cli("stats", "mde", "--p1", "0.3", "--n", "15", env=env)
    assert table.returncode == 0 and "a rise to 79.7%" in table.stdout


@pytest.mark.parametrize(
    "args,where",
    [
        (("ci", "11/10"), "K/N"),
        (("ci", "3/0"), "K/N"),
        (("ci", "abc"), "K/N"),
        (("compare", "10/15", "4/x"), "K2/N2"),
        (("power", "--p1", "1.2", "--p2", "0.5"), "--p1"),
        (("power", "--p1", "0.3", "--p2", "0.3"), "--p2"),
        (("power", "--p1", "0.3", "--p2", "0.5", "--paired"), "--discordant"),
        (("mde", "--p1", "0.3", "--n", "0"), "--n"),
        (("mde", "--p1", "0.3", "--n", "abc"), "--n"),
        (("paired", "--b", "9", "--c", "9", "--n", "15"), "--n"),
        (("ci", "3/10", "--alpha", "1.5"), "--alpha"),
    ],
)
def test_bad_input_is_one_line(args, where, env):
    r = cli("stats", *args, env=env)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"evo0-eval: error: {where}: "), r.stderr


def test_help_does_not_import_scipy():
    r = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "evo0_eval", "--help"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0 and "scipy" not in r.stderr
