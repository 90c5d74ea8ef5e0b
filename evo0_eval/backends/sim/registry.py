"""A small name registry (lm-eval-harness's idea): classes register themselves under a name,
a second class under a taken name is refused, and a miss answers with the nearest name.

Members live one per module in a package; the package is imported module by module the first
time a name is looked up, so adding a scene or a disturbance is adding one file.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class Registry(Generic[T]):
    def __init__(self, kind: str, package: str, name_of: Callable[[type[T]], str]):
        self.kind, self.package, self._name_of = kind, package, name_of
        self._members: dict[str, type[T]] = {}
        self._loaded = False

    def register(self, cls: type[T]) -> type[T]:
        """Class decorator. Re-registering the same class (a module imported twice) is a no-op."""
        name = self._name_of(cls)
        old = self._members.get(name)
        if old is not None and (old.__module__, old.__qualname__) != (
            cls.__module__,
            cls.__qualname__,
        ):
            raise ValueError(
                f"{self.kind} {name!r} is already registered by {old.__module__}.{old.__qualname__}"
            )
        self._members[name] = cls
        return cls

    def _load(self) -> None:
        """Import every public module of the package once (each registers what it defines)."""
        if self._loaded:
            return
        self._loaded = True
        pkg = importlib.import_module(self.package)
        for info in pkgutil.iter_modules(pkg.__path__):
            if not info.name.startswith("_") and info.name != "base":
                importlib.import_module(f"{self.package}.{info.name}")

    def names(self) -> list[str]:
        self._load()
        return sorted(self._members)

    def __contains__(self, name: object) -> bool:
        self._load()
        return isinstance(name, str) and name in self._members

    def unknown(self, name: object) -> str:
        """`unknown scene 'centring' (did you mean 'centering'?); known: ...`"""
        from evo0_eval.suggest import did_you_mean
        from evo0_eval.textsafe import excerpt

        return (
            f"unknown {self.kind} {excerpt(name)}{did_you_mean(str(name), self.names())}; "
            f"known: {', '.join(self.names())}"
        )

    def get(self, name: str) -> type[T]:
        if name not in self:
            raise LookupError(self.unknown(name))
        return self._members[name]
