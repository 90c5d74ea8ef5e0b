"""Issue 23 item 1's goal, exact: on each Table I binary cell's published rates, the design
`plan --design` recommends against the fixed 80 %-power paired design (exact sign test at
the smallest n reaching 80 %), at alpha 0.05 per cell: power, expected pairs under H1 and
averaged over H0 and H1, the saving, and Wald's lower bound on the expected pairs under H1
of any valid test with that size and power (`stats.designs.wald_bound`), which says how
much saving is possible at all. Goal: >= 30 % fewer under H1 and averaged.

    .venv/bin/python benches/bench_designs.py [--objective h1|average|minimax]
"""

from __future__ import annotations

import argparse

from evo0_eval.report.tables.reference import load_reference, reference_rows
from evo0_eval.stats.designs import search


def table_i_cells() -> list[tuple[str, float, float]]:
    rows = [r for r in reference_rows(load_reference()) if r.table == "realworld"]
    rates: dict[str, dict[str, float]] = {}
    for r in rows:
        if r.metric == "success":
            rates.setdefault(r.task, {})[r.policy] = r.value
    return [(task, v["pi0"], v["evo0"]) for task, v in rates.items()]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objective", default="average")
    ap.add_argument("--alpha", type=float, default=0.05)
    args = ap.parse_args()
    head = (
        f"{'cell':<14} {'p1':>5} {'p2':>5} | {'fixed n':>7} {'power':>6} | "
        f"{'recommended':<34} {'n_max':>5} {'power':>6} {'size':>6} {'E H0':>6} {'E H1':>6} | "
        f"{'save H1':>7} {'save avg':>8} | {'Wald H1':>7} {'max save H1':>11} | goal"
    )
    print(f"objective {args.objective}, alpha {args.alpha} per cell, target power 0.8")
    print(head)
    print("-" * len(head))
    for task, p1, p2 in table_i_cells():
        found = search(p1, p2, alpha=args.alpha, objective=args.objective)
        fx, rec, bound = found["fixed"], found["recommended"], found["bound"]
        if fx is None:
            print(f"{task:<14} no fixed design reaches 80 % power")
            continue
        s1 = 1 - rec.ess_h1 / fx.ess_h1
        sa = 1 - (rec.ess_h0 + rec.ess_h1) / (fx.ess_h0 + fx.ess_h1)
        what = rec.rule
        if rec.looks:
            what += (
                f" {len(rec.looks)} looks {rec.spending[:5]} fut={'on' if rec.futility else 'off'}"
            )
        elif rec.futility is not None:
            what += f" fut={'on' if rec.futility else 'off'}"
        best = 1 - bound / fx.ess_h1 if bound else float("nan")
        goal = "met" if s1 >= 0.3 and sa >= 0.3 else "not met"
        print(
            f"{task:<14} {p1:>5.3f} {p2:>5.3f} | {fx.n_max:>7} {fx.power:>6.3f} | "
            f"{what:<34} {rec.n_max:>5} {rec.power:>6.3f} {rec.size:>6.4f} {rec.ess_h0:>6.1f} "
            f"{rec.ess_h1:>6.1f} | {100 * s1:>6.1f}% {100 * sa:>7.1f}% | {bound:>7.1f} "
            f"{100 * best:>10.1f}% | {goal}",
            flush=True,
        )


if __name__ == "__main__":
    main()
