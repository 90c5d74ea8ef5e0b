"""Policy factories by URI scheme (`protocol.schemes`), loaded lazily from `"module:attr"`.

`make_policy("scripted:oracle")`, `make_policy("ws://host:8000")`, `make_policy("torch:ckpt")`.
A factory is called as `factory(uri, **options)` and must return a `Policy`; the heavy module
behind a scheme (websockets, torch) is imported only when a URI of that scheme is used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from evo0_eval.errors import UserError
from evo0_eval.policies.base import Policy
from evo0_eval.protocol import schemes as sch
from evo0_eval.protocol.schemes import PolicyScheme, scheme_of

__all__ = [
    "check_scheme",
    "make_policy",
    "options_for",
    "register_scheme",
    "scheme_of",
    "schemes",
]


def register_scheme(
    scheme: str, factory: str | Callable[..., Policy], **traits: Any
) -> PolicyScheme:
    """Add a scheme with its factory (and any `PolicyScheme` traits); a name that is already
    taken is refused rather than silently replaced."""
    return sch.register(replace(PolicyScheme(scheme, factory), **traits))


def schemes() -> list[str]:
    return sch.scheme_names()


def check_scheme(uri: str) -> str:
    """The URI's scheme, or a UserError with a did-you-mean hint (cheap: builds nothing)."""
    return sch.policy_scheme(uri).name


def make_policy(uri: str, **options) -> Policy:
    """Build the policy a URI names; unknown scheme → UserError with a did-you-mean hint."""
    scheme = sch.policy_scheme(uri)
    policy = _resolve(scheme, scheme.factory)(uri, **options)
    if not isinstance(policy, Policy):
        raise TypeError(
            f"factory for {scheme.name!r} returned {type(policy).__name__}, not a Policy"
        )
    if not policy.uri:
        policy.uri = uri
    return policy


def check_uri(uri: str) -> None:
    """ValueError when a URI of a known scheme is malformed (the scheme's own `check`), built
    from nothing; a scheme without a check accepts any URI here."""
    scheme = sch.policy_scheme(uri)
    if scheme.check is not None:
        _resolve(scheme, scheme.check)(uri)


def _resolve(scheme: PolicyScheme, entry: str | Callable[..., Any]) -> Callable[..., Any]:
    if callable(entry):
        return entry
    module_name, _, attr = entry.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)  # then the attribute path below it
    except ModuleNotFoundError as exc:
        hint = f"; install it with: pip install 'evo0-eval[{scheme.extra}]'" if scheme.extra else ""
        raise UserError(f"policy scheme {scheme.name!r} needs module {exc.name!r}{hint}") from None
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def options_for(uri: str, options: dict) -> dict:
    """The command-line policy options that apply to this URI's scheme (its `options`: only
    `torch:` takes a factory, device and re-plan horizon; remote clients carry theirs in the
    URI fragment)."""
    scheme = sch.known_scheme(uri)
    taken = scheme.options if scheme is not None else ()
    return {k: v for k, v in options.items() if k in taken and v is not None}
