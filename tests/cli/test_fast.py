"""The typer-free start of `status` and `report` (evo0_eval.cli.fast, cli.entry): a plain
command line runs the same body with the same values as the typer app, prints the same
bytes, and a fresh interpreter never imports typer for it; everything else (help, a
misspelt or repeated option, a value typer would refuse, completion) goes to the app."""

from __future__ import annotations

import gc
import inspect
import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from evo0_eval.cli import entry, fast, report_view, status_view
from evo0_eval.cli.main import app
from evo0_eval.cli.plain import Format
from tests.conftest import PROTOCOLS, cli
from tests.report.conftest import paper_outcome, record_all

BODIES = {"status": status_view.show_status, "report": report_view.run_report}


@pytest.fixture(scope="module")
def paper(tmp_path_factory) -> str:
    db = f"sqlite:///{tmp_path_factory.mktemp('fast') / 'trials.db'}"
    record_all(db, PROTOCOLS / "realworld.yaml", paper_outcome)
    return db


def _bound(body, args=(), kwargs=None) -> dict:
    """The body's parameters as a call binds them, defaults filled in, enums as names."""
    bound = inspect.signature(body).bind(*args, **(kwargs or {}))
    bound.apply_defaults()
    return {k: v.value if isinstance(v, Format) else v for k, v in bound.arguments.items()}


def _typer_kwargs(argv: list[str], monkeypatch) -> dict | None:
    """What the typer app passes to the command's body for `argv` (None: it refused)."""
    seen: list[dict] = []
    body = BODIES[argv[0]]
    with monkeypatch.context() as mp:
        mp.setattr(
            body.__module__ + "." + body.__name__,
            lambda *a, **k: seen.append(_bound(body, a, k)),
        )
        res = CliRunner().invoke(app, argv)
    return seen[0] if res.exit_code == 0 and seen else None


# Every form `match` takes, and the values typer gives them.
ACCEPTED = [
    ["status"],
    ["status", "--db", "x.db", "--campaign", "2", "--format", "json", "--trials", "--next", "3"],
    ["status", "--db=sqlite:///a b.db", "--campaign=007", "--format=table"],
    ["status", "--db", "--trials"],  # click takes the next word as the value, whatever it is
    ["status", "--db", "-"],
    ["status", "--next", "1", "--db", ""],
    ["report"],
    ["report", "--campaign", "1", "--campaign", "3", "--format", "json", "--out", "-"],
    ["report", "--baseline", "pi0", "--seed", "12", "--reference", "evo0-paper"],
    ["report", "--margin", "0.05", "--sim-twin", "2", "--format", "md", "--out", "r"],
    ["report", "--margin=.5", "--seed=0"],
    ["report", "--margin", "1.", "--campaign=4"],
]


@pytest.mark.parametrize("argv", ACCEPTED, ids=lambda a: " ".join(a) or "-")
def test_a_plain_line_gets_what_typer_would_pass(argv, monkeypatch):
    call = fast.match(argv, {})
    assert call is not None
    ours = _bound(BODIES[argv[0]], kwargs=call.kwargs)
    assert ours == _typer_kwargs(argv, monkeypatch)


# Lines left to the typer app: its help, its errors, its conversions.
REFUSED = [
    [],
    ["--help"],
    ["--version"],
    ["campaigns"],
    ["status", "--help"],
    ["status", "--db", "x", "--help"],
    ["status", "--bogus"],
    ["status", "--dbx", "a"],
    ["status", "-h"],
    ["status", "extra"],
    ["status", "--"],
    ["status", "--db"],
    ["status", "--db", "a", "--db", "b"],
    ["status", "--trials=1"],
    ["status", "--trials", "--trials"],
    ["status", "--format", "JSON"],
    ["status", "--format", "csv"],
    ["status", "--campaign", "x"],
    ["status", "--campaign", "-1"],
    ["status", "--campaign", " 5"],
    ["status", "--campaign", "+5"],
    ["status", "--campaign", "1_0"],
    ["status", "--campaign", "\u0663"],  # a digit int() reads
    ["status", "--campaign", "5.0"],
    ["status", "--next", "0"],
    ["report", "--seed", "-1"],
    ["report", "--margin", "nan"],
    ["report", "--margin", "1e-3"],
    ["report", "--margin", "inf"],
    ["report", "--margin", "-0.1"],
    ["report", "--sim-twin"],
    ["report", "--campaign"],
]


@pytest.mark.parametrize("argv", REFUSED, ids=lambda a: " ".join(a) or "-")
def test_anything_else_goes_to_the_typer_app(argv):
    assert fast.match(argv, {}) is None


def test_shell_completion_goes_to_the_typer_app():
    assert fast.match(["status"], {"_EVO0_EVAL_COMPLETE": "bash_complete"}) is None
    assert fast.match(["status"], {"EVO0_EVAL_DB": "x.db"}) is not None


def test_the_table_matches_the_typer_commands():
    """Each option in the table is one of the command's, with its flag and kind; the
    command has none the table lacks (a new option must be added here, or the fast path
    would refuse every line that uses it, silently slower)."""
    from typer.main import get_command

    root = get_command(app)
    kinds = {str: "str", int: "int", float: "float", bool: "flag", Format: "choice"}
    for name, command in fast.COMMANDS.items():
        params = {p.name: p for p in root.commands[name].params}
        assert {o.param for o in command.options} == set(params), name
        for o in command.options:
            p = params[o.param]
            annotation = p.type_descriptor.annotation
            base = annotation.__args__[0] if o.multiple else annotation
            assert p.opts == [o.flag] and not p.secondary_opts, o
            assert kinds[base] == o.kind and p.multiple == o.multiple, o
            assert p.min == o.minimum and p.max is None and p.envvar is None, o
            if o.kind == "choice":
                assert o.choices == tuple(f.value for f in Format)


def _both(argv: list[str], monkeypatch) -> tuple[subprocess.CompletedProcess, ...]:
    """The line run by the entry (the fast path where it matches), then by the typer app
    alone (the entry told nothing matches): same harness, same streams."""
    ours = cli(*argv)
    with monkeypatch.context() as mp:
        mp.setattr(fast, "match", lambda argv, environ: None)
        theirs = cli(*argv)
    return ours, theirs


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["--format", "json"],
        ["--trials"],
        ["--next", "2", "--campaign", "1"],
        ["--campaign", "9"],  # an unknown campaign: the same one line
    ],
)
def test_status_prints_the_same_either_way(paper, args, monkeypatch):
    assert fast.match(["status", "--db", paper, *args], {}) is not None
    ours, theirs = _both(["status", "--db", paper, *args], monkeypatch)
    assert (ours.returncode, ours.stdout, ours.stderr) == (
        theirs.returncode,
        theirs.stdout,
        theirs.stderr,
    )
    assert ours.stdout or ours.stderr.startswith("evo0-eval: error: ")


def test_report_prints_the_same_either_way(paper, tmp_path, monkeypatch):
    argv = ["report", "--db", paper, "--campaign", "1", "--format", "json", "--out", "-"]
    ours, theirs = _both(argv, monkeypatch)
    assert ours.returncode == theirs.returncode == 0
    assert ours.stdout == theirs.stdout and json.loads(ours.stdout)["comparisons"]
    folder = tmp_path / "r"
    res = cli("report", "--db", paper, "--format", "md", "--out", str(folder))
    assert res.returncode == 0 and res.stdout == f"wrote {folder / 'report.md'}\n"


def test_help_and_errors_stay_typers(paper, monkeypatch):
    for argv in (["status", "--help"], ["status", "--next", "0", "--db", paper]):
        assert fast.match(argv, {}) is None
        ours, theirs = _both(argv, monkeypatch)
        assert (ours.returncode, ours.stdout, ours.stderr) == (
            theirs.returncode,
            theirs.stdout,
            theirs.stderr,
        )


def _probe() -> None:
    PROBED.append((gc.isenabled(), "typer.main" in sys.modules))


PROBED: list[tuple[bool, bool]] = []


def test_the_collector_is_paused_for_a_plain_line_and_back_after(monkeypatch):
    monkeypatch.setitem(fast.COMMANDS, "probe", fast.Command(f"{__name__}:_probe", ()))
    monkeypatch.setattr(sys, "argv", ["evo0-eval", "probe"])
    PROBED.clear()
    assert gc.isenabled()
    entry.main()
    assert PROBED[0][0] is False and gc.isenabled()


def test_a_fresh_interpreter_runs_status_and_report_without_typer(paper):
    """The process is what is tested: what a plain line imports."""
    code = (
        "import sys\n"
        "from evo0_eval.cli.entry import main\n"
        "out = []\n"
        f"for argv in (['status', '--db', {paper!r}, '--format', 'json'],\n"
        f"             ['report', '--db', {paper!r}, '--format', 'json', '--out', '-']):\n"
        "    sys.argv = ['evo0-eval', *argv]\n"
        "    main()\n"
        "    out.append(sorted(m for m in ('typer', 'click', 'rich') if m in sys.modules))\n"
        "print(out, file=sys.stderr)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stderr.strip().splitlines()[-1] == "[[], []]", res.stderr
