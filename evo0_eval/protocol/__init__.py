"""Protocol format: typed schema, YAML loader with includes and located errors.

`load_protocol` and `LoadedProtocol` are importable from here; they load pydantic and the
YAML loader only when first used, so the light modules beside them (`cellkey`, `stored`,
`schemes`, `stopping_rules`) stay cheap for a command that never validates a protocol."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from evo0_eval.protocol.loader import LoadedProtocol, load_protocol

__all__ = ["LoadedProtocol", "load_protocol"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from evo0_eval.protocol import loader

        return getattr(loader, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
