"""`stats power` / `stats mde` on the exact path at n = 60 per arm: cold (empty region cache)
vs cached wall time, whole CLI process (interpreter start and imports included).

Cases:
  mde-60    `stats mde --p1 0.3 --n 60`: the n = 60 Boschloo rejection region only.
  power-60  `stats power --p1 0.3 --p2 0.55`: the search walks the exact path up to 60 per
            arm (n whose power bound is below the target are skipped) and then answers with
            the normal approximation above 60.
  floor     `stats ci 10/15`: the process floor (imports of scipy/statsmodels, no region).
Also, in-process: computing the n = 60 region (scipy calls) vs reading it from disk.
Cold runs get a fresh, empty $XDG_CACHE_HOME each; cached runs reuse one warmed directory.
Usage: python benches/bench_stats_power.py [REPEATS]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CASES = {
    "mde-60": ["stats", "mde", "--p1", "0.3", "--n", "60", "--format", "json"],
    "power-60": ["stats", "power", "--p1", "0.3", "--p2", "0.55", "--format", "json"],
    "floor": ["stats", "ci", "10/15", "--format", "json"],
}


def _run(args: list[str], cache: str) -> float:
    env = {
        **os.environ,
        "XDG_CACHE_HOME": cache,
        "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""),
    }
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "evo0_eval", *args],
        check=True,
        env=env,
        capture_output=True,
        cwd=REPO,
    )
    return time.perf_counter() - start


def _in_process(tmp: str) -> tuple[float, float]:
    os.environ["XDG_CACHE_HOME"] = tmp
    sys.path.insert(0, str(REPO))
    from evo0_eval.stats import region

    region.clear_memory()
    start = time.perf_counter()
    region.thresholds(60, 0.05)
    cold = time.perf_counter() - start
    region.clear_memory()
    start = time.perf_counter()
    region.thresholds(60, 0.05)
    return cold, time.perf_counter() - start


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    print(f"{'case':<10} {'cold s':>8} {'cached s':>9}   (best of {repeats})")
    for name, args in CASES.items():
        colds = []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as fresh:
                colds.append(_run(args, fresh))
        with tempfile.TemporaryDirectory() as warm:
            _run(args, warm)
            cached = min(_run(args, warm) for _ in range(max(repeats, 2)))
        print(f"{name:<10} {min(colds):>8.2f} {cached:>9.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        cold, disk = _in_process(tmp)
    print(f"in-process n=60 region: computed {cold:.2f} s, read from disk {1000 * disk:.1f} ms")


if __name__ == "__main__":
    main()
