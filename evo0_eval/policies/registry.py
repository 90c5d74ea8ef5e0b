"""Policy factories by URI scheme, loaded lazily from `"module:attr"` entries.

`make_policy("scripted:oracle")`, `make_policy("ws://host:8000")`, `make_policy("torch:ckpt")`.
A factory is called as `factory(uri, **options)` and must return a `Policy`; the heavy module
behind a scheme (websockets, torch) is imported only when a URI of that scheme is used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from evo0_eval.errors import UserError
from evo0_eval.policies.base import Policy

_SCHEMES: dict[str, str | Callable[..., Policy]] = {
    "scripted": "evo0_eval.policies.scripted:make_scripted",
    "ws": "evo0_eval.policies.remote:RemotePolicy.from_uri",
    "wss": "evo0_eval.policies.remote:RemotePolicy.from_uri",
    "torch": "evo0_eval.policies.torch_policy:TorchPolicy.from_uri",
    "learned": "evo0_eval.policies.learned.policy:make_learned",
}

_EXTRAS = {"ws": "remote", "wss": "remote", "torch": "torch", "learned": "torch"}


def register_scheme(scheme: str, factory: str | Callable[..., Policy]) -> None:
    """Add a scheme; a name that is already taken is refused rather than silently replaced."""
    if scheme in _SCHEMES:
        raise ValueError(f"policy scheme {scheme!r} is already registered")
    if not scheme.isidentifier():
        raise ValueError(f"policy scheme {scheme!r} must be a plain word")
    _SCHEMES[scheme] = factory


def schemes() -> list[str]:
    return sorted(_SCHEMES)


def scheme_of(uri: str) -> str:
    scheme, sep, _ = uri.partition(":")
    if not sep or not scheme:
        raise UserError(
            f"policy {uri!r} is not a URI (expected e.g. scripted:oracle, "
            "ws://host:8000, torch:checkpoint.safetensors)"
        )
    return scheme.lower()


def check_scheme(uri: str) -> str:
    """The URI's scheme, or a UserError with a did-you-mean hint (cheap: builds nothing)."""
    scheme = scheme_of(uri)
    if scheme not in _SCHEMES:
        from evo0_eval.suggest import did_you_mean

        raise UserError(
            f"unknown policy scheme {scheme!r} in {uri!r}"
            f"{did_you_mean(scheme, _SCHEMES)}; known: {', '.join(schemes())}"
        )
    return scheme


def make_policy(uri: str, **options) -> Policy:
    """Build the policy a URI names; unknown scheme → UserError with a did-you-mean hint."""
    scheme = check_scheme(uri)
    policy = _resolve(scheme)(uri, **options)
    if not isinstance(policy, Policy):
        raise TypeError(f"factory for {scheme!r} returned {type(policy).__name__}, not a Policy")
    if not policy.uri:
        policy.uri = uri
    return policy


def _resolve(scheme: str) -> Callable[..., Policy]:
    entry = _SCHEMES[scheme]
    if callable(entry):
        return entry
    module_name, _, attr = entry.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)  # then the attribute path below it
    except ModuleNotFoundError as exc:
        extra = _EXTRAS.get(scheme)
        hint = f"; install it with: pip install 'evo0-eval[{extra}]'" if extra else ""
        raise UserError(f"policy scheme {scheme!r} needs module {exc.name!r}{hint}") from None
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


TORCH_OPTIONS = ("factory", "device", "replan_steps")


def options_for(uri: str, options: dict) -> dict:
    """The command-line policy options that apply to this URI's scheme: only `torch:` takes
    a factory, device and re-plan horizon (remote clients carry theirs in the URI fragment)."""
    if scheme_of(uri) != "torch":
        return {}
    return {k: v for k, v in options.items() if k in TORCH_OPTIONS and v is not None}
