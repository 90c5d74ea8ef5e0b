"""Monte Carlo of the stopping rules (`stats stopping`, the bench, `plan --power`): how often
a rule rejects and how many pairs it takes, for two policies with true success rates p1
(baseline) and p2 (compared) and independent outcomes within a pair.

Vectorised over repetitions (numpy): the anytime rule looks up E on the (W, L) grid at
every pair; the group-sequential rule evaluates its z at the planned looks only. Both stop
at the first decision or futility exactly as `stats.sequential` does in a campaign.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any

from evo0_eval.stats import sequential as sq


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
) -> StoppingSim:
    """Reject rate, mean and median pairs of `rule` over `reps` simulated cells. The cells are
    simulated CHUNK_PAIRS pairs at a time (reps × n_max arrays would not fit for a large
    n_max); below that one chunk draws exactly what it always drew."""
    import numpy as np

    if rule not in (sq.ANYTIME, sq.GROUP_SEQUENTIAL):
        raise ValueError(f"unknown rule {rule!r}; expected anytime or group-sequential")
    rng = np.random.default_rng(seed)
    rejects, stops = [], []
    step = max(1, CHUNK_PAIRS // n_max)
    for start in range(0, reps, step):
        rows = min(step, reps - start)
        base = rng.random((rows, n_max)) < p1
        comp = rng.random((rows, n_max)) < p2
        if rule == sq.ANYTIME:
            reject, stop = _anytime(base, comp, n_max, alpha, futility)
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
    )


CHUNK_PAIRS = 1_000_000  # simulated pairs held at once (a few arrays of this many elements)


def anytime_exact(
    p1: float, p2: float, n_max: int, alpha: float = 0.05, futility: bool = True
) -> tuple[float, float]:
    """(reject rate, mean pairs) of the anytime rule computed exactly, by pushing the
    probability of each (W, L) state one pair at a time (independent outcomes in a pair):
    the Monte Carlo's answer without its noise. Within the exact range only (n_max up to
    `sequential.ANYTIME_EXACT_MAX`): the programme is O(n_max³)."""
    import numpy as np

    if n_max > sq.ANYTIME_EXACT_MAX:
        raise ValueError(f"exact only up to {sq.ANYTIME_EXACT_MAX} pairs; simulate above")

    grid = sq.log_e_grid(n_max)
    log_c = np.log(sq.anytime_threshold(n_max, alpha)) - sq.EPS
    pw, pl = p2 * (1 - p1), p1 * (1 - p2)
    w, l = np.meshgrid(np.arange(n_max + 1), np.arange(n_max + 1), indexing="ij")
    decided = grid >= log_c
    alive = np.zeros((n_max + 1, n_max + 1))
    alive[0, 0] = 1.0
    reject = pairs = 0.0
    for n in range(1, n_max + 1):
        nxt = alive * (1 - pw - pl)
        nxt[1:, :] += alive[:-1, :] * pw
        nxt[:, 1:] += alive[:, :-1] * pl
        stop = decided & (nxt > 0)
        reject += float(nxt[stop].sum())
        if futility and n < n_max:
            r = n_max - n
            ok = w + l <= n
            best = np.full(grid.shape, np.inf)
            best[ok] = np.maximum(
                grid[np.minimum(w + r, n_max), l], grid[w, np.minimum(l + r, n_max)]
            )[ok]
            stop |= ok & (best < log_c)
        pairs += n * float(nxt[stop].sum())
        nxt[stop] = 0.0
        alive = nxt
    return reject, pairs + n_max * float(alive.sum())


def _first(mask: Any) -> tuple[Any, Any]:
    """Index of the first True per row (n columns when none) and whether any was True."""
    import numpy as np

    hit = mask.any(axis=1)
    return np.where(hit, mask.argmax(axis=1), mask.shape[1]), hit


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

    w = np.cumsum(comp & ~base, axis=1)
    l = np.cumsum(base & ~comp, axis=1)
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
    import numpy as np

    at = sq.look_pairs(tuple(looks), n_max)
    bounds = sq.gs_boundaries(tuple(n / n_max for n in at), alpha, spending)
    xb, xc = np.cumsum(base, axis=1), np.cumsum(comp, axis=1)
    reps = base.shape[0]
    stop = np.full(reps, n_max)
    reject = np.zeros(reps, bool)
    live = np.ones(reps, bool)
    for k, n in enumerate(at):
        b, c = xb[:, n - 1], xc[:, n - 1]
        z = _z(b, c, n)
        cross = live & (np.abs(z) >= bounds[k])
        reject |= cross
        stop[cross] = n
        live &= ~cross
        if futility and k + 1 < len(at):
            reachable = np.zeros(reps, bool)
            for m, cm in zip(at[k + 1 :], bounds[k + 1 :]):
                r = m - n
                reachable |= (np.abs(_z(b, c + r, m)) >= cm) | (np.abs(_z(b + r, c, m)) >= cm)
            fut = live & ~reachable
            stop[fut] = n
            live &= ~fut
    return reject, stop


def _z(b: Any, c: Any, n: int) -> Any:
    import numpy as np

    p = (b + c) / (2 * n)
    var = p * (1 - p) * 2 / n
    diff = np.sign(c - b) * np.maximum(np.abs(c - b) - sq.CONTINUITY, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = diff / n / np.sqrt(var)
    return np.where(var > 0, z, 0.0)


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
