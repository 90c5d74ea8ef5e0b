"""The rejection region of the report's two-sided Boschloo test, for n trials in each arm.

The report compares two arms with ``scipy.stats.boschloo_exact`` on the table
``[[x1, x2], [n - x1, n - x2]]`` (arms as columns). scipy defines the two-sided p-value as
``2 * min(p_less, p_greater)``, so the test at level alpha rejects exactly when one of the
one-sided p-values satisfies ``2 * p <= alpha``. Exact power needs that region for every
table, and one scipy call per table at n = 60 (3,721 tables) is far too slow.

Two properties make it cheap (both verified against brute-force scipy calls on every table in
``tests/stats/test_region.py``):

* for fixed x1 the "less" region is an upper set in x2 (more successes in the second arm is
  more evidence), so it is one threshold ``t[x1]``; the threshold never decreases with x1,
  so each search starts at the previous threshold and gallops/bisects from there;
* with equal arms scipy computes "greater" with the same formula on the other column, so
  ``greater(x1, x2) == less(x2, x1)`` and one threshold list describes the whole region.

A region depends only on (n, alpha, scipy's version); it is kept in-process and on disk under
``$XDG_CACHE_HOME/evo0-eval`` (or ``~/.cache/evo0-eval``). A cache that cannot be read or
written is ignored: the region is recomputed, never trusted half-read.
"""

from __future__ import annotations

import itertools
import json
import os
import tempfile
import warnings
from pathlib import Path
from typing import Any, Literal

_MEMORY: dict[tuple[int, float, str], tuple[int, ...]] = {}
CACHE_VERSION = 1


def scipy_version() -> str:
    import scipy

    return scipy.__version__


def cache_dir() -> Path:
    """Where regions are stored: the XDG cache home, as other command-line tools use."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "evo0-eval"


def one_sided_p(
    x1: int, x2: int, n: int, alternative: Literal["two-sided", "less", "greater"]
) -> float:
    """scipy's one-sided Boschloo p-value, with the report's shortcut for tables without
    variation (all successes or all failures: p = 1, the only table with those margins)."""
    if x1 + x2 in (0, 2 * n):
        return 1.0
    from scipy.stats import boschloo_exact

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = boschloo_exact([[x1, x2], [n - x1, n - x2]], alternative=alternative)
    return float(res.pvalue)


def _rejects_less(x1: int, x2: int, n: int, alpha: float) -> bool:
    return 2.0 * one_sided_p(x1, x2, n, "less") <= alpha


def _threshold(x1: int, lo: int, n: int, alpha: float) -> int:
    """Smallest x2 >= lo that rejects "less" at this x1, or n + 1 when none does.

    Gallops up from ``lo`` (the previous x1's threshold, usually one short of the answer),
    then bisects between the last non-rejecting and the first rejecting x2.
    """
    if lo > n:
        return n + 1
    if _rejects_less(x1, lo, n, alpha):
        return lo
    last_no, step = lo, 1
    while True:
        probe = min(last_no + step, n)
        if _rejects_less(x1, probe, n, alpha):
            break
        if probe == n:
            return n + 1
        last_no, step = probe, step * 2
    first_yes = probe
    while first_yes - last_no > 1:
        mid = (first_yes + last_no) // 2
        if _rejects_less(x1, mid, n, alpha):
            first_yes = mid
        else:
            last_no = mid
    return first_yes


def compute_thresholds(n: int, alpha: float) -> tuple[int, ...]:
    """``t[x1]``: the two-sided test rejects (x1, x2) iff ``x2 >= t[x1]`` or ``x1 >= t[x2]``.

    scipy's calls are spent on x1 <= n/2 only: swapping both rows and columns gives
    ``less(x1, x2) == less(n - x2, n - x1)``, so the upper half of the thresholds follows from
    the lower (see :func:`_mirror`), provided every threshold lies above its x1, which
    is checked; otherwise all x1 are searched.
    """
    half = n // 2
    low: list[int] = []
    lo = 0
    for x1 in range(half + 1):
        lo = _threshold(x1, lo, n, alpha)
        low.append(lo)
    if all(t > x1 for x1, t in enumerate(low)):
        return tuple(low) + _mirror(low, n)
    out = list(low)
    for x1 in range(half + 1, n + 1):
        lo = _threshold(x1, lo, n, alpha)
        out.append(lo)
    return tuple(out)


def _mirror(low: list[int], n: int) -> tuple[int, ...]:
    """Thresholds for x1 > n/2 from those for x1 <= n/2.

    (x1, x2) rejects iff (n - x2, n - x1) does, i.e. iff ``t[n - x2] <= n - x1``. As t rises
    with x1, that holds for n - x2 = y up to the largest y with ``t[y] <= n - x1``, so the
    threshold is ``n - y``; such y lie below ``n - x1 < n/2`` because ``t[y] > y``.
    """
    out = []
    for x1 in range(len(low), n + 1):
        ys = [y for y, t in enumerate(low) if t <= n - x1]
        out.append(n - max(ys) if ys else n + 1)
    return tuple(out)


def _cache_file(n: int, alpha: float, version: str) -> Path:
    return cache_dir() / f"boschloo-region-v{CACHE_VERSION}-n{n}-alpha{alpha!r}-scipy{version}.json"


def _read(path: Path, n: int, alpha: float, version: str) -> tuple[int, ...] | None:
    try:
        doc = json.loads(path.read_text())
        t = doc["less"]
        ok = (
            doc["n"] == n
            and doc["alpha"] == alpha
            and doc["scipy"] == version
            and isinstance(t, list)
            and len(t) == n + 1
            and all(isinstance(v, int) and 0 <= v <= n + 1 for v in t)
            and all(a <= b for a, b in itertools.pairwise(t))
        )
        return tuple(t) if ok else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _write(path: Path, n: int, alpha: float, version: str, t: tuple[int, ...]) -> None:
    doc = {"n": n, "alpha": alpha, "scipy": version, "less": list(t)}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".region-", suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            json.dump(doc, fh)
        os.replace(tmp, path)  # atomic: a concurrent reader sees the old file or the new one
    except OSError:
        pass  # a read-only or full cache only costs a recomputation next time


def thresholds(n: int, alpha: float) -> tuple[int, ...]:
    """The region's thresholds for n per arm, from memory, disk, or scipy (then stored)."""
    alpha = float(alpha)
    version = scipy_version()
    key = (n, alpha, version)
    if key in _MEMORY:
        return _MEMORY[key]
    path = _cache_file(n, alpha, version)
    t = _read(path, n, alpha, version)
    if t is None:
        t = compute_thresholds(n, alpha)
        _write(path, n, alpha, version, t)
    _MEMORY[key] = t
    return t


def region_matrix(t: tuple[int, ...]) -> Any:
    """Boolean (n+1) x (n+1) array: ``R[x1, x2]`` is True where the two-sided test rejects."""
    import numpy as np

    n = len(t) - 1
    x = np.arange(n + 1)
    less = x[None, :] >= np.asarray(t)[:, None]
    return less | less.T


def clear_memory() -> None:
    """Forget the in-process cache (tests and the cold-start bench)."""
    _MEMORY.clear()
