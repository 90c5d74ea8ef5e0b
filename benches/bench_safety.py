"""The router's added latency per call with the protocol's `safety:` limits on vs off.

In the same run, a real openpi robot client (`WebsocketClientPolicy`) sends DROID-layout
observations over loopback to two routers, interleaved call by call so both see the same
machine load (alternating which goes first): `off` routes a campaign without a `safety:` block, `on` one whose 8 action
dimensions all carry min/max/max_step and an end-effector box and rate. Behind both is the
same openpi peer, whose (10, 8) chunks pass the limits, which is the common case. It also
times the pure limiter (`Limiter.check`) alone on a passing and on a clamped (10, 8) chunk.
BENCH_CALLS sets the call count (default 300).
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

N_CALLS = int(os.environ.get("BENCH_CALLS", "300"))
WARMUP = 20
SAFETY = (
    "safety:\n  on_violation: clamp\n  control_hz: 15\n  dims:\n"
    + "".join("    - {min: -5, max: 5, max_step: 1}\n" for _ in range(8))
    + "  end_effector: {position: [0, 1, 2], min: [-5, -5, -5], max: [5, 5, 5], max_rate: 30}\n"
)


def _campaign(tmp: Path, name: str, text: str):
    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes import lookups, rollouts

    (tmp / f"{name}.yaml").write_text(text)
    store = open_store(str(tmp / f"{name}.db"))
    camp = open_campaign(store, load_protocol(tmp / f"{name}.yaml"), operator="bench")
    with store.session() as s:
        rollouts.start_trial(s, lookups.next_pending(s, camp.id), "bench")
    return store, camp.id


def _timed(client, obs) -> float:
    start = time.perf_counter()
    client.infer(obs)
    return (time.perf_counter() - start) * 1000.0


def _limiter_us() -> tuple[float, float]:
    import numpy as np

    from evo0_eval.protocol.loader import load_protocol  # noqa: F401  (import cost excluded)
    from evo0_eval.protocol.safety import Safety
    from evo0_eval.router.safety import Limiter

    spec = Safety.model_validate(
        {"on_violation": "clamp", "dims": [{"min": -1, "max": 1, "max_step": 0.1}] * 8}
    )
    passing = np.repeat(np.linspace(0, 0.3, 10, dtype=np.float32)[:, None], 8, axis=1)
    clamped = passing * 10
    out = []
    for chunk in (passing, clamped):
        lim = Limiter(spec)
        start = time.perf_counter()
        for _ in range(2000):
            lim.reset()
            lim.check(chunk)
        out.append((time.perf_counter() - start) / 2000 * 1e6)
    return out[0], out[1]


def main() -> None:
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from evo0_eval.router.server import Router

    warnings.filterwarnings("ignore", category=DeprecationWarning)  # openpi-client's connect()
    peers = {"pi0": OpenpiPeer("pi0", 1.0), "evo0": OpenpiPeer("evo0", 2.0)}
    bindings = {pid: p.uri for pid, p in peers.items()}
    times: dict[str, list[float]] = {"off": [], "on": []}
    with tempfile.TemporaryDirectory() as tmp:
        routers, clients = [], {}
        for name, text in (("off", ROUTED), ("on", ROUTED + SAFETY)):
            store, cid = _campaign(Path(tmp), name, text)
            router = Router(store, cid, bindings)
            routers.append((router, store))
            clients[name] = WebsocketClientPolicy(host="127.0.0.1", port=router.start())
        obs = droid_observation()
        for i in range(WARMUP + N_CALLS):
            order = ("off", "on") if i % 2 else ("on", "off")  # neither path always goes first
            for name in order:
                t = _timed(clients[name], obs)
                if i >= WARMUP:
                    times[name].append(t)
        for router, store in routers:
            router.shutdown()
            store.close()
    for p in peers.values():
        p.kill()
    load = os.getloadavg()[0]
    print(f"safety bench: {N_CALLS} calls per router, (10, 8) chunks, loopback, load {load:.2f}")
    for name, values in times.items():
        q95 = statistics.quantiles(values, n=100)[94]
        print(f"  limits {name:3s} p50 {statistics.median(values):7.3f} ms   p95 {q95:7.3f} ms")
    paired = statistics.median(on - off for on, off in zip(times["on"], times["off"], strict=True))
    added = statistics.median(times["on"]) - statistics.median(times["off"])
    print(f"  added   p50 {added:7.3f} ms (median of per-call differences {paired:.3f} ms)")
    passing, clamped = _limiter_us()
    print(
        f"  Limiter.check alone: {passing:.1f} us a passing chunk, {clamped:.1f} us a clamped one"
    )


if __name__ == "__main__":
    main()
