"""A sweep through the real CLI: variants bound with the parameter, all-pairs report JSON."""

from __future__ import annotations

import json
import sqlite3

import pytest

from tests.backends.sim.conftest import TASKS_YAML
from tests.conftest import cli, import_or_need

pytestmark = [pytest.mark.sim]

SWEEP = """\
sweeps: [{policy: evo0, parameter: replan_steps, values: [1, 20]}]
analysis: {comparisons: all-pairs}
"""


@pytest.mark.slow
def test_sweep_campaign_binds_variants_and_reports_a_ranking(tmp_path):
    text = TASKS_YAML.replace(
        'evo0: "scripted:oracle"', 'evo0: "scripted:noisy?lateral_mm=1&depth_mm=1.5&seed=1"'
    )
    text += (
        "  - {id: can_frontal, title: c, instruction: do, trials: 5, "
        "sim: {scene: can_frontal}}\n" + SWEEP
    )
    path = tmp_path / "sw.yaml"
    path.write_text(text)
    db = tmp_path / "sw.db"
    res = cli("run", str(path), "--backend", "sim", "--db", str(db), "--workers", "1", timeout=240)
    assert res.returncode == 0, res.stderr
    binds = dict(sqlite3.connect(db).execute("select distinct policy, binding from trials"))
    assert binds["evo0[replan_steps=20]"].endswith("&replan_steps=20")
    out = cli("report", "--db", str(db), "--format", "json", "--out", "-", timeout=240)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert {r["policy"] for r in d["ranking"]} == {
        "pi0",
        "evo0[replan_steps=1]",
        "evo0[replan_steps=20]",
    }
    assert len(d["pairwise"]) == 3 and d["sweeps"][0]["parameter"] == "replan_steps"


@pytest.mark.slow
def test_learned_sweeps_bind_their_variants_and_run_end_to_end(tmp_path):
    """The shipped horizon sweep on the learned stand-ins at 2 trials: each variant is bound
    with its replan_steps fragment, and the report carries the sweep with its trend test;
    the checkpoint sweep binds the shipped snapshots (built, sha256-checked, not run)."""
    import_or_need("torch", "the torch extra is not installed")
    from evo0_eval.backends.sim.bindings import probe_policies, resolve_bindings
    from evo0_eval.protocol.loader import load_protocol
    from tests.conftest import PROTOCOLS

    text = (PROTOCOLS / "sim" / "sweep-horizon.yaml").read_text()
    path = tmp_path / "h.yaml"
    path.write_text(
        text.replace("trials: 50", "trials: 2").replace(
            "values: [15, 17, 20, 22, 25]", "values: [5, 40]"
        )
    )
    db = tmp_path / "h.db"
    res = cli("run", str(path), "--backend", "sim", "--db", str(db), "--workers", "1", timeout=300)
    assert res.returncode == 0, res.stderr
    binds = dict(sqlite3.connect(db).execute("select distinct policy, binding from trials"))
    assert binds == {
        "pi0": "learned:vision-2d",
        "evo0[replan_steps=5]": "learned:vision-fused#replan_steps=5",
        "evo0[replan_steps=40]": "learned:vision-fused#replan_steps=40",
    }
    out = cli("report", "--db", str(db), "--format", "json", "--out", "-", timeout=240)
    assert out.returncode == 0, out.stderr
    sweep = json.loads(out.stdout)["sweeps"][0]
    assert [p["value"] for p in sweep["points"]] == [5, 40] and "trend_p" in sweep
    ck = load_protocol(PROTOCOLS / "sim" / "sweep-checkpoint.yaml").protocol
    probed = probe_policies(resolve_bindings(ck, {}), {})
    try:
        steps = {pid: p.info["checkpoint"]["step"] for pid, p in probed.instances.items()}
    finally:
        probed.close()
    assert steps == {
        "pi0": 1500,
        "evo0[checkpoint=900]": 900,
        "evo0[checkpoint=1200]": 1200,
        "evo0[checkpoint=1380]": 1380,
        "evo0[checkpoint=1500]": 1500,
    }


def test_binding_the_swept_policy_on_the_command_line_binds_every_variant():
    """`--policy evo0=URI` on a sweep of evo0 rebinds all its variants (README promise)."""
    from evo0_eval.backends.sim.bindings import resolve_bindings
    from evo0_eval.cli.run_cmds import _parse_bindings
    from evo0_eval.protocol.loader import load_protocol
    from tests.conftest import PROTOCOLS

    p = load_protocol(PROTOCOLS / "sim" / "sweep-horizon.yaml").protocol
    binds = resolve_bindings(p, _parse_bindings(["evo0=learned:vision-2d"], p))
    assert binds["evo0[replan_steps=22]"] == "learned:vision-2d#replan_steps=22"
    assert binds["pi0"] == "learned:vision-2d"
