"""The policy registry: lazy factories, refused name collisions, and a factory's contract."""

from __future__ import annotations

import sys

import pytest

from evo0_eval.errors import UserError
from evo0_eval.policies import registry
from evo0_eval.policies.scripted import PickPlaceDouble
from evo0_eval.protocol import schemes
from evo0_eval.protocol.sweeps import Sweep, variant_uri


@pytest.fixture
def scheme(monkeypatch):
    """A throwaway scheme name, removed again after the test."""
    monkeypatch.setattr(schemes, "_SCHEMES", dict(schemes._SCHEMES))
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


def test_a_registered_schemes_traits_are_what_every_reader_asks(scheme):
    """Sweeps, the command-line options, the report's labels and the URI check read a new
    scheme's traits from its registration, with no prefix compared anywhere else."""
    registry.register_scheme(
        scheme,
        lambda uri, **kw: PickPlaceDouble(""),
        sweep_slot="fragment",
        options=("device",),
        sim_trained=True,
        test_double=True,
        check=None,
    )
    sweep = Sweep(policy="evo0", parameter="replan_steps", values=[5])
    assert variant_uri(f"{scheme}:m#seed=1", sweep, 5) == f"{scheme}:m#seed=1&replan_steps=5"
    opts = {"device": "cpu", "factory": "x:y", "replan_steps": 3}
    assert registry.options_for(f"{scheme}:m", opts) == {"device": "cpu"}
    assert registry.options_for("torch:ckpt", opts) == opts
    assert registry.options_for("scripted:oracle", opts) == {}
    assert schemes.is_sim_trained(f"{scheme}:m") and schemes.is_test_double(f"{scheme.upper()}:m")
    assert f"{scheme}:" in schemes.double_prefixes() and "scripted:" in schemes.double_prefixes()
    assert not schemes.is_test_double("torch:ckpt") and not schemes.is_sim_trained("nouri")
    registry.check_uri(f"{scheme}:anything")  # no check registered: accepted


def test_a_scheme_without_a_sweep_slot_cannot_carry_a_swept_parameter(scheme):
    registry.register_scheme(scheme, lambda uri, **kw: PickPlaceDouble(""))
    sweep = Sweep(policy="evo0", parameter="seed", values=[1])
    with pytest.raises(ValueError, match=f"cannot set seed= in a {scheme}: URI"):
        variant_uri(f"{scheme}:m", sweep, 1)


def test_the_schemes_own_check_refuses_a_malformed_uri():
    with pytest.raises(ValueError, match="no parameter 'bogus'"):
        registry.check_uri("scripted:noisy?bogus=1")
    registry.check_uri("scripted:noisy?depth_mm=12")
    with pytest.raises(UserError, match="did you mean 'torch'"):
        registry.check_uri("trch:ckpt")
