"""The policy registry: lazy factories, refused name collisions, and a factory's contract."""

from __future__ import annotations

import sys

import pytest

from evo0_eval.errors import UserError
from evo0_eval.policies import registry
from evo0_eval.policies.scripted import PickPlaceDouble


@pytest.fixture
def scheme(monkeypatch):
    """A throwaway scheme name, removed again after the test."""
    monkeypatch.setattr(registry, "_SCHEMES", dict(registry._SCHEMES))
    return "fakepolicy"


def test_a_factory_that_returns_a_non_policy_is_a_type_error_naming_the_scheme(scheme):
    registry.register_scheme(scheme, lambda uri, **kw: object())
    with pytest.raises(TypeError, match=r"factory for 'fakepolicy' returned object, not a Policy"):
        registry.make_policy(f"{scheme}:x")


def test_a_factory_that_returns_a_policy_gets_the_uri(scheme):
    registry.register_scheme(scheme, lambda uri, **kw: PickPlaceDouble(""))
    assert registry.make_policy(f"{scheme}:x").uri == f"{scheme}:x"


def test_a_taken_scheme_is_refused(scheme):
    with pytest.raises(ValueError, match="already registered"):
        registry.register_scheme("scripted", lambda uri, **kw: None)


def test_an_unknown_scheme_suggests_the_nearest():
    with pytest.raises(UserError, match="did you mean 'scripted'"):
        registry.make_policy("scriptd:oracle")


def test_a_factory_is_never_imported_because_a_protocol_names_it(tmp_path, monkeypatch):
    """A protocol may bind `torch:CHECKPOINT`, but only the command line's --factory picks the
    code that builds the model: naming a factory in the protocol (sim block or the URI) is an
    error, and no attempt imports it."""
    from evo0_eval.backends.sim.bindings import probe_policies
    from evo0_eval.backends.sim.validate import validate_sim
    from evo0_eval.protocol.loader import load_protocol

    marker = tmp_path / "imported"
    (tmp_path / "planted_factory.py").write_text(
        f"open({str(marker)!r}, 'w').close()\n\ndef make(**kw):\n    raise SystemExit(3)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    proto = tmp_path / "p.yaml"
    proto.write_text("""\
name: p
version: "1"
policies: {baseline: pi0, compare: [evo0]}
sim:
  policies: {pi0: "torch:ckpt.safetensors", evo0: "torch:ckpt.safetensors?factory=planted_factory:make"}
  factory: planted_factory:make
tasks:
  - {id: t, title: T, instruction: go, trials: 1, score: {kind: binary}, sim: {scene: can_shelf}}
""")
    errors = validate_sim(load_protocol(proto))
    assert any("unknown parameter 'factory'" in e for e in errors), errors
    for uri in (
        "torch:ckpt.safetensors",
        "torch:ckpt.safetensors?factory=planted_factory:make",
        "torch:ckpt.safetensors#factory=planted_factory:make",
    ):
        with pytest.raises(UserError):
            probe_policies({"pi0": uri}, {})
    assert not marker.exists() and "planted_factory" not in sys.modules
