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


def test_naming_a_torch_uri_imports_nothing_until_it_is_built():
    """Checking a protocol that binds `torch:` (validate, resolve_bindings) never imports the
    torch module or a factory: only make_policy does, and only when the CLI asked for it."""
    from evo0_eval.backends.sim.validate import validate_sim  # noqa: F401

    before = set(sys.modules)
    registry.check_scheme("torch:ckpt.safetensors")
    assert registry.options_for("torch:x", {"factory": "tiny_factory:make"}) == {
        "factory": "tiny_factory:make"}
    assert "evo0_eval.policies.torch_policy" not in set(sys.modules) - before
    assert "tiny_factory" not in set(sys.modules) - before
