"""The documentation's examples run (issue 25): every shell block of the README, the quickstart
and the operator guide is executed, in process, against a scratch copy of a database like the
one `scripts/main_job.sh` leaves; every `evo0-eval` line of every page (those pages and the
rest of docs/) is parsed against the real CLI, so a renamed command or flag fails here, not
for the reader. A block that cannot run here (the main job and the suite themselves, a
server, PostgreSQL, a browser, minutes of CPU) carries a marker on the line before its fence,
`<!-- example: needs a server (why) -->`, and is only parsed.

The database: finished sim campaigns of the shipped twins (cut to a couple of trials per
cell); the tour's own operator `run` then leaves the newest campaign (5) blinded and
unfinished. The commands are read from the pages themselves."""

from __future__ import annotations

import json
import re
import shlex
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.conftest import PROTOCOLS, REPO, cli, import_or_need

README = REPO / "README.md"
DOCS = REPO / "docs"
RUN_PAGES = ("README.md", "docs/quickstart.md", "docs/operator.md")
MARKER = re.compile(r"^<!-- example: (.+?) -->$")
# Why a block may be parsed only: each needs what an in-process test on a scratch database
# cannot give it (or is what CI runs anyway: the main job's and the suite's own commands).
REASONS = ("not re-run", "needs a server", "needs PostgreSQL", "needs a browser", "slow")
ENTRY = ("evo0-eval", ".venv/bin/evo0-eval")

# Cut-down twins, included from the shipped ones the way protocols/sim/smoke.yaml is. Trial
# 17 of the first campaign is binary, as it is in the main job's (transparent, campaign 1).
MINI_REALWORLD = """\
include: realworld.yaml
name: evo0-realworld-sim
tasks:
  - {id: centering, trials: 2}
  - {id: peg_in_hole, trials: 2}
  - {id: middle_bottle, trials: 2}
  - {id: can_shelf, trials: 2}
  - {id: transparent, trials: 2}
"""
MINI_ROBUSTNESS = """\
include: robustness.yaml
name: evo0-robustness-sim
tasks:
  - {id: can_frontal, trials: 1}
"""


@dataclass(frozen=True)
class Block:
    """One fenced shell block of a page: where it starts, its marker, its command lines
    (continuations joined, comments dropped) and the raw lines with their comments."""

    page: str
    line: int
    marker: str | None
    commands: tuple[str, ...]
    raw: tuple[str, ...]

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}"


def shell_blocks(page: str) -> list[Block]:
    lines = (REPO / page).read_text(encoding="utf-8").splitlines()
    out, i = [], 0
    while i < len(lines):
        if lines[i].strip() not in ("```bash", "```sh", "```console"):
            i += 1
            continue
        start, body = i + 1, []
        i += 1
        while not lines[i].startswith("```"):
            body.append(lines[i])
            i += 1
        prev = next((ln.strip() for ln in reversed(lines[: start - 1]) if ln.strip()), "")
        m = MARKER.match(prev)
        out.append(Block(page, start, m.group(1) if m else None, *_commands(body)))
        i += 1
    return out


def _commands(body: list[str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    joined, raw, cur, cur_raw = [], [], "", ""
    for line in body:
        text = line.split("  #")[0].rstrip()
        if text.lstrip().startswith("#") or not text.strip():
            continue
        cur, cur_raw = cur + text.rstrip("\\").strip() + " ", cur_raw + line + " "
        if not text.endswith("\\"):
            joined.append(cur.strip())
            raw.append(cur_raw.strip())
            cur = cur_raw = ""
    return tuple(joined), tuple(raw)


def cli_args(command: str) -> list[str] | None:
    """The arguments of an `evo0-eval` command line, None for any other command."""
    words = shlex.split(command, comments=True)
    return words[1:] if words and words[0] in ENTRY else None


def _all_pages() -> list[str]:
    return ["README.md", *sorted(p.relative_to(REPO).as_posix() for p in DOCS.glob("*.md"))]


RUNNABLE = [b for page in RUN_PAGES for b in shell_blocks(page) if b.marker is None]
ALL_LINES = [
    (b.id, c)
    for page in _all_pages()
    for b in shell_blocks(page)
    for c in b.commands
    if cli_args(c) is not None
]


def test_the_run_pages_have_runnable_blocks_and_known_markers():
    assert {b.page for b in RUNNABLE} == set(RUN_PAGES)
    for page in RUN_PAGES:
        for block in shell_blocks(page):
            if block.marker is not None:
                assert block.marker.startswith(REASONS), (block.id, block.marker)
            else:  # a runnable block holds evo0-eval commands only: nothing is silently left out
                others = [c for c in block.commands if cli_args(c) is None]
                assert not others, (block.id, others)


EAGER = {"--help", "--version", "--install-completion", "--show-completion"}


@pytest.mark.parametrize(
    ("where", "command"), ALL_LINES, ids=[f"{w} {c[:40]}" for w, c in ALL_LINES]
)
def test_every_documented_command_line_parses(where, command):
    """Each line's command exists and has every `--flag` the line names; a concrete line (no
    synopsis brackets or alternatives) is also parsed whole, values included, as the real
    entry point would parse it, without running the command."""
    import typer

    from evo0_eval.cli.main import app

    args = cli_args(command)
    assert args is not None
    cmd = typer.main.get_command(app)  # typer's own (vendored) click: duck-typed here
    path = ["evo0-eval"]
    while getattr(cmd, "commands", None) and args and not args[0].startswith("-"):
        sub = cmd.commands.get(args[0])  # type: ignore[attr-defined]
        assert sub is not None, f"{where}: no command {' '.join([*path, args[0]])!r}"
        cmd, path, args = sub, [*path, args[0]], args[1:]
    known = {o for p in cmd.params for o in (*p.opts, *p.secondary_opts)} | EAGER
    unknown = set(re.findall(r"--[a-z][a-z0-9-]*", " ".join(args))) - known
    assert not unknown, f"{where}: `{' '.join(path)}` has no {sorted(unknown)}"
    if EAGER & set(args) or re.search(r"[\[\]|]|\.\.\.", " ".join(args)):
        return  # eager flags act while parsing; a synopsis has placeholders, not values
    assert not getattr(cmd, "commands", None), f"{where}: `{command}` names no command"
    try:
        cmd.make_context(" ".join(path), list(args))
    except typer.TyperException as exc:  # click's UsageError, BadParameter, NoSuchOption
        message = exc.format_message()  # type: ignore[attr-defined]
        pytest.fail(f"{where}: `{command}`: {message}", pytrace=False)


@pytest.fixture(scope="module")
def _lab(tmp_path_factory) -> Path:
    """A working folder with protocols/ (the shipped files, the sim twins cut down) and a
    trials.db holding four finished sim campaigns, as the main job leaves it."""
    import_or_need("mujoco", "the sim extra is not installed (pip install -e '.[sim]')")
    work = tmp_path_factory.mktemp("main-job") / "lab"
    shutil.copytree(PROTOCOLS, work / "protocols")
    sim = work / "protocols" / "sim"
    for name, text in (("realworld", MINI_REALWORLD), ("robustness", MINI_ROBUSTNESS)):
        shutil.copy(sim / f"{name}.yaml", sim / f"full-{name}.yaml")
        (sim / f"{name}.yaml").write_text(
            text.replace("include: ", "include: full-"), encoding="utf-8"
        )
    for name in ("realworld", "robustness", "realworld", "robustness"):
        res = cli(
            "run",
            f"protocols/sim/{name}.yaml",
            "--backend",
            "sim",
            "--workers",
            "1",
            "--new",
            cwd=work,
        )
        assert res.returncode == 0, res.stderr
    return work


def _main_job_like(tmp_path: Path, lab: Path) -> Path:
    """A copy of the lab for one test (each test changes its database)."""
    return Path(shutil.copytree(lab, tmp_path / "lab"))


def _three_trials(work: Path, protocol: str) -> str:
    """What an operator types for the first three trials of `protocol`'s schedule (its cells
    follow the seed; each trial's score kind is its task's): Enter when the rollout ended,
    a full success (so no tags are asked), empty notes; then quit."""
    from evo0_eval.protocol.loader import load_protocol

    plan = json.loads(cli("plan", protocol, "--format", "json", cwd=work).stdout)
    tasks = {t.id: t for t in load_protocol(work / protocol).protocol.tasks}
    answers = []
    for trial in plan[:3]:
        score = tasks[trial["task"]].score
        lines = {"binary": ["y"], "rings": [str(getattr(score, "max", 5))]}.get(
            score.kind, ["y"] * len(getattr(score, "stages", ()))
        )
        answers += ["", *lines, ""]
    return "\n".join([*answers, "quit"]) + "\n"


# The README's tour reports twice on four campaigns (tens of seconds of CPU): the slow lane.
BLOCK_PARAMS = [
    pytest.param(b, id=b.id, marks=[pytest.mark.slow] if b.page == "README.md" else [])
    for b in RUNNABLE
]


@pytest.mark.sim
@pytest.mark.parametrize("block", BLOCK_PARAMS)
def test_every_shell_block_runs_as_written(tmp_path, _lab, block):
    work = _main_job_like(tmp_path, _lab)
    for command, raw in zip(block.commands, block.raw, strict=True):
        args = cli_args(command)
        assert args is not None
        stdin = None
        if args[0] == "run" and "--backend" not in args:  # an operator session
            stdin = _three_trials(work, args[1]) if "score three trials" in raw else "quit\n"
        res = cli(*args, input=stdin, cwd=work)
        assert res.returncode == 0, (block.id, command, res.stdout, res.stderr)
        if stdin and stdin != "quit\n":
            assert res.stdout.count("Saved.") == 3, res.stdout
        if args[:3] == ["report", "--format", "md"]:
            # the blinded, unfinished operator campaign is named, the finished ones reported
            notes = [ln for ln in res.stderr.splitlines() if "left out" in ln]
            assert len(notes) == 1 and "campaign 5" in notes[0], res.stderr
            written = re.findall(r"wrote (\S+\.md)", res.stdout + res.stderr)
            assert written and (work / written[0]).is_file()


def test_the_readme_tour_is_the_front_doors_order():
    """Open the report → validate/plan a protocol → score three trials → report."""
    tour = next(b for b in shell_blocks("README.md") if "score three trials" in " ".join(b.raw))
    verbs = [cli_args(c)[0] for c in tour.commands]  # type: ignore[index]
    assert verbs[0] == "report" and verbs[-1] == "report"
    assert verbs.index("validate") < verbs.index("run") and "plan" in verbs


def test_the_readme_is_a_front_door(tmp_path):
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if "://" not in target:
            assert (REPO / target).exists(), target
    protocol = re.search(r"```yaml\n(.*?)```", text, re.DOTALL)
    assert protocol is not None
    (tmp_path / "p.yaml").write_text(protocol.group(1), encoding="utf-8")
    res = cli("validate", str(tmp_path / "p.yaml"))
    assert res.returncode == 0, res.stderr


def _block_after(page: str, title: str) -> Block:
    text = (REPO / page).read_text(encoding="utf-8")
    line = text[: text.index(f"## {title}")].count("\n") + 1
    return next(b for b in shell_blocks(page) if b.line > line)


@pytest.mark.sim
def test_the_report_lines_run_on_that_database(tmp_path, _lab):
    """docs/reports.md's block after the walkthrough's `run` + `quit`: every line works, the
    md file is where the page says, the sim twins meet the paper's tables."""
    work = _main_job_like(tmp_path, _lab)
    assert cli("run", "protocols/realworld.yaml", input="quit\n", cwd=work).returncode == 0
    commands = [cli_args(c) for c in _block_after("docs/reports.md", "Formats").commands]
    assert ["report", "--reference", "evo0-paper"] in commands
    for args in commands:
        assert args is not None
        res = cli(*args, cwd=work)
        assert res.returncode == 0, (args, res.stdout, res.stderr)
        if args[0] == "report" and "--campaign" not in args:
            assert "left out blinded, unfinished campaign 5" in res.stderr, args
        if args == ["report", "--reference", "evo0-paper"]:
            assert "has no table for protocol 'evo0-realworld-sim'" not in res.stdout
            assert "matched cell by cell" in res.stdout and "equivalent" in res.stdout
    page = (DOCS / "reports.md").read_text(encoding="utf-8")
    assert (work / "reports" / "report.md").is_file() and "reports/report.md" in page
    assert "reports/<name>.md" not in page


def test_the_policy_server_example_starts_a_new_campaign():
    """The smoke campaign is finished on the main job's database: resuming it would stop."""
    line = next(
        c
        for b in shell_blocks("docs/sim.md")
        for c in b.commands
        if c.startswith("evo0-eval run protocols/sim/smoke.yaml --backend sim --policy")
    )
    assert "--new" in shlex.split(line)


@pytest.mark.sim
def test_a_blinded_unfinished_campaign_named_explicitly_is_still_refused(tmp_path, _lab):
    work = _main_job_like(tmp_path, _lab)
    assert cli("run", "protocols/realworld.yaml", input="quit\n", cwd=work).returncode == 0
    res = cli("report", "--campaign", "5", cwd=work)
    assert res.returncode == 1 and "campaign 5 is blinded and unfinished" in res.stderr


@pytest.mark.sim
def test_amend_with_the_wrong_kind_of_score_names_the_trial_task_and_kind(tmp_path, _lab):
    work = _main_job_like(tmp_path, _lab)
    res = cli("amend", "17", "--score", "4", "--reason", "ring misread", cwd=work)
    assert res.returncode == 1
    assert re.search(
        r"trial 17 \(\w+\) is scored binary: use --score y or --score n", res.stderr
    ), res.stderr
