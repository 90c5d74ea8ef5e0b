"""The stopping rules' size over the audit's grid (issue 22): every setting a lab meets, exact
and by Monte Carlo through the same rule code a campaign replays.

Grid: binary cells with the common success rate p0 near 0, 0.3, 0.5 and near 1, each with the
within-pair correlation rho from the most negative feasible value to 0.5 (so the discordance
d = 2 p0 (1 - p0) (1 - rho) reaches 1 at p0 = 0.5, rho = -1); ring-scored cells with uniform
and realistic ring distributions under independence, a comonotone mixture (rho 0.5) and the
antitone coupling (rho -1, the most discordant); n_max 10, 20 and 50. Rules: anytime (the
conditional sign rule calibrated at d = 1), group-sequential O'Brien-Fleming and Pocock at
looks (0.5, 1) (binary only: `validate` refuses it on ring cells). `exact` is the dynamic
programme / enumeration of `stats.sequential_exact`; `MC` is REPS simulated cells of
`stats.sequential_sim` with its standard error; `old anytime` is the size the threshold
calibrated at d = 1/2 (the rule before issue 22) has at that d, without futility. Then the
worst case over every possible sequence of discordant counts (the supremum over all laws).

    PYTHONPATH=$PWD python benches/bench_stopping_validity.py [REPS]   (default 20000)
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evo0_eval.stats import sequential as sq
from evo0_eval.stats.sequential_exact import (
    anytime_exact,
    binary_joint,
    gs_exact,
    gs_worst_case,
    rho_range,
    ring_joint,
    win_loss,
)
from evo0_eval.stats.sequential_sim import simulate

ALPHA = 0.05
N_MAX = (10, 20, 50)
RINGS = {
    "uniform 0-5": [1 / 6] * 6,
    "realistic 0-5": [0.30, 0.05, 0.10, 0.15, 0.20, 0.20],
}
RULES = (("anytime", None), ("group-sequential", "obrien-fleming"), ("group-sequential", "pocock"))


def binary_settings() -> list[tuple[str, float, object]]:
    out = []
    for p in (0.02, 0.3, 0.5, 0.98):
        lo, _ = rho_range(p, p)
        for rho in sorted({lo, *(r for r in (-0.5, -0.2) if r > lo), 0.0, 0.5}):
            out.append((f"binary p0 {p}", rho, binary_joint(p, p, rho)))
    return out


def ring_settings() -> list[tuple[str, float, object]]:
    return [
        (name, rho, ring_joint(probs, rho=rho))
        for name, probs in RINGS.items()
        for rho in (-1.0, 0.0, 0.5)
    ]


def old_anytime(n_max: int, d: float) -> float:
    return sq.crossing_size(sq.anytime_threshold(n_max, ALPHA, 0.5), n_max, min(d, 1.0))


def row(name: str, rho: float, law, n_max: int, rule: str, spending, reps: int) -> tuple:
    pw, pl = win_loss(law)
    if rule == "anytime":
        exact, pairs = anytime_exact(0, 0, n_max, ALPHA, joint=law)
        label = "anytime"
    else:
        res = gs_exact(pw, pl, n_max, alpha=ALPHA, spending=spending)
        assert res is not None  # two looks: a few hundred sequences
        exact, pairs = res
        label = f"GS {'OBF' if spending == 'obrien-fleming' else 'Pocock'}"
    sim = simulate(0, 0, n_max, rule=rule, alpha=ALPHA, reps=reps, seed=n_max, joint=law,
                   spending=spending or "obrien-fleming")  # fmt: skip
    se = math.sqrt(max(sim.reject_rate * (1 - sim.reject_rate), 1e-12) / reps)
    old = f"{old_anytime(n_max, pw + pl):.4f}" if rule == "anytime" else ""
    print(
        f"| {name} | {rho:+.3f} | {pw + pl:.3f} | {n_max} | {label} | {exact:.4f} | "
        f"{sim.reject_rate:.4f} ± {se:.4f} | {pairs:.1f} | {old} |"
    )
    return exact, sim.reject_rate, se


def worst_cases() -> list[float]:
    print("\n| rule | looks | n_max | worst-case size over every discordance pattern |")
    print("|---|---|---|---|")
    out = []
    for n_max in N_MAX:
        w = sq.crossing_size(sq.anytime_threshold(n_max, ALPHA), n_max, 1.0)
        out.append(w)
        print(f"| anytime | every pair | {n_max} | {w:.6f} (d = 1) |")
    for looks in ((0.5, 1.0), (0.25, 0.5, 0.75, 1.0)):
        for spending in ("obrien-fleming", "pocock"):
            for n_max in N_MAX:
                res = gs_worst_case(n_max, ALPHA, looks, spending)
                if res is None:
                    continue
                out.append(res[0])
                print(
                    f"| GS {spending} | {', '.join(map(str, looks))} | {n_max} | "
                    f"{res[0]:.6f} (discordant counts {res[1]}) |"
                )
    return out


def main(reps: int) -> None:
    print(f"alpha {ALPHA}, {reps} Monte Carlo cells per setting\n")
    print(
        "| cell | rho | d | n_max | rule | exact size | MC size ± SE | exact mean pairs | old anytime |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    exact_max, mc_max = 0.0, (0.0, 0.0)
    for name, rho, law in binary_settings() + ring_settings():
        rules = RULES if name.startswith("binary") else RULES[:1]
        for n_max in N_MAX:
            for rule, spending in rules:
                e, mc, se = row(name, rho, law, n_max, rule, spending, reps)
                exact_max = max(exact_max, e)
                mc_max = max(mc_max, (mc, se))
    worst = max(worst_cases())
    print(
        f"\nmax exact size over the grid {exact_max:.6f}; max Monte Carlo size {mc_max[0]:.4f}"
        f" ± {mc_max[1]:.4f}; worst case over every discordance pattern {worst:.6f} "
        f"(alpha {ALPHA})"
    )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20_000)
