"""Ctrl-C of a real `evo0-eval run --backend sim --workers 2` process: exit 130, nothing
partial stored, and the campaign, run again, ends exactly as an unbroken one."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from evo0_eval.store.schema.db import open_store
from tests.backends.sim.conftest import SCENES, write_protocol
from tests.backends.sim.records import trial_records
from tests.conftest import cli

pytestmark = [pytest.mark.sim, pytest.mark.slow]


def sim_run(path, db, *extra) -> list[str]:
    return [
        sys.executable,
        "-m",
        "evo0_eval",
        "run",
        str(path),
        "--backend",
        "sim",
        "--db",
        str(db),
        *extra,
    ]


def interrupt_after_first_trial(cmd) -> tuple[int, str]:
    """Start the CLI, wait for its first stored trial's line, press Ctrl-C once."""
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    seen = []
    try:
        for line in proc.stdout:
            seen.append(line)
            if line.startswith("[1/"):
                proc.send_signal(signal.SIGINT)
                break
        seen.extend(proc.stdout)  # the rest, until it exits
        return proc.wait(timeout=300), "".join(seen)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()


def test_ctrl_c_with_workers_exits_130_and_a_rerun_equals_an_unbroken_campaign(tmp_path):
    path = write_protocol(tmp_path, SCENES, trials=6)  # 72 trials: far from done at trial 1
    code, out = interrupt_after_first_trial(sim_run(path, tmp_path / "cut.db", "--workers", "2"))
    assert code == 130, out
    assert "Stopping after the current trial" in out and "interrupted; run again" in out
    cut = open_store(str(tmp_path / "cut.db"))
    partial = trial_records(cut, 1)
    done = [r for r in partial if r["status"] == "done"]
    assert 1 <= len(done) < len(partial)
    assert all(r["outcome"] is None for r in partial if r["status"] == "pending")

    resumed = cli(*sim_run(path, tmp_path / "cut.db", "--workers", "2")[3:], timeout=600)
    assert resumed.returncode == 0 and "Resuming campaign 1" in resumed.stdout, resumed.stderr
    whole = cli(*sim_run(path, tmp_path / "whole.db")[3:], timeout=600)
    assert whole.returncode == 0, whole.stderr
    assert trial_records(cut, 1) == trial_records(open_store(str(tmp_path / "whole.db")), 1)
