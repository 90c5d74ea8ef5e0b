"""A cell's set-up as every operator face shows it (the terminal's `Setup:` line, the
console's trial page): one wording, so the two faces never describe a trial differently."""

from __future__ import annotations

from evo0_eval.protocol.schema import Cell


def setup_text(cell: Cell, initial: str) -> str:
    parts = [cell.task.setup]
    if cell.condition is not None:
        # a cell has a level exactly when it has a condition
        parts.append(
            cell.condition.setup if cell.level.id == cell.condition.id else cell.level.setup  # type: ignore[union-attr]  # a level exactly when a condition
        )
    text = " ".join(p for p in parts if p)
    return text.replace("{initial}", initial) if text else f"initial condition {initial}"
