"""`run --backend sim --policy ID=torch:CKPT --factory ...` through the real CLI."""

import json

import pytest

from tests.conftest import REPO, cli, installed_or_need, write

installed_or_need("torch")
installed_or_need("mujoco")

PROTO = """\
name: torch-e2e
version: 1
seed: 5
policies: {baseline: pi0, compare: [evo0]}
sim:
  policies: {pi0: "scripted:oracle", evo0: "scripted:oracle"}
tasks:
  - {id: can_shelf, title: Can, instruction: put the can on the shelf, trials: 1, sim: {scene: can_shelf}}
"""
FACTORY = "tests.policies.tiny_factory:make_blind"


@pytest.mark.slow
@pytest.mark.sim
def test_torch_checkpoint_runs_in_sim_and_mismatch_is_one_line(tmp_path):
    import torch  # here, not at collection: torch's import is the costliest of the suite
    from safetensors.torch import save_file

    from tests.policies.tiny_factory import make_blind

    proto = write(tmp_path / "p.yaml", PROTO)
    ckpt = tmp_path / "ok.safetensors"
    save_file({k: v.contiguous() for k, v in make_blind().state_dict().items()}, str(ckpt))
    db = str(tmp_path / "t.db")
    r = cli(
        "run",
        str(proto),
        "--db",
        db,
        "--backend",
        "sim",
        "--policy",
        f"evo0=torch:{ckpt}",
        "--factory",
        FACTORY,
        cwd=REPO,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    rows = [
        json.loads(line)
        for line in cli("export", "--db", db, "--format", "jsonl", cwd=REPO).stdout.splitlines()
        if line
    ]
    assert {row["binding"] for row in rows} == {"scripted:oracle", f"torch:{ckpt}"}
    assert all(row["status"] == "done" for row in rows)

    bad = tmp_path / "bad.safetensors"
    save_file({"linear.weight": torch.zeros(3, 3)}, str(bad))
    r = cli(
        "run",
        str(proto),
        "--db",
        db,
        "--new",
        "--backend",
        "sim",
        "--policy",
        f"evo0=torch:{bad}",
        "--factory",
        FACTORY,
        cwd=REPO,
        timeout=300,
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "linear.weight" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    listed = json.loads(cli("campaigns", "--db", db, "--format", "json", cwd=REPO).stdout)
    assert len(listed) == 1  # the bad checkpoint was refused before a campaign was written
