"""A sweep through the real CLI: variants bound with the parameter, all-pairs report JSON."""

from __future__ import annotations

import json
import sqlite3

import pytest

from tests.conftest import cli
from tests.backends.sim.conftest import TASKS_YAML

pytestmark = [pytest.mark.sim]

SWEEP = """\
sweeps: [{policy: evo0, parameter: replan_steps, values: [1, 20]}]
analysis: {comparisons: all-pairs}
"""


def test_sweep_campaign_binds_variants_and_reports_a_ranking(tmp_path):
    text = TASKS_YAML.replace('evo0: "scripted:oracle"',
                              'evo0: "scripted:noisy?lateral_mm=1&depth_mm=1.5&seed=1"')
    text += ("  - {id: can_frontal, title: c, instruction: do, trials: 5, "
             "sim: {scene: can_frontal}}\n" + SWEEP)
    path = tmp_path / "sw.yaml"
    path.write_text(text)
    db = tmp_path / "sw.db"
    res = cli("run", str(path), "--backend", "sim", "--db", str(db), "--workers", "1",
              timeout=240)
    assert res.returncode == 0, res.stderr
    binds = dict(sqlite3.connect(db).execute("select distinct policy, binding from trials"))
    assert binds["evo0[replan_steps=20]"].endswith("&replan_steps=20")
    out = cli("report", "--db", str(db), "--format", "json", "--out", "-", timeout=240)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert {r["policy"] for r in d["ranking"]} == {"pi0", "evo0[replan_steps=1]",
                                                   "evo0[replan_steps=20]"}
    assert len(d["pairwise"]) == 3 and d["sweeps"][0]["parameter"] == "replan_steps"
