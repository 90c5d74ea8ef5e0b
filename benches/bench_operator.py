"""Score entered -> next trial shown, durable commit included, over N scripted trials.

Drives the real CLI in a subprocess through pipes (the scripted-input contract) and times
from writing the last answer of a trial to reading the next trial's code line. Baselines in
the same run, alternated round by round so they share the machine's noise: one raw sqlite3
INSERT + COMMIT with WAL and synchronous=FULL (the fsync floor), and the same session driven
through an earlier commit's code (`--against`, default bcff4a9, the first release; its
package is extracted with `git archive` and run with this virtual environment).
Goals: no slower than that code, and p99 <= 3x the raw commit.
`BENCH_TRIALS` sets the trials per session (default 1000), `--rounds` the rounds (default 3).
"""

from __future__ import annotations

import argparse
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


REPO = Path(__file__).resolve().parents[1]


def extract(commit: str, into: Path) -> Path:
    """The package as it was at `commit`, in a folder of its own (run with PYTHONPATH)."""
    into.mkdir(parents=True)
    archive = subprocess.run(
        ["git", "archive", commit, "evo0_eval"], cwd=REPO, capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def cli_latencies(workdir: Path, code: Path = REPO, first: str = "\ny\n") -> list[float]:
    """Per trial: `first` (rollout done, success, and whatever else that code asks before
    the notes), then the timed last answer (notes) until the next trial's code is shown."""
    workdir.mkdir(parents=True, exist_ok=True)
    proto = workdir / "bench.yaml"
    proto.write_text(PROTOCOL)
    p = subprocess.Popen(
        [sys.executable, "-m", "evo0_eval", "run", str(proto), "--db", str(workdir / "t.db")],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        bufsize=1,
        cwd=workdir,
        env={**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(code)},
    )
    read_until(p, "Policy code")
    out = []
    for i in range(N_TRIALS):
        p.stdin.write(first)  # rollout done, success (no tags are asked after a success)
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
    parser = argparse.ArgumentParser()
    parser.add_argument("--against", default="bcff4a9", help="earlier commit to compare with")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument(
        "--against-answers",
        default="\ny\n\n",
        help="what that code is answered before the notes (bcff4a9 also asked failure tags "
        "after a success)",
    )
    args = parser.parse_args()
    base: list[float] = []
    ours: list[float] = []
    theirs: list[float] = []
    with tempfile.TemporaryDirectory() as d:
        old = extract(args.against, Path(d) / "old")
        for r in range(args.rounds):
            base += raw_commit_baseline(Path(d) / f"raw{r}.db", N_TRIALS)
            ours += cli_latencies(Path(d) / f"ours{r}")
            first = args.against_answers.encode().decode("unicode_escape")
            theirs += cli_latencies(Path(d) / f"old{r}", old, first)
    b50, b99 = pct(base, 50), pct(base, 99)
    print(
        f"trials: {N_TRIALS} per session, {args.rounds} alternated rounds, "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    print(f"raw sqlite commit (WAL, synchronous=FULL): p50 {b50:.2f} ms  p99 {b99:.2f} ms")
    for name, lat in (("this code", ours), (args.against, theirs)):
        print(
            f"score entered -> next trial shown, {name:9s}: p50 {pct(lat, 50):.2f} ms  "
            f"p99 {pct(lat, 99):.2f} ms  mean {statistics.fmean(lat):.2f} ms"
        )
    o99, t50, o50 = pct(ours, 99), pct(theirs, 50), pct(ours, 50)
    print(
        f"this code vs {args.against}: p50 {o50 / t50:.2f}x  mean "
        f"{statistics.fmean(ours) / statistics.fmean(theirs):.2f}x   goal <= 1.0x: "
        f"{'met' if statistics.fmean(ours) <= statistics.fmean(theirs) else 'NOT met'}"
    )
    print(
        f"this code vs raw commit: p50 {o50 / b50:.1f}x  p99 {o99 / b99:.1f}x   goal p99 <= 3x: "
        f"{'met' if o99 <= 3 * b99 else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
