"""Campaigns with known counts for report tests, recorded through the lead's repo functions
(create_campaign + record_outcome), so reports are tested on what the operator CLI writes."""

from __future__ import annotations

import os
import re
import subprocess
from collections.abc import Callable
from contextlib import chdir
from pathlib import Path

import pytest

from evo0_eval.protocol.loader import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads import blinding_rows
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import invalidation, lifecycle, lookups, outcome_versions
from tests.conftest import PROTOCOLS, write

# The paper's Table I counts (successes per 15/15/10/20 trials) and ring scores whose means
# are 2.93 and 3.40 (the published 2.97/3.43 are not sums of integer scores).
PAPER = {
    "peg_in_hole": {"pi0": 3, "evo0": 10},
    "middle_bottle": {"pi0": 2, "evo0": 4},
    "can_shelf": {"pi0": 2, "evo0": 6},
    "transparent": {"pi0": 6, "evo0": 13},
}
RINGS = {
    "pi0": [5, 5, 4, 4, 3, 3, 3, 3, 3, 2, 2, 2, 2, 2, 1],
    "evo0": [5, 5, 5, 4, 4, 4, 4, 3, 3, 3, 3, 2, 2, 2, 2],
}

HOSTILE = r"""
name: hostile
version: "1"
description: "<script>alert('x')</script> & $100 50% #1 _u_ {b} ~t ^c \\ | *s* [l](http://evil.example) =cmd"
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp]
tasks:
  - id: t1
    title: "<b>bold</b> & 100% $x$ | [bold red]markup[/]"
    instruction: "=HYPERLINK(\"http://evil.example\")"
    trials: 6
"""
HOSTILE_BINDING = "scripted:<img src=x onerror=alert(1)>&$#_%{}|"


def invoke(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The CLI in this process (scipy imported once, not per call); errors are reported as
    `main()` reports them. Tests of the real process boundary use `tests.conftest.cli`."""
    from typer.testing import CliRunner

    from evo0_eval.cli.main import app
    from evo0_eval.errors import UserError

    with chdir(cwd or os.getcwd()):
        res = CliRunner().invoke(app, list(args))
    stderr = res.stderr
    code = res.exit_code
    if isinstance(res.exception, UserError):
        stderr, code = stderr + f"evo0-eval: error: {res.exception}\n", 1
    elif res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return subprocess.CompletedProcess(list(args), code, res.stdout, stderr)


def paper_outcome(trial) -> Outcome:
    """Successes at the first k initial conditions: paired cells are concordant."""
    if trial.task == "centering":
        return Outcome(score=RINGS[trial.policy][trial.initial_index])
    return Outcome(success=trial.initial_index < PAPER[trial.task][trial.policy])


def record_all(
    db: str,
    protocol: Path,
    outcome: Callable,
    *,
    operator: str = "alice",
    binding: Callable | None = None,
    artifact: Callable | None = None,
) -> int:
    """Create a campaign and score every trial; `outcome(trial)` may return None to leave
    a trial pending or "invalid" to invalidate it (its replacement is scored next round)."""
    store = open_store(db)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(protocol))
        for _round in range(3):
            for t in lookups.pending_trials(s, camp.id):
                o = outcome(t)
                if o is None:
                    continue
                if o == "invalid":
                    invalidation.invalidate(s, t, "hardware fault", operator)
                    continue
                outcome_versions.record_outcome(
                    s,
                    t,
                    o,
                    operator,
                    binding=binding(t) if binding else None,
                    artifact=artifact(t) if artifact else None,
                )
        # Reports of a blinded, unfinished campaign are refused (evo0_eval.blinding): the
        # coordinator unblinds these test campaigns, so every report shows their policies.
        blinding_rows.record_unblind(s, camp, "coordinator", "report tests")
        cid = camp.id
    store.close()
    return cid


@pytest.fixture
def paper_db(db_url: str) -> str:
    db = db_url
    record_all(db, PROTOCOLS / "realworld.yaml", paper_outcome)
    return db


@pytest.fixture
def hostile_protocol(tmp_path: Path) -> Path:
    return write(tmp_path / "hostile.yaml", HOSTILE)


IMPORT_VOLATILE = {
    "campaign",
    "campaign_id",
    "campaigns",
    "id",
    "ids",
    "code",
    "codes",
    "created_at",
    "finished_at",
    "generated_at",
    "at",
    "started_at",
    "ended_at",
    "recorded_at",
    "source",
    "backend",
    "trial",
    "db",
}


def scrub_import(value, volatile: frozenset[str] | set[str] = IMPORT_VOLATILE):
    """The report without what an import may change: ids, codes and times."""
    if isinstance(value, dict):
        return {k: scrub_import(v, volatile) for k, v in value.items() if k not in volatile}
    if isinstance(value, list):
        return [scrub_import(v, volatile) for v in value]
    if isinstance(value, str):  # "trial 45 (staged, pi0) invalid": trial ids are ids
        return re.sub(r"\btrials? \d+", "trial #", value)
    return value
