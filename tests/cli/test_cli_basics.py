import json

import pytest
import typer

from evo0_eval.cli.main import app
from tests.conftest import PROTOCOLS, cli, cli_process, write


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


@pytest.mark.slow
def test_validate_ok_and_errors(tmp_path):
    ok = cli_process("validate", str(PROTOCOLS / "realworld.yaml"))  # the real entry point
    assert ok.returncode == 0 and "5 cells, 150 trials" in ok.stdout
    bad = write(tmp_path / "bad.yaml", "name: x\nversion: 1\npolicy: {}\n")
    r = cli_process("validate", str(bad))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert f"{bad}:3:1: unknown key 'policy' (did you mean 'policies'?)" in r.stderr


def test_schema_is_json_schema():
    r = cli("schema")
    doc = json.loads(r.stdout)
    assert doc["title"] == "evo0-eval protocol" and "tasks" in doc["properties"]
    assert doc["additionalProperties"] is False


@pytest.mark.slow
def test_plan_json_contract(tmp_path):
    r = cli("plan", str(PROTOCOLS / "robustness.yaml"), "--format", "json")
    items = json.loads(r.stdout)
    assert len(items) == 11 * 10 * 2
    assert set(items[0]) == {"task", "condition", "level", "initial", "code"}
    revealed = json.loads(
        cli(
            "plan",
            str(PROTOCOLS / "robustness.yaml"),
            "--format",
            "json",
            "--reveal",
            "--seed",
            "3",
        ).stdout
    )
    assert {i["policy"] for i in revealed} == {"pi0", "evo0"}
    no_cond = json.loads(cli("plan", str(PROTOCOLS / "realworld.yaml"), "--format", "json").stdout)
    assert no_cond[0]["condition"] is None and no_cond[0]["level"] is None


@pytest.mark.slow
def test_user_errors_are_one_line(tmp_path):
    r = cli("status", "--db", str(tmp_path / "missing" / "x.db"))
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "does not exist" in r.stderr
    r = cli("run", str(tmp_path / "nope.yaml"))
    assert r.returncode == 1 and "file not found" in r.stderr and "Traceback" not in r.stderr


def test_help_does_not_import_heavy_modules():
    code = (
        "import sys; from evo0_eval.cli.main import app; "
        "heavy = [m for m in ('scipy', 'mujoco', 'torch', 'matplotlib', 'statsmodels', 'numpy', 'sqlalchemy') if m in sys.modules]; "
        "print(heavy)"
    )
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout
    assert out.strip() == "[]"


HOSTILE_TEXT = ["[/]", "[link=http://x]y[/link]", "[red on red]hidden[/red on red]"]
OSC = "\x1b]8;;http://x\x07"


def _hostile_protocol(tmp_path):
    version = " ".join(HOSTILE_TEXT) + " \\e]8;;http://x\\a"
    labels = ", ".join(f'"{t}"' for t in [*HOSTILE_TEXT, "\\e]8;;http://x\\a"])
    return write(
        tmp_path / "hostile.yaml",
        f"""\
        name: hostile
        version: "{version}"
        policies: {{baseline: a, compare: [b]}}
        tasks:
          - id: t
            title: "[/] [link=http://x]y[/link] \\e]8;;http://x\\a"
            instruction: "[red on red]hidden[/]"
            trials: 4
            initial_conditions: [{labels}]
        """,
    )


def _flat(text: str) -> str:
    return "".join(text.split())  # Rich may wrap long cells and titles


@pytest.mark.slow
@pytest.mark.parametrize("force_color", ["", "1"])
def test_protocol_text_is_never_markup_nor_escape_codes(tmp_path, force_color):
    """SQLite only: the version is 75 characters, past its VARCHAR(64), which PostgreSQL
    enforces (tests/store/test_postgres.py checks that refusal is one line)."""
    proto = _hostile_protocol(tmp_path)
    env = {"FORCE_COLOR": force_color} if force_color else {"NO_COLOR": "1"}
    db = str(tmp_path / "t.db")
    assert cli("run", str(proto), "--db", db, input="quit\n", env=env).returncode == 0
    outputs = {
        "plan": cli("plan", str(proto), env=env),
        "status": cli("status", "--db", db, env=env),
        "campaigns": cli("campaigns", "--db", db, env=env),
    }
    for name, r in outputs.items():
        assert r.returncode == 0 and "Traceback" not in r.stderr, (name, r.stderr)
        assert "\x1b]" not in r.stdout and "\x07" not in r.stdout, (
            name
        )  # no OSC reaches the terminal
        shown = _flat(r.stdout)
        for text in HOSTILE_TEXT:
            assert _flat(text) in shown, (name, text, r.stdout)
        assert "\\x1b]8;;http://x\\x07" in shown, (name, r.stdout)
    # JSON keeps the raw text (JSON escapes it)
    raw = json.loads(cli("plan", str(proto), "--format", "json").stdout)
    assert {i["initial"] for i in raw} == {*HOSTILE_TEXT, OSC}
    st = json.loads(cli("status", "--db", db, "--format", "json").stdout)
    assert st["version"] == " ".join(HOSTILE_TEXT) + " " + OSC


def test_visible_and_excerpt():
    from evo0_eval.textsafe import excerpt, visible

    assert visible("a\x1b[31mb\x07\x9b\u202ec\td\n") == "a\\x1b[31mb\\x07\\x9b\\u202ec\td\n"
    assert excerpt("x" * 1000) == repr("x" * 40) + "... (1000 characters)"
    assert excerpt("a\nb") == "'a\\nb'" and excerpt(5) == "5"
