"""The README's five-minute walkthrough runs as written (issue 21, item 7) on a database like
the one `scripts/main_job.sh` leaves: finished sim campaigns of the shipped twins (here cut
to a couple of trials per cell), then the walkthrough's own operator `run`, quit at once,
which leaves the newest campaign blinded and unfinished. The commands are read from the
README itself, so a README edit that breaks them fails here."""

from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

import pytest

from tests.conftest import PROTOCOLS, cli, import_or_need

pytestmark = [pytest.mark.sim]

README = Path(__file__).resolve().parents[2] / "README.md"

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


def section_commands(title: str) -> list[list[str]]:
    """The `evo0-eval` command lines of the first bash block after README heading `title`."""
    text = README.read_text(encoding="utf-8")
    start = text.index(f"## {title}")
    block = re.search(r"```bash\n(.*?)```", text[start:], re.DOTALL)
    assert block is not None, title
    lines = [ln.split("  #")[0].strip() for ln in block.group(1).splitlines()]
    return [shlex.split(ln)[1:] for ln in lines if ln.startswith("evo0-eval ")]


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


def test_the_walkthrough_runs_as_written(tmp_path, _lab):
    work = _main_job_like(tmp_path, _lab)
    commands = section_commands("A five-minute walkthrough")
    assert ["report", "--format", "md"] in commands and any(c[0] == "amend" for c in commands)
    for args in commands:
        # the operator session, quit at its first prompt, as a reader might
        res = cli(*args, input="quit\n" if args[0] == "run" else None, cwd=work)
        assert res.returncode == 0, (args, res.stdout, res.stderr)
        if args[:3] == ["report", "--format", "md"]:
            # the blinded, unfinished operator campaign is named, the finished ones reported
            notes = [ln for ln in res.stderr.splitlines() if "left out" in ln]
            assert len(notes) == 1 and "campaign 5" in notes[0], res.stderr
            written = re.findall(r"wrote (\S+\.md)", res.stdout + res.stderr)
            assert written and (work / written[0]).is_file()


def test_the_readme_report_lines_run_on_that_database(tmp_path, _lab):
    """The README's `## Reports` block after the walkthrough's `run` + `quit`: every line
    works, the md file is where the README says, the sim twins meet the paper's tables."""
    work = _main_job_like(tmp_path, _lab)
    assert cli("run", "protocols/realworld.yaml", input="quit\n", cwd=work).returncode == 0
    commands = section_commands("Reports")
    assert ["report", "--reference", "evo0-paper"] in commands
    for args in commands:
        res = cli(*args, cwd=work)
        assert res.returncode == 0, (args, res.stdout, res.stderr)
        if args[0] == "report" and "--campaign" not in args:
            assert "left out blinded, unfinished campaign 5" in res.stderr, args
        if args == ["report", "--reference", "evo0-paper"]:
            assert "has no table for protocol 'evo0-realworld-sim'" not in res.stdout
            assert "matched cell by cell" in res.stdout and "equivalent" in res.stdout
    readme = README.read_text(encoding="utf-8")
    assert (work / "reports" / "report.md").is_file() and "reports/report.md" in readme
    assert "reports/<name>.md" not in readme


def test_the_policy_server_example_starts_a_new_campaign():
    """The smoke campaign is finished on the main job's database: resuming it would stop."""
    text = README.read_text(encoding="utf-8")
    line = next(
        ln
        for ln in text.splitlines()
        if ln.startswith("evo0-eval run protocols/sim/smoke.yaml --backend sim --policy")
    )
    assert "--new" in shlex.split(line.split("  #")[0])


def test_a_blinded_unfinished_campaign_named_explicitly_is_still_refused(tmp_path, _lab):
    work = _main_job_like(tmp_path, _lab)
    assert cli("run", "protocols/realworld.yaml", input="quit\n", cwd=work).returncode == 0
    res = cli("report", "--campaign", "5", cwd=work)
    assert res.returncode == 1 and "campaign 5 is blinded and unfinished" in res.stderr


def test_amend_with_the_wrong_kind_of_score_names_the_trial_task_and_kind(tmp_path, _lab):
    work = _main_job_like(tmp_path, _lab)
    res = cli("amend", "17", "--score", "4", "--reason", "ring misread", cwd=work)
    assert res.returncode == 1
    assert re.search(
        r"trial 17 \(\w+\) is scored binary: use --score y or --score n", res.stderr
    ), res.stderr
