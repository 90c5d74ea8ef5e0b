"""The sim backend applies the campaign's stopping rule: an oracle against a policy that
always misses stops a cell early, serial and with a worker pool (whose in-flight trials may
overshoot the stop; they are stored and counted, never hidden)."""

from __future__ import annotations

import io

import pytest
from rich.console import Console

from tests.conftest import import_or_need

import_or_need("mujoco", "the sim extra is not installed (pip install -e '.[sim]')")

from evo0_eval.backends.sim.runner import run_sim_campaign  # noqa: E402
from tests.backends.sim.conftest import new_campaign, write_protocol  # noqa: E402

pytestmark = pytest.mark.sim
BAD = "scripted:noisy?lateral_mm=30&depth_mm=60&seed=1"


@pytest.mark.parametrize("workers", [1, 2])
def test_oracle_against_a_missing_policy_stops_early(tmp_path, workers):
    path = write_protocol(
        tmp_path, ("peg_in_hole",), trials=12, extra="stopping: {rule: anytime}\n"
    )
    path.write_text(path.read_text().replace("scripted:noisy?lateral_mm=3&depth_mm=12&seed=1", BAD))
    store, cid, protocol = new_campaign(tmp_path, path, db=f"w{workers}.db")
    out = io.StringIO()
    summary = run_sim_campaign(
        store,
        cid,
        protocol,
        bindings={},
        workers=workers,
        video_dir=tmp_path / "v",
        console=Console(file=out),
    )
    text = out.getvalue()
    assert "DECIDED after 6 pairs: the cell stops" in text and "continue (pair 5/12)" in text
    assert summary.stopping == ["DECIDED after 6 pairs: the cell stops"]
    assert summary.remaining == 0
    from evo0_eval.store.schema import models as m
    from evo0_eval.store.writes import lookups

    with store.session() as s:
        skipped = lookups.count_status(s, cid, m.SKIPPED)
        done = lookups.count_status(s, cid, m.DONE)
    assert done == 12 + summary.overshoot and skipped == 24 - done
    assert summary.overshoot <= 2 * 2 * workers  # at most the trials in flight
