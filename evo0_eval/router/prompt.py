"""The instruction a trial's policy is given, as openpi's `prompt` observation key.

A protocol whose conditions change the instruction (`instruction:` on a level) makes the
words part of the disturbance: the router, not the robot's client, then decides them, and
it sends every trial's cell instruction — the task's own in the base cells, the level's in
the changed ones — so both arms of the matched comparison get the protocol's words. A
protocol without such a level leaves the robot's frames byte for byte as they were.
"""

from __future__ import annotations

from typing import Any

import msgpack

from evo0_eval.protocol.schema import CellKey, Protocol

PROMPT_KEY = "prompt"  # openpi's observation key for the language instruction


def changes_instructions(protocol: Protocol) -> bool:
    """Whether any cell of `protocol` tells its policy other words than its task's."""
    return any(c.instruction != c.task.instruction for c in protocol.cells())


class Prompts:
    """Cell → instruction for one campaign's protocol (None: forward frames unchanged)."""

    def __init__(self, protocol: Protocol):
        self.active = changes_instructions(protocol)
        self._by_cell = {c.key: c.instruction for c in protocol.cells()} if self.active else {}

    def of(self, task: str, condition: str | None, level: str | None) -> str | None:
        return self._by_cell.get(CellKey(task, condition, level)) if self.active else None


def with_prompt(frame: bytes, prompt: str) -> bytes:
    """The request frame with its `prompt` set to `prompt` (added or replaced). Only the
    top-level map is rebuilt: arrays stay tagged maps of raw bytes and are never decoded,
    so the cost is one copy of the frame. The caller checked the frame is a msgpack map."""
    obs: dict[Any, Any] = msgpack.unpackb(frame, raw=False, strict_map_key=False)
    obs[PROMPT_KEY] = prompt
    return msgpack.packb(obs, use_bin_type=True)
