"""Policy URI schemes, one registry by name: what a binding's scheme means wherever it is read.

A protocol binds a policy to a URI (`scripted:oracle`, `ws://host:8000`, `torch:ckpt`); the
scheme says how the policy is built (a lazily imported `"module:attr"` factory, so naming a
scheme loads no websockets or torch), which pip extra that needs, whether it is a test double
(reports label it and leave its latencies out), whether it is a small sim-trained model
(headers say so), where a sweep puts a swept parameter (the query of `scripted:`, the
fragment of `ws://` and `learned:`, never sent to a server) and which command-line policy
options apply. The policy registry, sweeps, the sim's checks and the report ask the scheme,
never compare URI prefixes.

It lives with the protocol (the pure core) because sweeps derive variant URIs from it; the
factories behind it are built in `evo0_eval.policies.registry`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from evo0_eval.errors import UserError

SweepSlot = Literal["query", "fragment"]


@dataclass(frozen=True)
class PolicyScheme:
    """One scheme and its traits. `factory` is `"module:attr"` (imported when first used) or
    a callable `factory(uri, **options) -> Policy`; `check` is an optional `"module:attr"`
    that raises ValueError for a malformed URI of the scheme without building anything."""

    name: str
    factory: str | Callable[..., Any]
    extra: str | None = None  # the pip extra its factory's module comes with
    test_double: bool = False
    sim_trained: bool = False
    sweep_slot: SweepSlot | None = None
    options: tuple[str, ...] = ()  # command-line policy options it takes
    check: str | None = None

    @property
    def prefix(self) -> str:
        return f"{self.name}:"


_SCHEMES: dict[str, PolicyScheme] = {}


def register(scheme: PolicyScheme) -> PolicyScheme:
    """Add a scheme; a name that is already taken is refused rather than silently replaced."""
    if scheme.name in _SCHEMES:
        raise ValueError(f"policy scheme {scheme.name!r} is already registered")
    if not scheme.name.isidentifier():
        raise ValueError(f"policy scheme {scheme.name!r} must be a plain word")
    _SCHEMES[scheme.name] = scheme
    return scheme


def scheme_names() -> list[str]:
    return sorted(_SCHEMES)


def scheme_of(uri: str) -> str:
    """The URI's scheme (lower case); a string that is no URI is one line saying so."""
    scheme, sep, _ = uri.partition(":")
    if not sep or not scheme:
        raise UserError(
            f"policy {uri!r} is not a URI (expected e.g. scripted:oracle, "
            "ws://host:8000, torch:checkpoint.safetensors)"
        )
    return scheme.lower()


def policy_scheme(uri: str) -> PolicyScheme:
    """The scheme of `uri`, or a UserError with a did-you-mean hint and the known schemes."""
    name = scheme_of(uri)
    try:
        return _SCHEMES[name]
    except KeyError:
        from evo0_eval.suggest import did_you_mean

        raise UserError(
            f"unknown policy scheme {name!r} in {uri!r}"
            f"{did_you_mean(name, _SCHEMES)}; known: {', '.join(scheme_names())}"
        ) from None


def known_scheme(uri: str) -> PolicyScheme | None:
    """The scheme of a stored binding, or None for one that is no URI or no known scheme
    (a report of an old or foreign database still shows it, untraited)."""
    name, sep, _ = uri.partition(":")
    return _SCHEMES.get(name.lower()) if sep else None


def is_test_double(uri: str) -> bool:
    scheme = known_scheme(uri)
    return scheme is not None and scheme.test_double


def is_sim_trained(uri: str) -> bool:
    scheme = known_scheme(uri)
    return scheme is not None and scheme.sim_trained


def double_prefixes() -> tuple[str, ...]:
    """The binding prefixes of every test-double scheme (for SQL that leaves them out)."""
    return tuple(s.prefix for s in _SCHEMES.values() if s.test_double)


register(
    PolicyScheme(
        "scripted",
        "evo0_eval.policies.scripted:make_scripted",
        test_double=True,
        sweep_slot="query",
        check="evo0_eval.policies.scripted:parse_uri",
    )
)
for _ws in ("ws", "wss"):
    register(
        PolicyScheme(
            _ws, "evo0_eval.policies.remote:RemotePolicy.from_uri", "remote", sweep_slot="fragment"
        )
    )
register(
    PolicyScheme(
        "torch",
        "evo0_eval.policies.torch_policy:TorchPolicy.from_uri",
        "torch",
        options=("factory", "device", "replan_steps"),
    )
)
register(
    PolicyScheme(
        "learned",
        "evo0_eval.policies.learned.policy:make_learned",
        "torch",
        sim_trained=True,
        sweep_slot="fragment",
    )
)
