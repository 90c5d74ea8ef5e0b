"""Memory of recording one episode: 2 cameras at 224×224, 10 fps, 60 s (600 frames each),
through `evo0_eval.episodes.EpisodeWriter` (PyAV, frames encoded as they arrive), against a
baseline in the same run that holds the same frames in memory (what buffering whole would
cost). Each variant runs in a fresh interpreter and reports its peak RSS over the RSS it
had just before recording (numpy, av and the writer imported, one frame made).

Target (issue 24): recording adds < 200 MB RSS. Usage: python benches/bench_episodes.py
[SECONDS]. Prints each variant's added RSS, wall time and the ratios.

Then the router: a real openpi client calls two routers in the same process, one recording
(router/recording.py) and one not, both in front of the same openpi peer, interleaved call
by call, alternating which goes first (DROID-layout observations, two 224×224×3 images); prints p50/p95 per path and the
added milliseconds (target: ≤ 1 ms added at p50). BENCH_CALLS sets the count (default 300).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

SECONDS = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
FPS, SIZE, CAMERAS = 10, 224, ("base", "wrist")

CHILD = r"""
import json, resource, sys, tempfile, time
import numpy as np
import av  # imported before the baseline: the codec libraries are not the recording's
from evo0_eval.episodes import EpisodeMeta, EpisodeWriter

mode, frames, size, fps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
cams = ("base", "wrist")
yy, xx = np.mgrid[0:size, 0:size]


def frame(i, cam):  # a moving scene-like picture: gradients and a drifting block
    img = np.empty((size, size, 3), np.uint8)
    img[..., 0] = (xx + i) % 256
    img[..., 1] = (yy * 2 + (7 if cam == "wrist" else 0)) % 256
    img[..., 2] = 128
    x0 = (i * 3) % (size - 40)
    img[60:100, x0:x0 + 40] = (200, 30, 30)
    return img


def rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024


frame(0, "base")
before = rss_mb()
t0 = time.perf_counter()
out = tempfile.mkdtemp()
if mode == "record":
    meta = EpisodeMeta(1, 1, 0, "CODE", "task", None, None, 0, "do it", "bench")
    w = EpisodeWriter(out + "/ep", cams, fps, meta)
    for i in range(frames):
        w.add(i / fps, {c: frame(i, c) for c in cams}, np.zeros(8), np.zeros(7))
    w.keep()
else:  # buffered: every frame kept until the end
    kept = [{c: frame(i, c) for c in cams} for i in range(frames)]
wall = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"mode": mode, "before_mb": before, "peak_mb": peak, "added_mb": peak - before,
                  "wall_s": wall}))
"""


def run(mode: str, frames: int) -> dict:
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
        f.write(CHILD)
    try:
        out = subprocess.run(
            [sys.executable, f.name, mode, str(frames), str(SIZE), str(FPS)],
            check=True,
            capture_output=True,
            text=True,
        )
    finally:
        os.unlink(f.name)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    frames = int(SECONDS * FPS)
    print(f"load average: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} CPUs")
    print(
        f"{len(CAMERAS)} cameras × {SIZE}×{SIZE}, {FPS} fps, {SECONDS:g} s = {frames} frames each"
    )
    rec = run("record", frames)
    buf = run("buffer", frames)
    for r in (rec, buf):
        print(
            f"  {r['mode']:<8} RSS before {r['before_mb']:7.1f} MB, peak {r['peak_mb']:7.1f} MB, "
            f"added {r['added_mb']:7.1f} MB, {r['wall_s']:6.2f} s "
            f"({r['wall_s'] / SECONDS:.2f} s per second of episode)"
        )
    ratio = rec["added_mb"] / buf["added_mb"] if buf["added_mb"] > 0 else float("nan")
    print(f"recording adds {rec['added_mb']:.1f} MB RSS (target < 200 MB): "
          f"{'met' if rec['added_mb'] < 200 else 'NOT met'}")  # fmt: skip
    print(f"ratio recording / buffering whole: {ratio:.3f}")
    print(f"encoding speed: {rec['wall_s'] / SECONDS:.2f}× real time (< 1: keeps up with 10 fps)")


def router_latency(calls: int = int(os.environ.get("BENCH_CALLS", "300"))) -> None:
    import statistics
    import time
    import warnings
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root))
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from benches.bench_router import _campaign
    from evo0_eval.episodes import RecordSettings
    from evo0_eval.router.server import Router
    from tests.router.peers import OpenpiPeer, droid_observation

    warnings.filterwarnings("ignore", category=DeprecationWarning)  # openpi-client's connect()
    peers = {"pi0": OpenpiPeer("pi0", 1.0), "evo0": OpenpiPeer("evo0", 2.0)}
    bindings = {pid: p.uri for pid, p in peers.items()}
    cams = ("exterior_image_1_left", "wrist_image_left")
    with tempfile.TemporaryDirectory() as tmp:
        store, cid = _campaign(Path(tmp))
        plain = Router(store, cid, bindings)
        rec = Router(store, cid, bindings, record=RecordSettings(cams, 10, tmp + "/eps"))
        observe, spent = rec.recorder.observe, []  # type: ignore[union-attr]

        def timed_observe(*args):  # the routing thread's own share of recording
            t0 = time.perf_counter()
            observe(*args)
            spent.append((time.perf_counter() - t0) * 1000.0)

        rec.recorder.observe = timed_observe  # type: ignore[union-attr, method-assign]
        clients = {
            "off": WebsocketClientPolicy(host="127.0.0.1", port=plain.start()),
            "on": WebsocketClientPolicy(host="127.0.0.1", port=rec.start()),
        }
        obs = droid_observation()
        times: dict[str, list[float]] = {"off": [], "on": []}
        for i in range(20 + calls):
            order = list(clients.items())  # alternate which goes first: the second of a
            for name, client in order if i % 2 else order[::-1]:  # pair reads slower
                t0 = time.perf_counter()
                client.infer(obs)
                if i >= 20:
                    times[name].append((time.perf_counter() - t0) * 1000.0)
        plain.shutdown()
        rec.shutdown()
        dropped, kept = rec.recorder.dropped, rec.recorder.kept  # type: ignore[union-attr]
        for p in peers.values():
            p.kill()
    print(f"router: {calls} calls per path, two 224x224x3 images per call, loopback")
    for name, values in times.items():
        p95 = statistics.quantiles(values, n=100)[94]
        print(f"  recording {name:3s} p50 {statistics.median(values):7.3f} ms   p95 {p95:7.3f} ms")
    added = statistics.median(times["on"]) - statistics.median(times["off"])
    paired = statistics.median(a - b for a, b in zip(times["on"], times["off"], strict=True))
    print(f"  median of per-call differences (on - off): {paired:.3f} ms")
    print(
        f"  time in observe() on the routing thread: p50 {statistics.median(spent):.3f} ms, "
        f"p95 {statistics.quantiles(spent, n=100)[94]:.3f} ms (the rest is CPU shared with "
        f"the encoder process; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)"
    )
    print(
        f"  added p50 {added:.3f} ms (target <= 1 ms: {'met' if added <= 1.0 else 'NOT met'}); "
        f"ratio on/off p50 {statistics.median(times['on']) / statistics.median(times['off']):.3f}; "
        f"rows dropped {dropped}, episodes kept {len(kept)}"
    )


if __name__ == "__main__":
    main()
    router_latency()
