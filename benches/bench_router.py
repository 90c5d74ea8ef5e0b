"""Added latency per call of the policy router over loopback vs a direct openpi call.

A real openpi robot client (`WebsocketClientPolicy`) sends DROID-layout observations (two
224×224×3 images, ~300 kB a frame) two ways in the same run, interleaved call by call so
both see the same machine load:
  direct — client → openpi peer (built on openpi-client's msgpack_numpy);
  routed — client → router → the same peer, with a started trial in a SQLite campaign
           (each call does the router's running-trial lookup and latency bookkeeping).
Prints p50/p95 per path and the added milliseconds (goal: ≤ 1 ms added at p50).
BENCH_CALLS sets the count (default 500).
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.router.conftest import ROUTED  # noqa: E402
from tests.router.peers import OpenpiPeer, droid_observation  # noqa: E402

N_CALLS = int(os.environ.get("BENCH_CALLS", "500"))
WARMUP = 20


def _campaign(tmp: Path):
    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes import lookups, rollouts

    (tmp / "routed.yaml").write_text(ROUTED)
    store = open_store(str(tmp / "bench.db"))
    camp = open_campaign(store, load_protocol(tmp / "routed.yaml"), operator="bench")
    with store.session() as s:
        trial = lookups.next_pending(s, camp.id)
        rollouts.start_trial(s, trial, "bench")
    return store, camp.id


def _timed(client, obs) -> float:
    start = time.perf_counter()
    client.infer(obs)
    return (time.perf_counter() - start) * 1000.0


def _pct(values: list[float], q: float) -> float:
    return statistics.quantiles(values, n=100)[int(q) - 1]


def main() -> None:
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from evo0_eval.router.server import Router

    warnings.filterwarnings("ignore", category=DeprecationWarning)  # openpi-client's connect()
    peers = {"pi0": OpenpiPeer("pi0", 1.0), "evo0": OpenpiPeer("evo0", 2.0)}
    with tempfile.TemporaryDirectory() as tmp:
        store, cid = _campaign(Path(tmp))
        router = Router(store, cid, {pid: p.uri for pid, p in peers.items()})
        port = router.start()
        direct = {
            pid: WebsocketClientPolicy(host="127.0.0.1", port=p.port) for pid, p in peers.items()
        }
        routed = WebsocketClientPolicy(host="127.0.0.1", port=port)
        from evo0_eval.store.writes import rollouts

        with store.session() as s:
            policy = rollouts.current_trial(s, cid).policy
        obs = droid_observation()
        times: dict[str, list[float]] = {"direct": [], "routed": []}
        for i in range(WARMUP + N_CALLS):
            d, r = _timed(direct[policy], obs), _timed(routed, obs)
            if i >= WARMUP:
                times["direct"].append(d)
                times["routed"].append(r)
        router.shutdown()
        for p in peers.values():
            p.kill()
    print(f"router bench: {N_CALLS} calls per path, two 224x224x3 images per call, loopback")
    for name, values in times.items():
        print(
            f"  {name:7s} p50 {statistics.median(values):7.3f} ms   p95 {_pct(values, 95):7.3f} ms"
        )
    added = statistics.median(times["routed"]) - statistics.median(times["direct"])
    paired = statistics.median(r - d for r, d in zip(times["routed"], times["direct"], strict=True))
    print(
        f"  added   p50 {added:7.3f} ms (median of per-call differences {paired:.3f} ms); "
        f"goal <= 1 ms: {'met' if added <= 1.0 else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
