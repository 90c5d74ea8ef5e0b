"""Expected trials to a decision on the paper's centering task (issue 23 section 2): the
betting rule on the partial credit of the rings against the binarised rules, at the same
alpha and power.

Setting (Table I, Task 1, and protocols/reference/evo0-paper.yaml): rings 0..5, pi0 mean
2.9665, Evo-0 mean 3.4335, n = 15. The paper publishes only the means, so each arm's ring law
is ASSUMED Binomial(5, mean / 5) (`stats.ring_power.binomial_rings`); pairs are independent
(rho 0) or share half their ring through the comonotone coupling (rho 0.5, the same initial
condition helping both policies). Two-sided alpha 0.05, target power 0.8.

Rules, each at its smallest n_max reaching 80 % power (searched with 4,000 simulated cells
per n_max, then re-simulated with REPS cells at that n_max, default 20,000):
- betting: the partial-credit e-process on (ring difference) / 5 (`stopping: {rule: betting}`);
- anytime (ring sign): the calibrated sign rule on the sign of the ring difference (what
  `anytime` does on a ring cell);
- anytime (full marks): the calibrated sign rule on a binarised success, ring 5 (the rings
  score's own full-marks success), P = 0.074 vs 0.153 under the assumed laws;
- fixed Brunner-Munzel: the report's fixed ring test, n per arm for 80 % (2,000 cells per n).
`E[pairs] H1` is the mean pairs under the stated laws, `H0` with both arms at pi0's law;
`size` is the simulated reject rate under H0. Then every rule at the paper's n = 15.

    PYTHONPATH=$PWD python benches/bench_ring_trials.py [REPS]   (default 20000)
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evo0_eval.stats import ring_power as rp

ALPHA, TARGET, CAP = 0.05, 0.8, 2000
PI0, EVO0 = rp.binomial_rings(2.9665, 5), rp.binomial_rings(3.4335, 5)


def _full_marks(law: tuple[float, ...]) -> tuple[float, float]:
    return (1 - law[-1], law[-1])


RULES = [
    ("betting (partial credit)", "betting", PI0, EVO0),
    ("anytime (ring sign)", "anytime", PI0, EVO0),
    ("anytime (full marks)", "anytime", _full_marks(PI0), _full_marks(EVO0)),
]


def main(reps: int) -> None:
    t0 = time.perf_counter()
    print(f"centering: rings 0..5, pi0 {rp.ring_mean(PI0):.4f} vs Evo-0 {rp.ring_mean(EVO0):.4f}")
    print(f"alpha {ALPHA}, power {TARGET}, {reps} cells per figure")
    print(f"load average {os.getloadavg()[0]:.1f}\n")
    for rho in (0.0, 0.5):
        print(f"rho {rho}\n")
        print("| rule | n_max | power | size | E[pairs] H1 | E[pairs] H0 | H1 vs full marks |")
        print("|---|---|---|---|---|---|---|")
        rows = []
        for label, rule, base, comp in RULES:
            found = rp.rule_n_max(base, comp, rule, TARGET, ALPHA, rho, cap=CAP)
            if found is None:
                rows.append((label, None))
                continue
            rows.append((label, rp.rule_figures(base, comp, found.n_max, rule, ALPHA, rho, reps)))
        ref = rows[-1][1]
        for label, f in rows:
            if f is None:
                print(f"| {label} | > {CAP} | | | | | |")
                continue
            vs = f"{100 * (f.ess_h1 / ref.ess_h1 - 1):+.0f} %" if ref else "–"
            print(
                f"| {label} | {f.n_max} | {f.power:.3f} | {f.size:.4f} | {f.ess_h1:.1f} | "
                f"{f.ess_h0:.1f} | {vs} |"
            )
        if rho == 0.0:
            n = rp.fixed_n(PI0, EVO0, TARGET, ALPHA)
            pw = rp.fixed_power(PI0, EVO0, n, ALPHA) if n else float("nan")
            print(
                f"| fixed Brunner-Munzel (per arm) | {n} | {pw:.3f} | – | {n} | {n} | "
                + (f"{100 * (n / ref.ess_h1 - 1):+.0f} % |" if ref and n else "– |")
            )
        print()
    print("at the paper's n = 15 (n_max 15, rho 0)\n")
    print("| rule | power | E[pairs] H1 |")
    print("|---|---|---|")
    for label, rule, base, comp in RULES:
        f = rp.rule_figures(base, comp, 15, rule, ALPHA, 0.0, reps)
        print(f"| {label} | {f.power:.3f} | {f.ess_h1:.1f} |")
    print(f"| fixed Brunner-Munzel | {rp.fixed_power(PI0, EVO0, 15, ALPHA):.3f} | 15 |")
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20_000)
