"""The pure safety module (router/safety.py): what each on_violation sends, the across-chunk
step and rate checks, and that a clamped chunk meets every limit it was clamped to."""

from __future__ import annotations

import numpy as np
import pytest

from evo0_eval.protocol.safety import Safety
from evo0_eval.router.safety import Limiter


def spec(**over) -> Safety:
    base = {
        "dims": [
            {"name": "x", "min": -1.0, "max": 1.0, "max_step": 0.1},
            {"name": "y", "min": -1.0, "max": 1.0, "max_step": 0.1},
            {"name": "z", "min": 0.0, "max": 1.0, "max_step": 0.1},
            {"name": "grip", "min": 0.0, "max": 1.0},
        ],
        "on_violation": "clamp",
    }
    return Safety.model_validate({**base, **over})


def ramp(start: float, rows: int = 4, step: float = 0.05) -> np.ndarray:
    x = start + step * np.arange(rows, dtype=np.float32)
    return np.stack([x, x, np.abs(x), np.full(rows, 0.5)], axis=1).astype(np.float32)


def test_a_chunk_inside_the_limits_passes_unchanged_and_sets_the_reference():
    lim = Limiter(spec(action_horizon=2))
    chunk = ramp(0.1)
    got = lim.check(chunk)
    assert got.action == "pass" and not got.violations
    assert np.array_equal(got.actions, chunk)
    assert np.allclose(lim.ref, chunk[1])  # the last step the robot executes (action_horizon)


def test_an_exact_float32_limit_is_not_a_violation():
    lim = Limiter(spec())
    chunk = np.array([[1.0, -1.0, 1.0, 0.0]], np.float32)
    assert lim.check(chunk).action == "pass"


def test_clamp_holds_range_and_steps_and_counts_each_kind():
    lim = Limiter(spec())
    chunk = np.array([[0.0, 0.0, 0.5, 0.5], [5.0, 0.0, 0.5, 2.0]], np.float32)
    got = lim.check(chunk)
    assert got.action == "clamp"
    assert {v.kind for v in got.violations} == {"range", "step"}
    range_v = next(v for v in got.violations if v.kind == "range")
    assert range_v.where == "dimension 0 (x), row 1" and "5" in range_v.detail
    assert "5" not in range_v.reason  # the values stay out of what a blinded reader sees
    assert np.allclose(got.actions[1], [0.1, 0.0, 0.5, 1.0])


def test_a_jump_across_chunks_is_a_step_violation_and_is_clamped_from_the_reference():
    lim = Limiter(spec())
    assert lim.check(ramp(0.0)).action == "pass"  # ends at 0.15
    got = lim.check(ramp(0.8))
    step = next(v for v in got.violations if v.kind == "step")
    assert step.where == "dimension 0 (x), row 0 (from the last chunk)"
    assert got.actions[0, 0] == pytest.approx(0.25)  # 0.15 + max_step
    lim.reset()  # a new trial: no reference, the same chunk passes
    assert lim.check(ramp(0.8)).action == "pass"


def test_the_across_chunk_reference_is_the_last_executed_row():
    lim = Limiter(spec(action_horizon=1))
    lim.check(ramp(0.0, rows=4))  # executes row 0 only: the reference is 0.0
    assert lim.check(ramp(0.2, rows=2)).action == "clamp"  # 0.2 from 0.0 > max_step
    lim = Limiter(spec())  # every row executed: the reference is row 3, 0.15
    lim.check(ramp(0.0, rows=4))
    assert lim.check(ramp(0.2, rows=2)).action == "pass"


def test_end_effector_box_and_rate_across_chunks():
    ee = {"position": [0, 1, 2], "min": [-0.5, -0.5, 0.0], "max": [0.5, 0.5, 0.5], "max_rate": 1.0}
    lim = Limiter(spec(end_effector=ee, control_hz=10.0))  # at most 0.1 per step (norm)
    lim.check(np.array([[0.0, 0.0, 0.2, 0.0]], np.float32))
    got = lim.check(np.array([[0.09, 0.09, 0.2, 0.0], [0.9, 0.1, 0.2, 0.0]], np.float32))
    kinds = {v.kind for v in got.violations}
    assert {"rate", "workspace", "step"} <= kinds
    rate = next(v for v in got.violations if v.kind == "rate")
    assert rate.where == "row 0"  # the first row already moves 0.127 from the reference
    sent = got.actions
    assert np.all(sent[:, 0] <= 0.5 + 1e-6)
    moves = np.linalg.norm(np.diff(np.vstack([[[0.0, 0.0, 0.2]], sent[:, :3]]), axis=0), axis=1)
    assert np.all(moves <= 0.1 + 1e-6)


@pytest.mark.parametrize(
    "chunk, kind",
    [
        (np.array([[np.nan, 0, 0.5, 0.5]], np.float32), "nonfinite"),
        (np.array([[np.inf, 0, 0.5, 0.5]], np.float32), "nonfinite"),
        (np.zeros((2, 3), np.float32), "shape"),
        (np.zeros((0, 4), np.float32), "shape"),
        (np.zeros(4, np.float32), "shape"),
    ],
)
def test_what_cannot_be_clamped_is_held_at_the_last_executed_step(chunk, kind):
    lim = Limiter(spec())
    good = ramp(0.0, rows=3)
    lim.check(good)
    got = lim.check(chunk)
    assert got.action == "hold" and got.violations[0].kind == kind
    assert got.actions.shape == good.shape
    assert np.allclose(got.actions, good[-1])


def test_a_hold_with_nothing_sent_yet_has_nothing_to_hold_unless_zeros():
    nan = np.full((2, 4), np.nan, np.float32)
    assert Limiter(spec(on_violation="hold")).check(nan).actions is None
    got = Limiter(spec(on_violation="hold", hold="zeros")).check(nan)
    assert got.action == "hold" and np.array_equal(got.actions, np.zeros((2, 4), np.float32))


def test_too_long_chunks_are_cut_by_clamp_and_held_by_hold():
    chunk = ramp(0.0, rows=6, step=0.01)
    got = Limiter(spec(max_chunk=4)).check(chunk)
    assert got.action == "clamp" and got.actions.shape == (4, 4)
    assert [v.kind for v in got.violations] == ["length"]
    lim = Limiter(spec(max_chunk=4, on_violation="hold"))
    lim.check(chunk[:3])
    held = lim.check(chunk)
    assert held.action == "hold" and held.actions.shape == (3, 4)
    assert np.allclose(held.actions, chunk[2])


def test_stop_sends_the_hold_chunk_and_says_stop():
    lim = Limiter(spec(on_violation="stop"))
    lim.check(ramp(0.0))
    got = lim.check(ramp(0.0) * 100)
    assert got.action == "stop" and np.allclose(got.actions, ramp(0.0)[-1])
    assert lim.ref is not None and np.allclose(lim.ref, ramp(0.0)[-1])  # unchanged by a hold


def test_every_clamped_chunk_meets_the_limits_it_was_clamped_to():
    """An independent check: random chunks (seeded) from a random reference, clamped, then
    checked again from the same reference find no violation."""
    ee = {"position": [0, 1, 2], "min": [-0.6, -0.6, 0.1], "max": [0.6, 0.6, 0.9], "max_rate": 0.5}
    rng = np.random.default_rng(7)
    for _ in range(200):
        lim = Limiter(spec(end_effector=ee, control_hz=5.0, max_chunk=5))
        lim.check(np.array([[0.0, 0.0, 0.5, 0.5]], np.float32))
        ref = lim.ref.copy()
        chunk = rng.normal(0, 1.0, (int(rng.integers(1, 8)), 4)).astype(np.float32)
        got = lim.check(chunk)
        assert got.action in ("pass", "clamp")
        lim.ref = ref
        assert lim.violations(got.actions) == ()


def test_a_float64_value_past_float32s_range_is_nonfinite_not_sent_as_inf():
    lim = Limiter(spec(dims=[{}, {}, {}, {}]))  # no range to catch it
    got = lim.check(np.array([[1e300, 0, 0, 0]], np.float64))
    assert got.action == "hold" and got.violations[0].kind == "nonfinite"
