"""Report on a 1,000,000-trial campaign vs a raw SQL GROUP BY of the same counts, same DB,
same run.

Builds the campaign with `evo0-eval import` (5 tasks, one ring-scored, x 10 condition levels,
one staged, 2 policies x 10,000 trials per cell), then times `report` as json, csv and table:
the whole CLI process (interpreter start and imports included) and the report alone
in-process (aggregate + statistics + rendering). The raw query is plain sqlite3 over the same
tables giving n, successes, invalid trials, ring histograms and stage passes.
Goals: report <= 3 s and <= 2x the raw GROUP BY. The schema's `ix_trials_cell` index (migration
0002) is the one the report's GROUP BY is shaped for.   Usage: python benches/bench_report.py [N]
"""

from __future__ import annotations

import csv
import io
import random
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TASKS = ("ring", "t1", "t2", "t3", "t4")
LEVELS = 9  # shift levels; with base and the staged distractor: 54 cells

RAW = """
SELECT t.task, t.condition, t.level, t.policy, t.status, o.success, o.score, COUNT(*)
FROM trials t LEFT JOIN outcomes o ON o.id = t.outcome_id
WHERE t.campaign_id = ? GROUP BY 1, 2, 3, 4, 5, 6, 7
"""
RAW_STAGES = """
SELECT t.task, t.condition, t.level, t.policy, s.position, SUM(s.passed)
FROM outcome_stages s CROSS JOIN outcomes o CROSS JOIN trials t
WHERE o.id = s.outcome_id AND t.id = o.trial_id AND t.outcome_id = o.id
AND t.campaign_id = ? AND t.status = 'done' GROUP BY 1, 2, 3, 4, 5
"""


def protocol(per_cell: int) -> str:
    levels = "\n".join(f"      - {{id: l{i}, title: Level {i}, magnitude: {i}, unit: mm}}"
                       for i in range(1, LEVELS + 1))
    tasks = "\n".join(
        f"  - {{id: {t}, title: Task {t}, instruction: do {t}, trials: {per_cell}"
        + (", score: {kind: rings, max: 5}}" if t == "ring" else "}") for t in TASKS)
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
        w.writerow(("task", "condition", "level", "initial", "policy", "success", "score",
                    "stages", "operator"))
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
                            out = ("y" if b else "n", "",
                                   f"picked={'y' if a else 'n'},placed={'y' if b else 'n'}")
                        else:
                            out = ("y" if rng.random() < p else "n", "", "")
                        w.writerow((task, cond, level, i + 1, policy, *out, "bench"))
                        rows += 1
    return rows


def timed(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def raw_seconds(db: Path) -> float:
    con = sqlite3.connect(db)
    t = time.perf_counter()
    con.execute(RAW, (1,)).fetchall()
    con.execute(RAW_STAGES, (1,)).fetchall()
    elapsed = time.perf_counter() - t
    con.close()
    return elapsed


def in_process(db: Path, fmt: str, out: Path) -> float:
    import numpy as np

    from evo0_eval.report.collect import collect_report
    from evo0_eval.report.render.output import write_report
    from evo0_eval.store.db import open_store
    from evo0_eval.store.queries import ReportQueries

    t = time.perf_counter()
    store = open_store(str(db), create=False)
    with store.session() as s:
        source = ReportQueries(s)
        report = collect_report(source, source.campaigns([1]), baseline=None,
                                rng=np.random.default_rng(0))
    write_report(report, fmt, out if fmt != "table" else None, io.StringIO())
    elapsed = time.perf_counter() - t
    store.close()
    return elapsed


def main() -> None:
    total = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    per_cell = max(1, total // (2 * (len(TASKS) * (LEVELS + 2) - 1)))
    cli = [sys.executable, "-m", "evo0_eval"]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        (tmp / "bench.yaml").write_text(protocol(per_cell))
        t = time.perf_counter()
        rows = write_trials(tmp / "trials.csv", per_cell)
        print(f"wrote {rows} trials to CSV in {time.perf_counter() - t:.1f} s")
        db = tmp / "bench.db"
        s = timed([*cli, "import", str(tmp / "trials.csv"), "--protocol", str(tmp / "bench.yaml"),
                   "--db", str(db)])
        print(f"import: {s:.1f} s ({rows / s:,.0f} trials/s)")
        raw = [raw_seconds(db) for _ in range(3)]
        print(f"raw SQL GROUP BY (sqlite3): best {min(raw):.3f} s of {len(raw)}")
        formats(cli, db, tmp, min(raw), ("json", "csv", "table"))


def formats(cli: list[str], db: Path, tmp: Path, raw: float, names: tuple[str, ...]) -> None:
    for fmt in names:
        wall = min(timed([*cli, "report", "--db", str(db), "--campaign", "1", "--format", fmt,
                          "--out", str(tmp / "out")]) for _ in range(2))
        inproc = min(in_process(db, fmt, tmp / "out") for _ in range(2))
        print(f"report --format {fmt:5}: CLI {wall:.2f} s, in-process {inproc:.2f} s, "
              f"ratio to raw {inproc / raw:.2f}x (CLI {wall / raw:.2f}x)")


if __name__ == "__main__":
    main()
