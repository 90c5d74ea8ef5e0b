"""Sim on Dask vs the process pool, same run: trials per minute of the smoke campaign with
`--cluster local:2`, `--workers 2` and `--workers 1` (each into a fresh SQLite file through
`run_sim_campaign`). The cluster figure includes starting the LocalCluster (it is part of what
`--cluster local:2` costs a user); per-worker throughput is printed as the CLI shows it.
Prints; asserts nothing.
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from evo0_eval.backends.sim.progress import throughput  # noqa: E402
from evo0_eval.backends.sim.runner import run_sim_campaign  # noqa: E402
from evo0_eval.protocol.loader import load_protocol  # noqa: E402
from evo0_eval.store.schema.db import open_store  # noqa: E402
from evo0_eval.store.writes import lifecycle  # noqa: E402

MODES = (
    ("workers 1", {"workers": 1}),
    ("workers 2", {"workers": 2}),
    ("cluster local:2", {"cluster": "local:2"}),
)


def campaign(path: Path, tmp: Path, **mode):
    loaded = load_protocol(path)
    store = open_store(str(tmp / f"bench-{time.monotonic_ns()}.db"))
    with store.session() as s:
        cid = lifecycle.create_campaign(s, loaded, backend="sim", operator="sim").id
    t = time.perf_counter()
    summary = run_sim_campaign(
        store,
        cid,
        loaded.protocol,
        bindings={},
        console=Console(file=io.StringIO()),
        video_dir=tmp / "videos",
        **mode,
    )
    wall = time.perf_counter() - t
    store.close()
    return summary, wall


def measure(name: str, path: Path, tmp: Path, **mode) -> float:
    summary, wall = campaign(path, tmp, **mode)
    n = summary.done + summary.invalid
    extra = f"; {throughput(summary.per_worker, wall)}" if summary.per_worker else ""
    print(f"{name}: {n} trials in {wall:.1f} s, {n / wall * 60:.0f} trials/min{extra}")
    return n / wall * 60


def warm(path: Path, tmp: Path) -> dict[str, float]:
    """The same two workers already running (`--cluster tcp://...`), their imports warm from
    a first campaign: what a long sweep sees once the cluster's start-up is paid."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as local:
        campaign(path, tmp, cluster=local.scheduler_address)
        return {
            "cluster tcp, warm": measure(
                "cluster tcp (2 running workers, warm)", path, tmp, cluster=local.scheduler_address
            )
        }


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        path = REPO / "protocols" / "sim" / "smoke.yaml"
        print(f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
        rates = {}
        for name, mode in MODES:
            rates[name] = measure(name, path, tmp, **mode)
        rates.update(warm(path, tmp))
        base = rates["workers 1"]
        print("vs workers 1: " + ", ".join(f"{k} {v / base:.2f}x" for k, v in rates.items()))


if __name__ == "__main__":
    main()
