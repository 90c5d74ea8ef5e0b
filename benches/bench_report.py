"""Import and report at a million trials (issue 11 section 4), on SQLite or PostgreSQL.

Builds a 1,000,000-row CSV (5 tasks, one ring-scored, x 10 condition levels, one staged,
2 policies x ~9,260 trials per cell) and, each through the real CLI in its own process:
  * `evo0-eval import` of it into a fresh database (goal <= 15 s end to end);
  * a raw `GROUP BY` over the trial table ALONE (task, condition, level, policy, status
    counts), best of 3, in the same run: sqlite3, or psycopg for PostgreSQL;
  * the report's store side in-process (`store.reads.report_counts.aggregate`), best of 3;
  * every SQL statement one in-process `report --format json` issues, replayed one by one
    (benches/report_statements.py), largest first, and their sum as a ratio to the raw
    GROUP BY: the data-dependent part of the report, goal <= 2x;
  * `report --format json` (interpreter start and imports included), best of 2, and its
    peak RSS (the report process's own, read by a wrapper with RUSAGE_CHILDREN).
Goals: report SQL <= 2x the raw GROUP BY, peak RSS <= 500 MB. Point PYTHONPATH at another
checkout to time that one (the CLI children inherit it; the in-process parts import it).
Usage: python benches/bench_report.py [N] [--backend sqlite|postgresql] [--db URL_OR_FILE]
(--db: time an existing database, campaign 1, instead of importing a fresh one)
"""

from __future__ import annotations

import argparse
import csv
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1]))  # benches/, tests/ as packages

TASKS = ("ring", "t1", "t2", "t3", "t4")
LEVELS = 9  # shift levels; with base and the staged distractor: 54 cells

RAW = (
    "SELECT task, condition, level, policy, status, COUNT(*) FROM trials "
    "WHERE campaign_id = 1 GROUP BY task, condition, level, policy, status"
)
RSS = (
    "import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
    "stdout=subprocess.DEVNULL); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
)


def protocol(per_cell: int) -> str:
    levels = "\n".join(
        f"      - {{id: l{i}, title: Level {i}, magnitude: {i}, unit: mm}}"
        for i in range(1, LEVELS + 1)
    )
    tasks = "\n".join(
        f"  - {{id: {t}, title: Task {t}, instruction: do {t}, trials: {per_cell}"
        + (", score: {kind: rings, max: 5}}" if t == "ring" else "}")
        for t in TASKS
    )
    return f"""name: bench
version: "1"
policies: {{baseline: pi0, compare: [evo0]}}
tasks:
{tasks}
conditions:
  - {{id: base, title: Base}}
  - id: shift
    title: Shift
    levels:
{levels}
  - id: distractor
    title: Distractor
    tasks: [t1, t2, t3, t4]
    score: {{kind: stages, stages: [picked, placed]}}
"""


def write_trials(path: Path, per_cell: int) -> int:
    rng = random.Random(0)
    cells = [("base", "base")] + [("shift", f"l{i}") for i in range(1, LEVELS + 1)]
    rows = 0
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            (
                "task",
                "condition",
                "level",
                "initial",
                "policy",
                "success",
                "score",
                "stages",
                "operator",
            )
        )
        for task in TASKS:
            these = cells + ([("distractor", "distractor")] if task != "ring" else [])
            for cond, level in these:
                for policy, p in (("pi0", 0.4), ("evo0", 0.6)):
                    for i in range(per_cell):
                        if task == "ring":
                            out = ("", rng.randint(0, 5), "")
                        elif cond == "distractor":
                            a = rng.random() < 0.8
                            b = a and rng.random() < p
                            out = (
                                "y" if b else "n",
                                "",
                                f"picked={'y' if a else 'n'},placed={'y' if b else 'n'}",
                            )
                        else:
                            out = ("y" if rng.random() < p else "n", "", "")
                        w.writerow((task, cond, level, i + 1, policy, *out, "bench"))
                        rows += 1
    return rows


def timed(cmd: list[str]) -> float:
    """Wall time of a CLI child, run in a temp folder so that PYTHONPATH, not the current
    folder (`python -m` puts it first), says which checkout it runs."""
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=tempfile.gettempdir())
    return time.perf_counter() - t


def raw_seconds(db: str) -> float:
    """The raw GROUP BY, timed around the query alone (connection open before)."""
    if db.startswith("postgresql"):
        import psycopg

        con = psycopg.connect(db.replace("postgresql+psycopg://", "postgresql://"))
    else:
        import sqlite3

        con = sqlite3.connect(db)
    t = time.perf_counter()
    con.execute(RAW).fetchall()
    elapsed = time.perf_counter() - t
    con.close()
    return elapsed


def counts_seconds(db: str) -> float:
    """The report's store side alone, in this process: what `report` asks the database for
    (store.reads.report_counts.aggregate: the cell GROUP BY and the stage passes)."""
    from evo0_eval.store.reads.report_counts import aggregate
    from evo0_eval.store.schema.db import open_store

    store = open_store(db, create=False)
    try:
        with store.session() as s:
            t = time.perf_counter()
            aggregate(s, [1], stages=True)
            return time.perf_counter() - t
    finally:
        store.close()


def peak_rss_mb(cmd: list[str]) -> float:
    """Peak resident memory of `cmd` alone: a fresh wrapper process waits for it only."""
    out = subprocess.run(
        [sys.executable, "-c", RSS, *cmd],
        check=True,
        capture_output=True,
        text=True,
        cwd=tempfile.gettempdir(),
    ).stdout
    return int(out.split()[-1]) / 1024  # Linux reports KiB


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("total", nargs="?", type=int, default=1_000_000)
    ap.add_argument("--backend", choices=("sqlite", "postgresql"), default="sqlite")
    ap.add_argument("--db", help="an existing database to time (no import)")
    args = ap.parse_args()
    if args.db:
        with tempfile.TemporaryDirectory() as d:
            measure(Path(d), args.db)
        return
    per_cell = max(1, args.total // (2 * (len(TASKS) * (LEVELS + 2) - 1)))
    server = None
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.backend == "postgresql":
            from tests.pg import start_server  # the tests' throw-away server

            server = start_server()
            db = server.fresh_url(migrated=False)
        else:
            db = str(tmp / "bench.db")
        try:
            run(tmp, db, per_cell, args.backend)
        finally:
            if server is not None:
                server.stop()


def run(tmp: Path, db: str, per_cell: int, backend: str) -> None:
    cli = [sys.executable, "-m", "evo0_eval"]
    (tmp / "bench.yaml").write_text(protocol(per_cell))
    t = time.perf_counter()
    rows = write_trials(tmp / "trials.csv", per_cell)
    print(f"{backend}: wrote {rows} trials to CSV in {time.perf_counter() - t:.1f} s")
    s = timed(
        [*cli, "import", str(tmp / "trials.csv"), "--protocol", str(tmp / "bench.yaml"), "--db", db]
    )
    print(f"import (CLI): {s:.1f} s ({rows / s:,.0f} trials/s; goal 15 s at 1M)")
    measure(tmp, db)


def measure(tmp: Path, db: str) -> None:
    from benches.report_statements import breakdown

    cli = [sys.executable, "-m", "evo0_eval"]
    raw = min(raw_seconds(db) for _ in range(3))
    print(f"raw GROUP BY over trials alone: best {raw:.3f} s of 3")
    counts = min(counts_seconds(db) for _ in range(3))
    print(
        f"report counts (store.reads.report_counts.aggregate, in-process): best {counts:.3f} s = "
        f"{counts / raw:.1f}x the raw GROUP BY"
    )
    breakdown(db, raw)
    report = [
        *cli,
        "report",
        "--db",
        db,
        "--campaign",
        "1",
        "--format",
        "json",
        "--out",
        str(tmp / "out.json"),
    ]
    wall = min(timed(report) for _ in range(2))
    rss = peak_rss_mb(report)
    print(
        f"report --format json (CLI): {wall:.2f} s = {wall / raw:.1f}x the raw GROUP BY "
        f"(goal 2x); peak RSS {rss:.0f} MB (goal 500 MB)"
    )


if __name__ == "__main__":
    main()
