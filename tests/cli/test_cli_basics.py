import json

import pytest
import typer

from evo0_eval.cli.main import app
from tests.conftest import PROTOCOLS, cli, write


def all_commands():
    group = typer.main.get_command(app)
    out = []
    for name, cmd in group.commands.items():
        sub = getattr(cmd, "commands", None)
        out += [(name, s) for s in sub] if sub else [(name,)]
    return out


@pytest.mark.parametrize("cmd", all_commands(), ids=lambda c: " ".join(c))
def test_every_command_has_help(cmd):
    from typer.testing import CliRunner

    result = CliRunner().invoke(app, [*cmd, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output and len(result.output.splitlines()) > 3


def test_every_command_is_in_the_readme():
    readme = (PROTOCOLS.parent / "README.md").read_text()
    missing = [" ".join(c) for c in all_commands() if f"evo0-eval {' '.join(c)}" not in readme]
    assert not missing, f"commands not documented in README: {missing}"


def test_validate_ok_and_errors(tmp_path):
    ok = cli("validate", str(PROTOCOLS / "realworld.yaml"))
    assert ok.returncode == 0 and "5 cells, 150 trials" in ok.stdout
    bad = write(tmp_path / "bad.yaml", "name: x\nversion: 1\npolicy: {}\n")
    r = cli("validate", str(bad))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert f"{bad}:3:1: unknown key 'policy' (did you mean 'policies'?)" in r.stderr


def test_schema_is_json_schema():
    r = cli("schema")
    doc = json.loads(r.stdout)
    assert doc["title"] == "evo0-eval protocol" and "tasks" in doc["properties"]
    assert doc["additionalProperties"] is False


def test_plan_json_contract(tmp_path):
    r = cli("plan", str(PROTOCOLS / "robustness.yaml"), "--format", "json")
    items = json.loads(r.stdout)
    assert len(items) == 11 * 10 * 2
    assert set(items[0]) == {"task", "condition", "level", "initial", "code"}
    revealed = json.loads(cli("plan", str(PROTOCOLS / "robustness.yaml"), "--format", "json",
                              "--reveal", "--seed", "3").stdout)
    assert {i["policy"] for i in revealed} == {"pi0", "evo0"}
    no_cond = json.loads(cli("plan", str(PROTOCOLS / "realworld.yaml"), "--format", "json").stdout)
    assert no_cond[0]["condition"] is None and no_cond[0]["level"] is None


def test_user_errors_are_one_line(tmp_path):
    r = cli("status", "--db", str(tmp_path / "missing" / "x.db"))
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "does not exist" in r.stderr
    r = cli("run", str(tmp_path / "nope.yaml"))
    assert r.returncode == 1 and "file not found" in r.stderr and "Traceback" not in r.stderr


def test_help_does_not_import_heavy_modules():
    code = ("import sys; from evo0_eval.cli.main import app; "
            "heavy = [m for m in ('scipy', 'mujoco', 'torch', 'matplotlib', 'statsmodels', 'numpy', 'sqlalchemy') if m in sys.modules]; "
            "print(heavy)")
    import subprocess, sys
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout
    assert out.strip() == "[]"
