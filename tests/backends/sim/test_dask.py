"""Sim on Dask: a real LocalCluster and a real scheduler + workers on loopback (one of them
SIGKILLed mid-campaign) store every field exactly as `--workers 1` does, each trial once."""

from __future__ import annotations

import io
import os
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from rich.console import Console

from evo0_eval.backends.sim.cluster import ClusterSpec
from evo0_eval.backends.sim.runner import run_sim_campaign
from evo0_eval.errors import UserError
from tests.backends.sim.conftest import new_campaign, write_protocol
from tests.backends.sim.records import trial_records
from tests.conftest import installed_or_need

installed_or_need("distributed", "the dask extra is not installed (pip install -e '.[dask]')")

pytestmark = [pytest.mark.sim, pytest.mark.timeout(300)]
ROOT = Path(__file__).resolve().parents[2]
BINDINGS = {
    "pi0": "scripted:noisy?lateral_mm=6&depth_mm=25&seed=3",
    "evo0": "scripted:faulty?mode=nan&after=1",
}


def run(tmp_path, path, db, **kw):
    kw.setdefault("max_consecutive_invalid", 10_000)  # invalid trials are part of the test
    store, cid, protocol = new_campaign(tmp_path, path, db=db)
    out = io.StringIO()
    summary = run_sim_campaign(
        store,
        cid,
        protocol,
        bindings=BINDINGS,
        video_dir=tmp_path / "videos",
        console=Console(file=out),
        **kw,
    )
    return store, cid, summary, out.getvalue()


def assert_same_as_serial(tmp_path, path, clustered):
    one = run(tmp_path, path, "one.db")
    a, b = trial_records(one[0], one[1]), trial_records(clustered[0], clustered[1])
    assert a == b
    assert {r["status"] for r in a} == {"done", "invalid", "pending"}  # every path exercised
    summary = clustered[2]
    assert sum(summary.per_worker.values()) == summary.done + summary.invalid
    assert "per worker: tcp://127.0.0.1:" in clustered[3] and "/min" in clustered[3]


@pytest.mark.slow
def test_a_local_cluster_of_two_stores_every_field_as_one_worker(tmp_path):
    path = write_protocol(tmp_path, ("centering", "can_frontal"), trials=3)
    two = run(tmp_path, path, "two.db", cluster="local:2")
    assert_same_as_serial(tmp_path, path, two)
    assert 1 <= len(two[2].per_worker) <= 2


@pytest.mark.parametrize("text", ["locale", "local:0", "local:x", "tcp://nohost", "8786"])
def test_a_bad_cluster_is_one_line(text):
    with pytest.raises(UserError) as info:
        ClusterSpec.parse(text)
    assert info.value.location == f"--cluster {text}"


def test_cluster_and_workers_together_are_refused(tmp_path):
    path = write_protocol(tmp_path, ("centering",), trials=1)
    with pytest.raises(UserError, match="not both"):
        run(tmp_path, path, "x.db", cluster="local:2", workers=2)


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line(tmp_path, monkeypatch):
    from evo0_eval.backends.sim import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2)
    path = write_protocol(tmp_path, ("centering",), trials=1)
    with pytest.raises(UserError, match="cannot reach the Dask scheduler"):
        run(tmp_path, path, "x.db", cluster=f"tcp://127.0.0.1:{free_port()}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def loopback_cluster():
    """`dask scheduler` + 2 `dask worker`s (no nanny, so a killed worker stays dead), always
    torn down. Yields the scheduler address."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {
        **os.environ,
        "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    dask = [sys.executable, "-m", "dask"]
    procs = [
        subprocess.Popen(
            dask + ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=env,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        procs += [
            subprocess.Popen(
                dask
                + [
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--no-nanny",
                    "--host",
                    "127.0.0.1",
                ],
                env=env,
                stderr=subprocess.DEVNULL,
            )
            for _ in range(2)
        ]
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def kill_a_busy_worker(address: str, killed: list, stop: threading.Event) -> None:
    """SIGKILL the first worker seen running a sim trial (so that trial is lost mid-run)."""
    from distributed import Client

    with Client(address, timeout=30) as client:
        while not stop.is_set():
            busy = {
                w: keys
                for w, keys in client.processing().items()
                if any(str(k).startswith("sim-trial-") for k in keys)
            }
            if busy:
                victim = sorted(busy)[0]
                pid = client.run(os.getpid, workers=[victim])[victim]
                os.kill(pid, signal.SIGKILL)
                killed.append(victim)
                return
            stop.wait(0.05)


@pytest.mark.slow
def test_scheduler_and_workers_on_loopback_survive_a_killed_worker(tmp_path, loopback_cluster):
    path = write_protocol(tmp_path, ("centering", "can_frontal"), trials=3)
    killed, stop = [], threading.Event()
    killer = threading.Thread(target=kill_a_busy_worker, args=(loopback_cluster, killed, stop))
    killer.start()
    try:
        clustered = run(tmp_path, path, "dist.db", cluster=loopback_cluster)
    finally:
        stop.set()
        killer.join(timeout=60)
    assert len(killed) == 1
    assert_same_as_serial(tmp_path, path, clustered)
    records = trial_records(clustered[0], clustered[1])
    assert len({r["seq"] for r in records}) == len(records)  # each trial stored once


@pytest.mark.slow
def test_cli_cluster_run_and_a_bad_cluster_before_any_write(tmp_path):
    import sqlite3

    from tests.conftest import cli

    path = write_protocol(tmp_path, ("centering",), trials=2)
    db = tmp_path / "c.db"
    bad = cli("run", str(path), "--backend", "sim", "--db", str(db), "--cluster", "local:none")
    assert bad.returncode == 1 and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and "--cluster local:none" in bad.stderr
    assert not db.exists()
    res = cli(
        "run", str(path), "--backend", "sim", "--db", str(db), "--cluster", "local:2", timeout=240
    )
    assert res.returncode == 0, res.stderr
    assert "4 scored, 0 invalid, 0 pending" in res.stdout and "per worker: tcp://" in res.stdout
    assert sqlite3.connect(db).execute("select count(*) from outcomes").fetchone()[0] == 4


@pytest.mark.slow
def test_ctrl_c_to_the_process_group_stops_a_local_cluster_run_cleanly(tmp_path):
    """A terminal sends Ctrl-C to every process of the group, the local workers included:
    they must not die with it (the run hung on their lost futures), the run stops after the
    trials in flight with exit 130, and the rerun ends exactly as an unbroken campaign."""
    from tests.conftest import cli

    path = write_protocol(tmp_path, ("centering", "can_frontal"), trials=3)
    cmd = [
        sys.executable,
        "-m",
        "evo0_eval",
        "run",
        str(path),
        "--backend",
        "sim",
        "--db",
        str(tmp_path / "cut.db"),
        "--cluster",
        "local:2",
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        start_new_session=True,
    )
    try:
        seen = []
        for line in proc.stdout:
            seen.append(line)
            if line.startswith("[1/"):
                os.killpg(proc.pid, signal.SIGINT)
                break
        seen.extend(proc.stdout)
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        proc.stdout.close()
    out = "".join(seen)
    assert code == 130 and "interrupted; run again" in out, out
    resumed = cli(
        "run", str(path), "--backend", "sim", "--db", str(tmp_path / "cut.db"), timeout=300
    )
    assert resumed.returncode == 0 and "Resuming campaign 1" in resumed.stdout, resumed.stderr
    whole = cli(
        "run", str(path), "--backend", "sim", "--db", str(tmp_path / "whole.db"), timeout=300
    )
    assert whole.returncode == 0, whole.stderr
    from evo0_eval.store.schema.db import open_store

    assert trial_records(open_store(str(tmp_path / "cut.db")), 1) == trial_records(
        open_store(str(tmp_path / "whole.db")), 1
    )


@pytest.mark.slow
def test_a_cluster_without_workers_stops_with_one_line(tmp_path, monkeypatch):
    from distributed import LocalCluster

    from evo0_eval.backends.sim import cluster

    monkeypatch.setattr(cluster, "NO_WORKERS_TIMEOUT_S", 1.0)
    monkeypatch.setattr(cluster, "POLL_S", 0.2)
    path = write_protocol(tmp_path, ("centering",), trials=1)
    with LocalCluster(
        n_workers=0, processes=False, protocol="tcp://", host="127.0.0.1", dashboard_address=None
    ) as empty:
        with pytest.raises(UserError, match="no Dask worker attached") as info:
            run(tmp_path, path, "x.db", cluster=empty.scheduler_address)
    assert "stay pending" in str(info.value)
    store = open_store_of(tmp_path / "x.db")
    assert {r["status"] for r in trial_records(store, 1)} == {"pending"}


def open_store_of(path):
    from evo0_eval.store.schema.db import open_store

    return open_store(str(path))
