"""The protocol's safety limits applied to one action chunk (pure: numpy only, no I/O).

The router calls `Limiter.check` on every chunk a policy server sends, before the robot sees
it. A chunk is checked on its raw values, so every violation is counted even when it is then
repaired; what the robot gets depends on `on_violation`:

- clamp: the chunk cut to `max_chunk` rows and held inside the limits (range and workspace
  box, then the per-step change row by row from the last executed step, then the end
  effector's speed). A chunk that cannot be repaired (NaN or inf, the wrong shape) is held.
- hold: a chunk that keeps the robot still (`hold_chunk`) in place of the offending one.
- stop: the same hold chunk, and the caller stops the robot until the operator resumes.

Across chunks the reference is the last step the robot executes of the chunk it was sent
(row `action_horizon`, else the last row), so a jump between the end of one chunk and the
start of the next is a step violation like one inside a chunk. A new trial starts with no
reference: the robot was reset by the operator, and its pose is not the router's to know.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evo0_eval.protocol.safety import Safety

# Float32 chunks: a policy that sends exactly a limit must not be flagged for rounding.
RELATIVE_TOLERANCE = 1e-6
REPAIRABLE = frozenset({"length", "range", "workspace", "step", "rate"})
WORDS = {
    "shape": "a chunk of the wrong shape",
    "nonfinite": "an action that is NaN or inf",
    "length": "a chunk with too many rows",
    "range": "an action out of range",
    "workspace": "an end-effector position outside the workspace box",
    "step": "a jump between steps",
    "rate": "an end-effector speed over the limit",
}


@dataclass(frozen=True)
class Violation:
    kind: str  # a key of WORDS
    where: str  # the first offending place: "dimension 3 (wrist), row 4"
    detail: str  # the values (stored; shown only once the campaign is revealed)

    @property
    def reason(self) -> str:
        """Safe to show while blinded: the kind and the place, not the values."""
        return f"{WORDS[self.kind]} ({self.where})"


@dataclass(frozen=True)
class Checked:
    """What to send the robot for one chunk. `action`: pass, clamp, hold or stop; `actions`
    is None only when a hold was due and there is nothing to hold (hold: last, before any
    action of the trial was sent)."""

    action: str
    actions: np.ndarray | None
    violations: tuple[Violation, ...] = ()


class Limiter:
    """One robot connection's limits: the spec and the last executed step (the reference)."""

    def __init__(self, spec: Safety):
        self.spec = spec
        n = len(spec.dims)
        self.lo = np.array([-np.inf if d.min is None else d.min for d in spec.dims])
        self.hi = np.array([np.inf if d.max is None else d.max for d in spec.dims])
        self.step = np.array([np.inf if d.max_step is None else d.max_step for d in spec.dims])
        ee = spec.end_effector
        self.pos = np.array(ee.position if ee is not None else [], dtype=int)
        self.box_lo = np.full(n, -np.inf)
        self.box_hi = np.full(n, np.inf)
        if ee is not None and ee.min is not None:
            self.box_lo[self.pos] = ee.min
        if ee is not None and ee.max is not None:
            self.box_hi[self.pos] = ee.max
        self.max_move = (
            ee.max_rate / spec.control_hz
            if ee is not None and ee.max_rate is not None and spec.control_hz
            else None
        )
        # the checks' thresholds, tolerance included, built once (a chunk per call)
        self.bounds = [
            (kind, lo, hi, lo - _tol(lo), hi + _tol(hi))
            for kind, lo, hi in (
                ("range", self.lo, self.hi),
                ("workspace", self.box_lo, self.box_hi),
            )
            if np.isfinite(lo).any() or np.isfinite(hi).any()
        ]
        self.step_limit = self.step + _tol(self.step) if np.isfinite(self.step).any() else None
        self.ref: np.ndarray | None = None
        self.rows: int | None = None  # rows of the last chunk sent

    def reset(self) -> None:
        """A new trial: no reference step (the robot was reset)."""
        self.ref, self.rows = None, None

    # -- one chunk ----------------------------------------------------------------------
    def check(self, actions: np.ndarray) -> Checked:
        a = np.asarray(actions)
        if _numeric(a):  # what the robot would get: a float64 past float32's range is inf
            with np.errstate(over="ignore"):
                a = a.astype(np.float32)
        found = self.violations(a)
        if not found:
            return self._sent("pass", a.astype(np.float32))
        kinds = {v.kind for v in found}
        mode = self.spec.on_violation
        if mode == "clamp" and kinds <= REPAIRABLE:
            return self._sent("clamp", self.clamp(a), found)
        action = "stop" if mode == "stop" else "hold"
        return Checked(action, self.hold_chunk(a), found)

    def violations(self, a: np.ndarray) -> tuple[Violation, ...]:
        """Every kind of violation in the raw chunk, each with its first place."""
        n = len(self.spec.dims)
        if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] != n or not _numeric(a):
            return (
                Violation(
                    "shape", f"got {a.shape}", f"expected (rows, {n}) numbers, got {a.shape}"
                ),
            )
        if not np.all(np.isfinite(a)):
            r, c = np.argwhere(~np.isfinite(a))[0]
            return (Violation("nonfinite", self._at(c, r), f"value {a[r, c]}"),)
        x = a.astype(np.float64)
        out: list[Violation] = []
        if self.spec.max_chunk is not None and len(x) > self.spec.max_chunk:
            out.append(
                Violation(
                    "length", f"{len(x)} rows", f"{len(x)} rows > max_chunk {self.spec.max_chunk}"
                )
            )
        for kind, lo, hi, lo_t, hi_t in self.bounds:
            bad = (x < lo_t) | (x > hi_t)
            if bad.any():
                r, c = np.argwhere(bad)[0]
                out.append(
                    Violation(kind, self._at(c, r), f"{x[r, c]:g} outside [{lo[c]:g}, {hi[c]:g}]")
                )
        prev = x if self.ref is None else np.vstack([self.ref, x])
        if self.step_limit is not None:
            out.extend(self._steps(prev, np.abs(np.diff(prev, axis=0)) > self.step_limit))
        if self.max_move is not None:
            speed = np.linalg.norm(np.diff(prev[:, self.pos], axis=0), axis=1)
            over = np.flatnonzero(speed > self.max_move * (1 + RELATIVE_TOLERANCE))
            if over.size:
                r = int(over[0]) + (1 if self.ref is None else 0)
                out.append(
                    Violation(
                        "rate",
                        f"row {r}",
                        f"move {speed[over[0]]:g} per step > {self.max_move:g} "
                        f"(max_rate / control_hz)",
                    )
                )
        return tuple(out)

    def _steps(self, prev: np.ndarray, bad: np.ndarray) -> list[Violation]:
        """The first step over max_step (`prev`: the reference, if any, then the chunk)."""
        if not bad.any():
            return []
        r, c = np.argwhere(bad)[0]
        moved = r + 1 if self.ref is None else r  # the row that moved
        across = " (from the last chunk)" if self.ref is not None and r == 0 else ""
        change = abs(prev[r + 1, c] - prev[r, c])
        detail = f"change {change:g} > max_step {self.step[c]:g}"
        return [Violation("step", self._at(c, moved) + across, detail)]

    def clamp(self, a: np.ndarray) -> np.ndarray:
        """The chunk held inside every repairable limit (see the module docstring)."""
        x = np.asarray(a, dtype=np.float64)
        if self.spec.max_chunk is not None:
            x = x[: self.spec.max_chunk]
        x = np.clip(x, np.maximum(self.lo, self.box_lo), np.minimum(self.hi, self.box_hi))
        prev = self.ref
        for i in range(len(x)):
            if prev is not None:
                row = np.clip(x[i], prev - self.step, prev + self.step)
                if self.max_move is not None:
                    move = row[self.pos] - prev[self.pos]
                    norm = float(np.linalg.norm(move))
                    if norm > self.max_move:  # scaled toward prev: stays in the box and steps
                        row[self.pos] = prev[self.pos] + move * (self.max_move / norm)
                x[i] = row
            prev = x[i]
        return x.astype(np.float32)

    def hold_chunk(self, a: np.ndarray | None = None) -> np.ndarray | None:
        """A chunk that keeps the robot still: the last executed step (hold: last) or zeros
        (hold: zeros) on every row, as many rows as the last chunk sent (else the offending
        chunk's, within max_chunk), so the robot's ActionChunkBroker slices it as usual."""
        rows = self.rows or self._rows_of(a)
        if self.spec.hold == "zeros":
            return np.zeros((rows, len(self.spec.dims)), np.float32)
        if self.ref is None:
            return None
        return np.repeat(self.ref[None, :], rows, axis=0).astype(np.float32)

    # -- helpers ------------------------------------------------------------------------
    def _sent(self, action: str, sent: np.ndarray, found: tuple[Violation, ...] = ()) -> Checked:
        executed = min(self.spec.action_horizon or len(sent), len(sent))
        self.ref = sent[executed - 1].astype(np.float64)
        self.rows = len(sent)
        return Checked(action, sent, found)

    def _rows_of(self, a: np.ndarray | None) -> int:
        rows = a.shape[0] if a is not None and a.ndim == 2 and a.shape[0] > 0 else 0
        cap = self.spec.max_chunk or self.spec.action_horizon
        rows = rows or self.spec.action_horizon or cap or 1
        return min(rows, cap) if cap else rows

    def _at(self, column: int, row: int) -> str:
        return f"{self.spec.dims[int(column)].label(int(column))}, row {int(row)}"


def _tol(limit: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(limit), RELATIVE_TOLERANCE * np.maximum(1.0, np.abs(limit)), 0)


def _numeric(a: np.ndarray) -> bool:
    return a.dtype.kind in "biuf"
