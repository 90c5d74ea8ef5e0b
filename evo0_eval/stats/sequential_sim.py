"""Monte Carlo of the stopping rules (`stats stopping`, the bench, `plan --power`): how often
a rule rejects and how many pairs it takes, for pairs drawn from a joint law of the two
policies' scores — binary outcomes with true success rates p1 (baseline) and p2 (compared)
and a within-pair correlation rho, or any law over ring scores (`sequential_exact`).

Vectorised over repetitions (numpy): the anytime rule looks up E on the (W, L) grid at
every pair; the group-sequential rule evaluates its statistic at the planned looks only,
with the exact boundaries of each distinct sequence of discordant counts. Both stop at the
first decision or futility exactly as `stats.sequential` does in a campaign. The exact
values (no Monte Carlo noise) are in `sequential_exact`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any

from evo0_eval.stats import sequential as sq
from evo0_eval.stats import sign_sequential as ss
from evo0_eval.stats.betting import BETTING, simulate_betting
from evo0_eval.stats.sequential_exact import anytime_exact, binary_joint

__all__ = ["StoppingSim", "anytime_exact", "expected_pairs", "simulate"]


@dataclass(frozen=True)
class StoppingSim:
    rule: str
    n_max: int
    alpha: float
    p1: float
    p2: float
    reps: int
    seed: int
    reject_rate: float
    mean_pairs: float
    median_pairs: float
    futility: bool
    rho: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def simulate(
    p1: float,
    p2: float,
    n_max: int,
    *,
    rule: str = sq.ANYTIME,
    alpha: float = 0.05,
    reps: int = 20_000,
    seed: int = 1,
    futility: bool = True,
    looks: tuple[float, ...] = (0.5, 1.0),
    spending: str = "obrien-fleming",
    rho: float = 0.0,
    joint: Any | None = None,
) -> StoppingSim:
    """Reject rate, mean and median pairs of `rule` over `reps` simulated cells, each pair
    drawn from `joint` (a law over (baseline score, compared score)) or, without it, binary
    rates p1, p2 with within-pair correlation rho. The cells are simulated CHUNK_PAIRS pairs
    at a time (reps × n_max arrays would not fit for a large n_max)."""
    import numpy as np

    if rule not in (sq.ANYTIME, sq.GROUP_SEQUENTIAL, CURTAIL, BETTING):
        raise ValueError(
            f"unknown rule {rule!r}; expected anytime, group-sequential, curtail or betting"
        )
    law = np.asarray(binary_joint(p1, p2, rho) if joint is None else joint, float)
    cum = np.cumsum(law.ravel()) / law.sum()
    rng = np.random.default_rng(seed)
    rejects, stops = [], []
    step = max(1, CHUNK_PAIRS // n_max)
    for start in range(0, reps, step):
        rows = min(step, reps - start)
        cell = np.minimum(
            np.searchsorted(cum, rng.random((rows, n_max)), side="right"), cum.size - 1
        )
        base, comp = np.divmod(cell, law.shape[1])
        if rule == sq.ANYTIME:
            reject, stop = _anytime(base, comp, n_max, alpha, futility)
        elif rule == CURTAIL:
            reject, stop = _curtail(base, comp, n_max, alpha, futility)
        elif rule == BETTING:  # the score difference over the top score (rings: max)
            x = (comp - base) / max(1, law.shape[1] - 1)
            reject, stop, _ = simulate_betting(x, alpha, futility)
        else:
            reject, stop = _group_sequential(base, comp, n_max, alpha, futility, looks, spending)
        rejects.append(reject)
        stops.append(stop)
    reject, stop = np.concatenate(rejects), np.concatenate(stops)
    return StoppingSim(
        rule,
        n_max,
        alpha,
        p1,
        p2,
        reps,
        seed,
        float(reject.mean()),
        float(stop.mean()),
        float(np.median(stop)),
        futility,
        rho,
    )


CHUNK_PAIRS = 1_000_000  # simulated pairs held at once (a few arrays of this many elements)


def _first(mask: Any) -> tuple[Any, Any]:
    """Index of the first True per row (n columns when none) and whether any was True."""
    import numpy as np

    hit = mask.any(axis=1)
    return np.where(hit, mask.argmax(axis=1), mask.shape[1]), hit


CURTAIL = "curtail"


def _curtail(base: Any, comp: Any, n_max: int, alpha: float, futility: bool) -> tuple[Any, Any]:
    """The curtailed fixed sign test (`stats.curtail`), vectorised: at pair n with r pairs
    left, decided when even r losses (wins) leave the fixed test rejecting for (against)."""
    import numpy as np

    from evo0_eval.stats.curtail import fixed_verdict

    rej = np.zeros((n_max + 1, n_max + 1), dtype=np.int8)  # fixed verdict at (W, L)
    for a in range(n_max + 1):
        for b in range(n_max + 1 - a):
            rej[a, b] = fixed_verdict(a, b, alpha)
    w = np.cumsum(comp > base, axis=1)
    l = np.cumsum(base > comp, axis=1)
    r = n_max - np.arange(1, n_max + 1)[None, :]
    decided = (rej[w, l + r] == 1) | (rej[w + r, l] == -1)
    stopped = decided | ((rej[w + r, l] != 1) & (rej[w, l + r] != -1)) if futility else decided
    idx, _ = _first(stopped)
    rows = np.arange(len(idx))
    at = np.minimum(idx, n_max - 1)
    return (idx < n_max) & decided[rows, at], np.minimum(idx + 1, n_max)


def _anytime(base: Any, comp: Any, n_max: int, alpha: float, futility: bool) -> tuple[Any, Any]:
    import numpy as np

    log_c = np.log(sq.anytime_threshold(n_max, alpha)) - sq.EPS
    if n_max <= sq.ANYTIME_EXACT_MAX:  # the cached grid: a lookup per pair
        grid = np.where(np.isfinite(sq.log_e_grid(n_max)), sq.log_e_grid(n_max), -np.inf)

        def log_e(w: Any, l: Any) -> Any:
            return grid[w, l]
    else:  # no (n_max + 1)² grid: E from a table of log-factorials (w + l <= n_max here)
        from scipy.special import gammaln

        lg = gammaln(np.arange(n_max + 2) + 1.0)  # lg[k] = log k!

        def log_e(w: Any, l: Any) -> Any:
            return (w + l) * sq.LOG2 + lg[w] + lg[l] - lg[w + l + 1]

    w = np.cumsum(comp > base, axis=1)
    l = np.cumsum(base > comp, axis=1)
    decided = log_e(w, l) >= log_c
    stopped = decided.copy()
    if futility:
        r = n_max - np.arange(1, n_max + 1)[None, :]
        best = np.maximum(log_e(w + r, l), log_e(w, l + r))
        stopped |= best < log_c
    idx, _ = _first(stopped)
    rows = np.arange(len(idx))
    at = np.minimum(idx, n_max - 1)
    reject = (idx < n_max) & decided[rows, at]
    return reject, np.minimum(idx + 1, n_max)


def _group_sequential(
    base: Any,
    comp: Any,
    n_max: int,
    alpha: float,
    futility: bool,
    looks: tuple[float, ...],
    spending: str,
) -> tuple[Any, Any]:
    """The rule of `sequential.run_group_sequential` over every row: at each look the
    boundary of each distinct sequence of discordant counts so far (one exact step of its
    parent's null state), then futility as the replay judges it."""
    import numpy as np

    at = sq.look_pairs(tuple(looks), n_max)
    spend = tuple(sq.spent(n / n_max, alpha, spending) for n in at)
    w, l = np.cumsum(comp > base, axis=1), np.cumsum(base > comp, axis=1)
    cols = np.asarray(at) - 1
    disc, lead = (w + l)[:, cols], np.abs(w - l)[:, cols]
    reps = base.shape[0]
    stop = np.full(reps, n_max)
    reject = np.zeros(reps, bool)
    live = np.ones(reps, bool)
    nodes: dict[tuple[int, ...], ss.Node] = {(): ss.node((), ())}
    for k, n in enumerate(at):
        rows = np.flatnonzero(live)
        if not len(rows):
            break
        seqs, inv = np.unique(disc[rows, : k + 1], axis=0, return_inverse=True)
        now = {}
        for u in seqs.tolist():
            now[tuple(u)] = ss.step(nodes[tuple(u[:-1])], u[-1], spend[k])
        nodes = now
        bounds = np.array([now[tuple(u)].bounds[-1] for u in seqs.tolist()])[inv.reshape(-1)]
        cross = lead[rows, k] >= bounds
        reject[rows[cross]] = True
        stop[rows[cross]] = n
        live[rows[cross]] = False
        if futility and k + 1 < len(at):
            rest = rows[~cross]
            fut = _futile(lead[rest, k], disc[rest, k], n, at[k + 1 :], spend[k + 1 :])
            stop[rest[fut]] = n
            live[rest[fut]] = False
    return reject, stop


def _futile(lead: Any, disc: Any, n: int, later: tuple[int, ...], spend: tuple[float, ...]) -> Any:
    """`sign_sequential.futile` per row: no later look reachable with every remaining pair
    discordant in the leader's direction."""
    import numpy as np

    reachable = np.zeros(len(lead), bool)
    for m, a in zip(later, spend):
        r = m - n
        values, inv = np.unique(disc + r, return_inverse=True)
        fb = np.array([ss.fixed_bound(int(v), a) for v in values])[inv.reshape(-1)]
        reachable |= lead + r >= fb
    return ~reachable


def expected_pairs(
    p1: float,
    p2: float,
    n_max: int,
    *,
    rule: str = sq.ANYTIME,
    alpha: float = 0.05,
    reps: int = 4000,
    seed: int = 1,
    **options: Any,
) -> dict[str, Any]:
    """For `plan --power`: the mean pairs a cell takes under the stated effect, and the
    pairs saved against running all n_max, with the rule's power. `options`: the protocol's
    futility, looks and spending, passed to `simulate`. Memoised: the cells of a protocol
    share a few (n_max, alpha, rule) and each simulation is the same."""
    return dict(_expected(p1, p2, n_max, rule, alpha, reps, seed, tuple(sorted(options.items()))))


@lru_cache(maxsize=256)
def _expected(
    p1: float,
    p2: float,
    n_max: int,
    rule: str,
    alpha: float,
    reps: int,
    seed: int,
    options: tuple[Any, ...],
) -> tuple[Any, ...]:
    sim = simulate(p1, p2, n_max, rule=rule, alpha=alpha, reps=reps, seed=seed, **dict(options))
    return (
        ("rule", rule),
        ("n_max", n_max),
        ("mean_pairs", sim.mean_pairs),
        ("pairs_saved", n_max - sim.mean_pairs),
        ("power", sim.reject_rate),
    )
