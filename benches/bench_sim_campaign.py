"""Sim campaign throughput, same run: trials per minute with --workers 2 vs --workers 1 on the
smoke campaign (goal >= 1.8x on 2 free cores), then the wall time of each shipped sim
campaign (protocols/sim/realworld.yaml and robustness.yaml) with BENCH_WORKERS workers.
Each run goes through `run_sim_campaign` into a fresh SQLite file. Prints; asserts nothing.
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

from evo0_eval.backends.sim.runner import run_sim_campaign  # noqa: E402
from evo0_eval.protocol.loader import load_protocol  # noqa: E402
from evo0_eval.store.schema.db import open_store  # noqa: E402
from evo0_eval.store.writes import lifecycle  # noqa: E402

WORKERS = int(os.environ.get("BENCH_WORKERS", "2"))


def campaign(path: Path, workers: int, tmp: Path) -> tuple[int, float]:
    loaded = load_protocol(path)
    store = open_store(str(tmp / f"{path.stem}-{workers}-{time.monotonic_ns()}.db"))
    with store.session() as s:
        cid = lifecycle.create_campaign(s, loaded, backend="sim", operator="sim").id
    t = time.perf_counter()
    summary = run_sim_campaign(
        store,
        cid,
        loaded.protocol,
        bindings={},
        workers=workers,
        video_dir=tmp / "videos",
        console=Console(file=io.StringIO()),
    )
    wall = time.perf_counter() - t
    store.close()
    return summary.done + summary.invalid, wall


def _burn(_=None) -> float:
    t, s = time.perf_counter(), 0
    for i in range(40_000_000):  # seconds, like the campaigns: short bursts overstate it
        s += i
    return time.perf_counter() - t


def machine_parallelism() -> float:
    """What this machine gives two CPU-bound processes right now (a shared VM may give < 2x):
    the ceiling for the workers ratio, measured in the same run."""
    import multiprocessing as mp

    one = _burn()
    t = time.perf_counter()
    with mp.get_context("fork").Pool(2) as pool:
        pool.map(_burn, [0, 1])
    return 2 * one / (time.perf_counter() - t)


def main() -> None:
    ceiling = machine_parallelism()
    print(f"machine: two CPU-bound processes run {ceiling:.2f}x one (pure-Python loop)")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        smoke = REPO / "protocols" / "sim" / "smoke.yaml"
        rates = {}
        for workers in (1, 2, 1, 2):  # interleaved; keep the better of two runs each
            n, wall = campaign(smoke, workers, tmp)
            rates[workers] = max(rates.get(workers, 0.0), n / wall * 60)
        print(
            f"smoke ({n} trials): workers 1 {rates[1]:.0f} trials/min, workers 2 "
            f"{rates[2]:.0f} trials/min, ratio {rates[2] / rates[1]:.2f}x (goal >= 1.8x; "
            f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}); "
            f"{rates[2] / rates[1] / ceiling:.2f} of the machine's {ceiling:.2f}x"
        )
        for name in ("realworld", "robustness"):
            n, wall = campaign(REPO / "protocols" / "sim" / f"{name}.yaml", WORKERS, tmp)
            print(
                f"protocols/sim/{name}.yaml: {n} trials in {wall:.1f} s with {WORKERS} workers "
                f"({n / wall * 60:.0f} trials/min)"
            )


if __name__ == "__main__":
    main()
