"""Before vs after a change, in the same run: `evo0-eval --help` cold start and the operator
step (score entered -> next trial shown), for two source trees, interleaved so both share the
machine's noise. Usage: python benches/bench_before_after.py BEFORE_TREE [AFTER_TREE]
(AFTER_TREE defaults to this checkout; make BEFORE_TREE with `git worktree add DIR REV`).
Prints medians and the after/before ratio."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROUNDS = int(os.environ.get("BENCH_ROUNDS", "10"))
OP_TRIALS = os.environ.get("BENCH_TRIALS", "300")


def _env(tree: Path) -> dict:
    return {**os.environ, "PYTHONPATH": str(tree)}


def help_time(tree: Path) -> float:
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "evo0_eval", "--help"],
        check=True,
        capture_output=True,
        env=_env(tree),
    )
    return time.perf_counter() - t


def operator_p50_p99(tree: Path, bench: Path) -> tuple[float, float]:
    out = subprocess.run(
        [sys.executable, str(bench)],
        check=True,
        capture_output=True,
        text=True,
        env={**_env(tree), "BENCH_TRIALS": OP_TRIALS},
    ).stdout
    line = next(x for x in out.splitlines() if x.startswith("score entered"))
    nums = [float(w) for w in line.replace("ms", " ").split() if w.replace(".", "").isdigit()]
    return nums[0], nums[1]


def main() -> None:
    before = Path(sys.argv[1]).resolve()
    after = Path(sys.argv[2]).resolve() if len(sys.argv) > 2 else Path(__file__).parents[1]
    helps = {before: [], after: []}
    for _ in range(ROUNDS):
        for tree in (before, after):
            helps[tree].append(help_time(tree))
    ops = {before: [], after: []}
    for _ in range(2):
        for tree in (before, after):  # each tree's own bench script drives its own CLI
            ops[tree].append(operator_p50_p99(tree, tree / "benches" / "bench_operator.py"))
    hb, ha = statistics.median(helps[before]), statistics.median(helps[after])
    print(
        f"--help median: before {hb * 1000:.0f} ms, after {ha * 1000:.0f} ms, "
        f"ratio {ha / hb:.2f}x ({ROUNDS} runs each, interleaved)"
    )
    for i, name in enumerate(("p50", "p99")):
        b = statistics.median(o[i] for o in ops[before])
        a = statistics.median(o[i] for o in ops[after])
        print(
            f"operator step {name}: before {b:.2f} ms, after {a:.2f} ms, ratio {a / b:.2f}x "
            f"({OP_TRIALS} trials, 2 runs each)"
        )


if __name__ == "__main__":
    main()
