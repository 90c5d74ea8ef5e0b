"""Sweeps: expansion in place, validation with locations, variant URIs, stable hashes."""

from __future__ import annotations

import pytest

from evo0_eval.errors import ProtocolErrors
from evo0_eval.protocol.loader import load_protocol, protocol_from_json
from evo0_eval.protocol.sweeps import Sweep, bind_variants, variant_uri
from tests.conftest import PROTOCOLS

HEAD = """\
name: sw
version: "1"
policies: {baseline: pi0, compare: [a, evo0]}
tasks:
  - {id: t, title: T, instruction: do, trials: 2}
"""


def _load(tmp_path, extra: str):
    path = tmp_path / "p.yaml"
    path.write_text(HEAD + extra)
    return load_protocol(path)


def test_sweep_expands_in_place_and_reloads_from_its_json(tmp_path):
    loaded = _load(
        tmp_path,
        "sweeps:\n  - {policy: evo0, parameter: replan_steps, "
        "values: [15, 20]}\nanalysis: {comparisons: all-pairs}\n",
    )
    p = loaded.protocol
    assert p.policies.all == ["pi0", "a", "evo0[replan_steps=15]", "evo0[replan_steps=20]"]
    again = protocol_from_json(loaded.canonical_json)
    assert again.policies.all == p.policies.all and again.analysis.comparisons == "all-pairs"


def test_protocols_without_sweeps_keep_their_hash(tmp_path):
    plain = _load(tmp_path, "")
    assert "sweeps" not in plain.canonical_json and "analysis" not in plain.canonical_json


@pytest.mark.parametrize(
    "sweep, message, line",
    [
        ("{policy: evoo, parameter: k, values: [1]}", "unknown policy 'evoo'", 7),
        ("{policy: pi0, parameter: k, values: [1]}", "sweep of the baseline 'pi0'", 7),
        ("{policy: evo0, parameter: k, values: []}", "at least one value", 7),
        ("{policy: evo0, parameter: k, values: [1, 1]}", "duplicate sweep value 1", 7),
        ("{policy: evo0, values: [1]}", "needs parameter: and values:", 7),
    ],
)
def test_bad_sweeps_are_one_line_with_their_location(tmp_path, sweep, message, line):
    with pytest.raises(ProtocolErrors) as exc:
        _load(tmp_path, f"sweeps:\n  - {sweep}\n")
    text = str(exc.value)
    assert message in text and f"p.yaml:{line}:" in text


def test_sweeping_a_policy_twice_points_at_the_second(tmp_path):
    with pytest.raises(ProtocolErrors) as exc:
        _load(
            tmp_path,
            "sweeps:\n  - {policy: evo0, parameter: k, values: [1]}\n"
            "  - {policy: evo0, parameter: j, values: [2]}\n",
        )
    assert "p.yaml:8:" in str(exc.value) and "swept twice" in str(exc.value)


def test_variant_uris_per_scheme():
    s = Sweep(policy="evo0", parameter="replan_steps", values=[15])
    assert variant_uri("scripted:noisy?depth_mm=1", s, 15) == (
        "scripted:noisy?depth_mm=1&replan_steps=15"
    )
    assert variant_uri("ws://h:8000#replan_steps=5", s, 15) == "ws://h:8000#replan_steps=15"
    with pytest.raises(ValueError, match="torch: URI"):
        variant_uri("torch:c.safetensors", s, 15)
    ck = Sweep(policy="evo0", checkpoint=["torch:ck/evo0-15k.safetensors", "torch:ck/25k.pt"])
    assert ck.variant_ids() == ["evo0[checkpoint=evo0-15k]", "evo0[checkpoint=25k]"]
    assert variant_uri(None, ck, "torch:ck/25k.pt") == "torch:ck/25k.pt"


def test_checkpoint_stems_must_be_distinct_or_labelled():
    with pytest.raises(ValueError, match="same file stem"):
        Sweep(policy="e", checkpoint=["scripted:noisy?depth_mm=1", "scripted:noisy?depth_mm=2"])
    s = Sweep(
        policy="e",
        checkpoint=["scripted:noisy?depth_mm=1", "scripted:noisy?depth_mm=2"],
        labels=["15k", "25k"],
    )
    assert s.variant_ids() == ["e[checkpoint=15k]", "e[checkpoint=25k]"]


def test_shipped_sweep_protocols_bind_every_variant():
    for name, n in (("sweep-horizon.yaml", 6), ("sweep-checkpoint.yaml", 5)):
        p = load_protocol(PROTOCOLS / "sim" / name).protocol
        binds = bind_variants(p, dict(p.sim["policies"]))
        assert len(p.policies.all) == n and all(binds.get(pid) for pid in p.policies.all)
