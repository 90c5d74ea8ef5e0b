"""Three or more policies: all pairwise comparisons, a compact letter display and a ranking.

- `compact_letters`: the insert-and-absorb algorithm of Piepho (2004), "An algorithm for a
  letter-based representation of all-pairwise comparisons", J. Comput. Graph. Stat. 13(2),
  456-466. Policies that share a letter are not significantly different.
- `btd_fit`: Bradley-Terry with ties as in Davidson (1970), "On extending the Bradley-Terry
  model to accommodate ties in paired comparison experiments", JASA 65(329), 317-328:
  P(i beats j) = pi_i / D, P(tie) = nu * sqrt(pi_i pi_j) / D, D = pi_i + pi_j + nu sqrt(pi_i pi_j).
  Fitted by maximum likelihood with scipy.optimize; strengths are log pi centred to mean 0.
  A policy that never loses (or never wins) has no finite MLE, so log-strengths are bounded
  at +-STRENGTH_BOUND (constrained ML) and the report says when a bound is reached.
- `btd_bootstrap`: percentile CI by resampling initial-condition blocks (an explicit seeded
  numpy Generator), so the interval reflects the campaign's own initial conditions.

A block is one initial condition of one cell in which every policy ran exactly once; its row
holds each policy's binary outcome. From blocks, per pair: wins, losses and ties (both
succeeded or both failed), which is exactly what Davidson's model takes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

STRENGTH_BOUND = 8.0
LOG_NU_BOUNDS = (-12.0, 6.0)


def compact_letters(order: Sequence[str], different: set[frozenset[str]]) -> dict[str, str]:
    """Letters per policy from the significantly different pairs (Piepho 2004).

    Insert: every column (a set of mutually non-different policies, starting with all of
    them) holding both members of a different pair is split into one without each member.
    Absorb: a column contained in another is dropped. Letters follow `order` (e.g. by rank):
    the column holding the earliest policy gets 'a'."""
    columns: list[frozenset[str]] = [frozenset(order)]
    for pair in sorted(different, key=lambda p: sorted(order.index(x) for x in p)):
        a, b = sorted(pair, key=order.index)
        split = []
        for col in columns:
            split.extend([col - {a}, col - {b}] if a in col and b in col else [col])
        columns = _absorb(split)
    rank = {name: i for i, name in enumerate(order)}
    columns.sort(key=lambda c: sorted(rank[x] for x in c))
    letters = {name: "" for name in order}
    for i, col in enumerate(columns):
        for name in col:
            letters[name] += _letter(i)
    return letters


def _absorb(columns: list[frozenset[str]]) -> list[frozenset[str]]:
    unique = list(dict.fromkeys(c for c in columns if c))
    return [c for c in unique if not any(c < other for other in unique)]


def _letter(i: int) -> str:
    return chr(ord("a") + i) if i < 26 else f"{chr(ord('a') + i % 26)}{i // 26}"


def pair_counts(blocks: Any, weights: Any = None) -> tuple[Any, Any]:
    """(wins, ties) k×k matrices from an n×k 0/1 block matrix: wins[i, j] counts blocks where
    i succeeded and j failed; ties[i, j] blocks where both had the same outcome."""
    import numpy as np

    x = np.asarray(blocks, dtype=float)
    w = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=float)
    wins = (x * w[:, None]).T @ (1 - x)
    ties = (x * w[:, None]).T @ x + ((1 - x) * w[:, None]).T @ (1 - x)
    np.fill_diagonal(ties, 0)
    return wins, ties


def btd_loglik(theta: Any, log_nu: float, wins: Any, ties: Any) -> float:
    """Davidson's log-likelihood at log-strengths `theta` and tie parameter exp(log_nu)."""
    import numpy as np

    theta = np.asarray(theta, dtype=float)
    wins, ties = np.asarray(wins, dtype=float), np.asarray(ties, dtype=float)
    i, j = np.triu_indices(len(theta), 1)
    w_ij, w_ji, t = wins[i, j], wins[j, i], ties[i, j]
    tie_term = log_nu + 0.5 * (theta[i] + theta[j])
    log_d = np.logaddexp(np.logaddexp(theta[i], theta[j]), tie_term)
    return float(
        np.sum(w_ij * theta[i] + w_ji * theta[j] + t * tie_term - (w_ij + w_ji + t) * log_d)
    )


@dataclass(frozen=True)
class BTDFit:
    strengths: tuple[float, ...]  # log pi, centred to mean 0
    nu: float
    at_bound: bool


def btd_fit(wins: Any, ties: Any) -> BTDFit:
    """Maximum-likelihood Davidson fit; theta_0 is fixed at 0 (identifiability), then centred."""
    import numpy as np
    from scipy.optimize import minimize

    wins, ties = np.asarray(wins, dtype=float), np.asarray(ties, dtype=float)
    k = len(wins)
    if k < 2:
        raise ValueError("a ranking needs at least two policies")

    i, j = np.triu_indices(k, 1)
    w_ij, w_ji, t = wins[i, j], wins[j, i], ties[i, j]
    n_ij = w_ij + w_ji + t

    def negll(z: Any) -> tuple[float, Any]:
        """−log-likelihood and its gradient (analytic: the optimiser then needs one
        evaluation per step instead of k + 1 for finite differences)."""
        theta, log_nu = np.concatenate([[0.0], z[:-1]]), z[-1]
        tie_term = log_nu + 0.5 * (theta[i] + theta[j])
        log_d = np.logaddexp(np.logaddexp(theta[i], theta[j]), tie_term)
        ll = np.sum(w_ij * theta[i] + w_ji * theta[j] + t * tie_term - n_ij * log_d)
        p_i, p_j, p_t = (np.exp(v - log_d) for v in (theta[i], theta[j], tie_term))
        g_theta = np.zeros(k)  # d ll / d theta: observed minus expected, per side
        np.add.at(g_theta, i, w_ij + 0.5 * t - n_ij * (p_i + 0.5 * p_t))
        np.add.at(g_theta, j, w_ji + 0.5 * t - n_ij * (p_j + 0.5 * p_t))
        g_nu = np.sum(t - n_ij * p_t)
        return -float(ll), -np.concatenate([g_theta[1:], [g_nu]])

    bounds = [(-STRENGTH_BOUND, STRENGTH_BOUND)] * (k - 1) + [LOG_NU_BOUNDS]
    res = minimize(
        negll,
        np.zeros(k),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"ftol": 1e-11, "gtol": 1e-7, "maxiter": 500},
    )
    theta = np.concatenate([[0.0], res.x[:-1]])
    # a policy that never wins or never loses has no finite MLE (it runs to the bound)
    at_bound = bool(np.any(wins.sum(1) == 0) or np.any(wins.sum(0) == 0))
    theta = theta - theta.mean()
    return BTDFit(tuple(float(t) for t in theta), float(math.exp(res.x[-1])), at_bound)


def btd_bootstrap(
    blocks: Any, *, rng: Any, resamples: int = 400, level: float = 0.95
) -> list[tuple[float, float]]:
    """Percentile interval of each log-strength over resampled blocks (initial conditions)."""
    import numpy as np

    x = np.asarray(blocks, dtype=float)
    n = len(x)
    draws = np.empty((resamples, x.shape[1]))
    for b in range(resamples):
        counts = np.bincount(rng.integers(0, n, n), minlength=n)
        draws[b] = btd_fit(*pair_counts(x, counts)).strengths
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(draws, [tail, 100 - tail], axis=0)
    return [(float(a), float(b)) for a, b in zip(low, high)]


def pairwise_mcnemar(
    blocks: Any, names: Sequence[str]
) -> list[tuple[str, str, int, int, int, float]]:
    """Every pair (a, b) in `names` order: (a, b, a-only wins, b-only wins, ties, exact p)."""
    from scipy.stats import binomtest

    wins, ties = pair_counts(blocks)
    out: list[tuple[str, str, int, int, int, float]] = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            b, c = int(wins[i][j]), int(wins[j][i])
            out.append(
                (
                    names[i],
                    names[j],
                    b,
                    c,
                    int(ties[i][j]),
                    float(binomtest(b, b + c, 0.5).pvalue) if b + c else 1.0,
                )
            )
    return out
