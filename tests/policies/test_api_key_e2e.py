"""An API key is read from the environment, sent in the handshake and never stored: a server
that refuses it stops the run before trial 1, and in no case does the key reach the DB."""

from __future__ import annotations

import io

import pytest
from rich.console import Console
from test_remote_sim_e2e import PROTOCOL, ServedOracle
from wsserver import PolicyServer

from evo0_eval.errors import UserError
from tests.conftest import cli

pytest.importorskip("mujoco")
pytestmark = [pytest.mark.sim]

KEY = "k3y-Th4t-Must-N0t-Leak"
FRAGMENT = "#test_double=1&image_keys=&retries=1"  # no images: runs without OpenGL


def db_bytes(path) -> bytes:
    """The DB file and its journals, raw: a key in any table, event or note would show."""
    return b"".join(p.read_bytes() for p in path.parent.glob(path.name + "*"))


def test_a_refused_key_stops_the_run_before_trial_1_and_is_never_stored(tmp_path):
    from evo0_eval.backends.sim.runner import run_sim_campaign
    from evo0_eval.store.writes import lookups
    from tests.backends.sim.conftest import new_campaign

    proto = tmp_path / "p.yaml"
    proto.write_text(PROTOCOL)
    store, cid, protocol = new_campaign(tmp_path, proto, db="refused.db")
    with PolicyServer(ServedOracle(), api_key="the-right-one") as server:
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("EVO0_EVAL_API_KEY", KEY)
            with pytest.raises(UserError, match=r"rejected the API key in \$EVO0_EVAL_API_KEY"):
                run_sim_campaign(
                    store,
                    cid,
                    protocol,
                    console=Console(file=io.StringIO()),
                    bindings={"pi0": server.uri + FRAGMENT, "evo0": "scripted:oracle"},
                )
        assert server.requests == []  # not one observation was sent
        assert server.auth_headers == [f"Api-Key {KEY}"]  # the key did go to the server
    with store.session() as s:
        assert lookups.count_status(s, cid, "pending") == 4  # trial 1 never started
    store.close()  # flush SQLite journals into the file before reading its bytes
    assert KEY.encode() not in db_bytes(tmp_path / "refused.db")


@pytest.mark.slow
def test_the_cli_refuses_before_writing_anything_and_an_accepted_key_is_not_stored(tmp_path):
    proto = tmp_path / "p.yaml"
    proto.write_text(PROTOCOL)
    db = tmp_path / "t.db"
    with PolicyServer(ServedOracle(), api_key=KEY) as server:
        args = (
            "run",
            str(proto),
            "--backend",
            "sim",
            "--db",
            str(db),
            "--policy",
            f"pi0={server.uri}{FRAGMENT}",
            "--policy",
            "evo0=scripted:oracle",
        )
        refused = cli(*args, env={"EVO0_EVAL_API_KEY": "not-" + KEY}, timeout=240)
        assert refused.returncode == 1 and "rejected the API key" in refused.stderr
        assert "Traceback" not in refused.stderr and server.requests == []
        assert not db.exists() or KEY.encode() not in db_bytes(db)
        accepted = cli(*args, env={"EVO0_EVAL_API_KEY": KEY}, timeout=240)
        assert accepted.returncode == 0, accepted.stderr
        assert server.requests  # it played through the server
    assert KEY not in accepted.stdout + accepted.stderr + refused.stdout + refused.stderr
    assert KEY.encode() not in db_bytes(db)
