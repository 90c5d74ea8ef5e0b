"""A lab's CI of its own policy: a sim campaign with a deliberately degraded double is caught
by `evo0-eval regress`, and an unchanged one passes."""

from __future__ import annotations

import pytest

from tests.backends.sim.conftest import write_protocol
from tests.conftest import cli

pytestmark = pytest.mark.sim

GOOD = "scripted:oracle"
DEGRADED = "scripted:noisy?lateral_mm=40&depth_mm=40&seed=3"  # a 'broken perception' double


def _run(proto, db, evo0_uri):
    r = cli(
        "run",
        str(proto),
        "--db",
        db,
        "--backend",
        "sim",
        "--new",
        "--policy",
        "pi0=scripted:oracle",
        "--policy",
        f"evo0={evo0_uri}",
        timeout=300,
    )
    assert r.returncode == 0, r.stderr


@pytest.mark.slow
def test_regress_catches_a_degraded_double(tmp_path):
    proto = write_protocol(tmp_path, scenes=("can_shelf",), trials=8)
    db = str(tmp_path / "t.db")
    _run(proto, db, GOOD)  # campaign 1: the known-good run
    _run(proto, db, GOOD)  # campaign 2: unchanged
    _run(proto, db, DEGRADED)  # campaign 3: evo0 degraded
    same = cli("regress", "--db", db, "--baseline", "1", "--candidate", "2")
    assert same.returncode == 0, same.stdout + same.stderr
    worse = cli("regress", "--db", db, "--baseline", "1", "--candidate", "3")
    assert worse.returncode == 1, worse.stdout + worse.stderr
    assert "evo0" in worse.stdout and "can_shelf" in worse.stdout
