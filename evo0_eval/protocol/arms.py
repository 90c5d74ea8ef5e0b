"""A protocol's arms: which policies are compared against the baseline (with sweep variants
expanded in place of their swept policy), and the command an operator trial runs to launch
one on the robot.
"""

from __future__ import annotations

from pydantic import Field, PrivateAttr, model_validator

from evo0_eval.ids import Ident
from evo0_eval.ids import first_duplicate as _first_duplicate
from evo0_eval.protocol.fields import Model


class Policies(Model):
    baseline: Ident
    compare: list[Ident] = Field(min_length=1)
    # compare with `sweeps:` expanded (set by Protocol; the fields stay as written)
    _expanded: tuple[str, ...] | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _distinct(self) -> Policies:
        dup = _first_duplicate([self.baseline, *self.compare])
        if dup:
            raise ValueError(f"policy {dup!r} is listed twice (baseline and compare must differ)")
        return self

    @property
    def compared(self) -> list[str]:
        """The compared policies, sweep variants in place of their swept policy."""
        return list(self._expanded) if self._expanded is not None else list(self.compare)

    @property
    def all(self) -> list[str]:
        return [self.baseline, *self.compared]


EXECUTOR_FIELDS = ("policy", "task", "condition", "level", "initial", "trial")


class Executor(Model):
    """A command run for each operator trial (e.g. the robot-side policy launcher).
    Arguments are a list, never a shell line; `{policy}`, `{task}`, `{condition}`, `{level}`,
    `{initial}` and `{trial}` are substituted in each argument and in `artifact`."""

    command: list[str] = Field(min_length=1)
    artifact: str | None = Field(None, description="Path template of a file the command writes")
    timeout_s: float = Field(900, strict=True, gt=0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _known_placeholders(self) -> Executor:
        from evo0_eval.protocol.templates import template_problem

        for text in [*self.command, self.artifact or ""]:
            problem = template_problem(text, EXECUTOR_FIELDS)
            if problem:
                raise ValueError(f"{problem} (in executor)")
        return self
