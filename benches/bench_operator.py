"""Score entered -> next trial shown, durable commit included, over N scripted trials.

Drives the real CLI in a subprocess through pipes (the scripted-input contract) and times
from writing the last answer of a trial to reading the next trial's code line. Baseline in
the same run: one raw sqlite3 INSERT + COMMIT with WAL and synchronous=FULL (the fsync floor).
Goal: p99 <= 20 ms.
"""

from __future__ import annotations

import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

N_TRIALS = int(os.environ.get("BENCH_TRIALS", "1000"))

PROTOCOL = f"""\
name: bench
version: 1
policies: {{baseline: a, compare: [b]}}
tasks:
  - {{id: t, title: T, instruction: go, trials: {N_TRIALS // 2}}}
"""


def pct(values: list[float], q: float) -> float:
    return (
        statistics.quantiles(values, n=100, method="inclusive")[q - 1]
        if len(values) > 1
        else values[0]
    )


def raw_commit_baseline(db: Path, n: int) -> list[float]:
    con = sqlite3.connect(db)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=FULL")
    con.execute("CREATE TABLE x (id INTEGER PRIMARY KEY, v TEXT)")
    out = []
    for i in range(n):
        t = time.perf_counter()
        con.execute("INSERT INTO x (v) VALUES (?)", (str(i),))
        con.commit()
        out.append((time.perf_counter() - t) * 1000)
    return out


def cli_latencies(workdir: Path) -> list[float]:
    proto = workdir / "bench.yaml"
    proto.write_text(PROTOCOL)
    p = subprocess.Popen(
        [sys.executable, "-m", "evo0_eval", "run", str(proto), "--db", str(workdir / "t.db")],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        bufsize=1,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    read_until(p, "Policy code")
    out = []
    for i in range(N_TRIALS):
        p.stdin.write("\ny\n")  # rollout done, success (no tags are asked after a success)
        p.stdin.flush()
        t = time.perf_counter()
        p.stdin.write("\n")  # notes: the last answer
        p.stdin.flush()
        read_until(p, "Policy code" if i < N_TRIALS - 1 else "complete")
        out.append((time.perf_counter() - t) * 1000)
    p.wait(timeout=30)
    return out


def read_until(p: subprocess.Popen, needle: str) -> None:
    while True:
        line = p.stdout.readline()
        if not line:
            raise RuntimeError("CLI exited early")
        if needle in line:
            return


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        base = raw_commit_baseline(Path(d) / "raw.db", N_TRIALS)
        lat = cli_latencies(Path(d))
    b50, b99 = pct(base, 50), pct(base, 99)
    l50, l99 = pct(lat, 50), pct(lat, 99)
    print(f"trials: {N_TRIALS}")
    print(f"raw sqlite commit (WAL, synchronous=FULL): p50 {b50:.2f} ms  p99 {b99:.2f} ms")
    print(f"score entered -> next trial shown:        p50 {l50:.2f} ms  p99 {l99:.2f} ms")
    print(
        f"ratio vs raw commit: p50 {l50 / b50:.1f}x  p99 {l99 / b99:.1f}x   goal p99 <= 20 ms: "
        f"{'met' if l99 <= 20 else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
