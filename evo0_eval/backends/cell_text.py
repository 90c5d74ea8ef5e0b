"""A cell's set-up and instruction as every operator face shows them (the terminal's `Setup:`
and `Instruction:` lines, the console's trial page): one wording, so the two faces never
describe a trial differently."""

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


def instruction_note(cell: Cell) -> str:
    """'' when the cell keeps the task's instruction; else the note both faces print after
    the changed one, so the operator does not "correct" the robot's prompt back."""
    if cell.instruction == cell.task.instruction:
        return ""
    return f"this condition's instruction; the task's: {cell.task.instruction}"


def instruction_text(cell: Cell) -> str:
    """The words the policy is given in this cell (the router sends them as openpi's
    `prompt`), with the note when a level changed them. Nothing here depends on the policy."""
    note = instruction_note(cell)
    return f"{cell.instruction} ({note})" if note else cell.instruction
