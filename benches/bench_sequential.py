"""Sequential stopping: power and mean pairs of the anytime and group-sequential rules
against the fixed-n Boschloo test at n_max, and the rule's evaluation time per pair.

20,000 simulated cells per setting (independent outcomes within a pair); fixed-n power is
the exact power of the report's two-sided Boschloo test with n_max trials per arm
(evo0_eval.stats.power). Timing: `stopping.settle` after every stored outcome of a
50-pair SQLite campaign (store read + replay + the decision write), and the pure replay.
Goal: p99 per pair <= 5 ms.

    PYTHONPATH=$PWD python benches/bench_sequential.py [REPS]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evo0_eval.stats import sequential as sq
from evo0_eval.stats.power import exact_power
from evo0_eval.stats.sequential_sim import anytime_exact, simulate

SETTINGS = [(0.3, 0.3), (0.3, 0.6), (0.3, 0.8), (0.6, 0.9)]
PROTO = """\
name: bench
version: 1
seed: 2
policies: {baseline: pi0, compare: [evo0]}
stopping: {rule: RULE, n_max: 50}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 50}
"""


def table(reps: int) -> None:
    print("| baseline | compared | n_max | rule | power | mean pairs | fixed-n Boschloo power |")
    print("|---|---|---|---|---|---|---|")
    for n_max in (20, 50):
        for p1, p2 in SETTINGS:
            fixed = exact_power(p1, p2, n_max)
            for rule in ("anytime", "group-sequential"):
                sim = simulate(p1, p2, n_max, rule=rule, reps=reps, seed=1)
                exact = ""
                if rule == "anytime":
                    rej, pairs = anytime_exact(p1, p2, n_max)
                    exact = f" (exact {rej:.3f}, {pairs:.1f})"
                print(
                    f"| {p1} | {p2} | {n_max} | {rule} | {sim.reject_rate:.3f}{exact} | "
                    f"{sim.mean_pairs:.1f} | {fixed:.3f} |"
                )


def timing(rule: str) -> tuple[float, float, float]:
    """(wall p50, wall p99, CPU p99, CPU of the decision write) ms of `settle` per stored
    outcome over a 50-pair campaign (p = 0.5): CPU time too, because a loaded machine
    preempts the wall clock. The call that writes the decision is reported apart."""
    from evo0_eval import stopping
    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.scoring import Outcome
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes import lookups, outcome_versions

    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(PROTO.replace("RULE", rule).replace("futility: true", ""))
        store = open_store(str(Path(tmp) / "b.db"))
        camp = open_campaign(store, load_protocol(path))
        times, stop_ms = [], (float("nan"), float("nan"))
        with store.session() as s:
            for t in lookups.pending_trials(s, camp.id):
                if t.status != "pending":
                    continue
                outcome_versions.record_outcome(
                    s, t, Outcome(success=bool(rng.random() < 0.5)), "bench"
                )
                t0, c0 = time.perf_counter(), time.process_time()
                lines = stopping.settle(
                    s,
                    camp.id,
                    camp.protocol,
                    operator="bench",
                    touched=((t.task, t.condition, t.level), t.pair),
                )
                ms = ((time.perf_counter() - t0) * 1000, (time.process_time() - c0) * 1000)
                if any("continue" not in ln for ln in lines):
                    stop_ms = ms  # the one decision write per cell, reported apart
                else:
                    times.append(ms)
    wall, cpu = np.array(times).T
    return (
        float(np.percentile(wall, 50)),
        float(np.percentile(wall, 99)),
        float(np.percentile(cpu, 99)),
        stop_ms[1],
    )


def replay_timing() -> tuple[float, float]:
    """(wall p99, CPU p99) ms of replaying the anytime rule over a <= 50-pair prefix."""
    rng = np.random.default_rng(1)
    signs = list(rng.choice([-1, 0, 1], size=50))
    sq.anytime_threshold(50, 0.05)
    times = []
    for n in range(1, 51):
        for _ in range(20):
            t0, c0 = time.perf_counter(), time.process_time()
            sq.run_anytime(signs[:n], 50, 0.05, futility=False)
            times.append(((time.perf_counter() - t0) * 1000, (time.process_time() - c0) * 1000))
    wall, cpu = np.array(times).T
    return float(np.percentile(wall, 99)), float(np.percentile(cpu, 99))


def main() -> None:
    reps = int(sys.argv[1]) if len(sys.argv) > 1 else 20_000
    print(f"{reps} simulated cells per row, alpha 0.05 two-sided\n")
    table(reps)
    print()
    sq.gs_boundaries((0.5, 1.0), 0.05, "obrien-fleming")  # scipy import and first solve
    sq.anytime_threshold(50, 0.05)  # calibrated once per process (a run does it before trial 1)
    for rule in ("anytime", "group-sequential"):
        p50, p99, cpu99, stop = timing(rule)
        print(
            f"settle per stored outcome ({rule}, 50-pair SQLite campaign, incl. the store "
            f"read): wall p50 {p50:.2f} ms, p99 {p99:.2f} ms; CPU p99 {cpu99:.2f} ms "
            f"(goal p99 <= 5 ms); the decision write (once per cell): CPU {stop:.1f} ms"
        )
    wall, cpu = replay_timing()
    print(f"pure anytime replay over <= 50 pairs: wall p99 {wall:.3f} ms, CPU p99 {cpu:.3f} ms")


if __name__ == "__main__":
    main()
