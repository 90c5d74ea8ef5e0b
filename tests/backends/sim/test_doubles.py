"""Scripted test doubles: the oracle succeeds, depth error hurts as the paper predicts, and
doubles work from privileged poses alone."""

from __future__ import annotations

import numpy as np
import pytest

from evo0_eval.backends.sim.episode import SimWorker, TrialSpec, full_marks
from evo0_eval.policies.base import Observation, PolicyError
from evo0_eval.policies.registry import make_policy
from evo0_eval.policies.scripted import parse_uri, perception_bias
from evo0_eval.protocol.loader import load_protocol
from tests.backends.sim.conftest import SCENES, write_protocol

pytestmark = pytest.mark.sim
PER_TASK = 6
SEEDS = (1, 2)


def success_rates(tmp_path, uri: str, scenes=SCENES, per_task=PER_TASK, seeds=SEEDS) -> dict:
    protocol = load_protocol(write_protocol(tmp_path, scenes, per_task)).protocol
    rates = {}
    for seed in seeds:
        worker = SimWorker(protocol, seed, {"pi0": uri, "evo0": uri})
        for task in scenes:
            for i in range(per_task):
                r = worker.run(TrialSpec(i, i, "X", task, None, None, i, "pi0"))
                assert r.invalid is None, r.invalid
                ok = full_marks(worker.protocol.cell((task, None, None)), r.outcome)
                rates.setdefault(task, []).append(ok)
        worker.close()
    return {t: float(np.mean(v)) for t, v in rates.items()}


@pytest.mark.slow
def test_oracle_succeeds_on_every_task(tmp_path):
    rates = success_rates(tmp_path, "scripted:oracle")
    assert all(rate >= 0.95 for rate in rates.values()), rates


@pytest.mark.slow
def test_depth_error_hurts_more_than_lateral_only_error(tmp_path):
    """A 2D-only-like double (12 mm along the ray) does worse than a geometry-aware-like one."""
    scenes = ("centering", "peg_in_hole", "middle_bottle")
    flat = success_rates(
        tmp_path, "scripted:noisy?lateral_mm=2&depth_mm=12&seed=3", scenes, 6, (1,)
    )
    geo = success_rates(tmp_path, "scripted:noisy?lateral_mm=2&depth_mm=2&seed=3", scenes, 6, (1,))
    assert sum(geo.values()) > sum(flat.values()) + 0.5, (flat, geo)


def test_perception_bias_separates_depth_from_lateral():
    rng = np.random.default_rng(0)
    cam, point = np.array([0.0, -0.7, 0.4]), np.array([0.05, 0.0, 0.05])
    ray = (point - cam) / np.linalg.norm(point - cam)
    depth = np.array([perception_bias(rng, point, cam, 0.0, 0.01) for _ in range(400)])
    lateral = np.array([perception_bias(rng, point, cam, 0.01, 0.0) for _ in range(400)])
    np.testing.assert_allclose(np.abs(depth @ ray), np.linalg.norm(depth, axis=1), atol=1e-12)
    np.testing.assert_allclose(lateral @ ray, 0.0, atol=1e-12)
    assert 0.008 < np.std(depth @ ray) < 0.012


def test_doubles_are_labelled_and_need_no_images():
    for uri in ("scripted:oracle", "scripted:noisy?lateral_mm=1&depth_mm=5&seed=2"):
        policy = make_policy(uri)
        assert policy.is_test_double and not policy.needs_images and policy.uri == uri
    with pytest.raises(PolicyError, match="privileged"):
        make_policy("scripted:oracle").act(Observation({}, np.zeros(5, np.float32), "x"))


@pytest.mark.parametrize(
    "uri,message",
    [
        ("scripted:oracel", "did you mean 'oracle'"),
        ("scripted:noisy?depth=3", "no parameter 'depth'"),
        ("scripted:noisy?depth_mm=abc", "not a float"),
        ("scripted:noisy?depth_mm=-1", ">= 0"),
        ("scripted:faulty?mode=explode", "mode must be one of"),
    ],
)
def test_bad_scripted_uris_say_why(uri, message):
    with pytest.raises(ValueError, match=message):
        parse_uri(uri)
