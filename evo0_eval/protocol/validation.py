"""Turn pydantic errors and cross-field checks into `FILE:LINE:COL: message` lines."""

from __future__ import annotations

import string
from typing import Any

from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

from evo0_eval import scores
from evo0_eval.protocol import analysis_plan, arms, schema, tasks
from evo0_eval.protocol.identity import Identity, unknown_policies
from evo0_eval.protocol.safety import EndEffector, Safety, SafetyDim
from evo0_eval.protocol.sweeps import Sweep, sweep_errors
from evo0_eval.protocol.templates import template_problem
from evo0_eval.protocol.yamlnodes import Located, Path_
from evo0_eval.suggest import did_you_mean
from evo0_eval.textsafe import excerpt

SETUP_FIELDS = ("initial",)

_SCORE_MODELS = {name: scores.kind_class(name) for name in scores.kinds()}
_LIST_ITEM_MODELS: dict[str, type[BaseModel]] = {
    "tasks": tasks.Task,
    "conditions": tasks.Condition,
    "levels": tasks.Level,
    "sweeps": Sweep,
    "dims": SafetyDim,
}
_DICT_MODELS: dict[str, type[BaseModel]] = {
    "policies": arms.Policies,
    "analysis": analysis_plan.Analysis,
    "identity": Identity,
    "safety": Safety,
    "end_effector": EndEffector,
}


def format_validation_error(exc: ValidationError, located: Located) -> list[str]:
    lines = []
    for err in exc.errors():
        path = _data_path(err["loc"], located.data)
        if err["type"] == "extra_forbidden":
            lines.append(_unknown_key(path, located))
            continue
        where = _where(path, located)
        dotted = _dotted(path)
        msg = _message(err)
        lines.append(f"{where}: {dotted + ': ' if dotted else ''}{msg}")
    return lines


def _message(err: ErrorDetails) -> str:
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if err["type"] == "missing":
        return "required key is missing"
    if err["type"] == "union_tag_invalid":
        return f"unknown score kind; expected one of {', '.join(_SCORE_MODELS)}"
    if err["type"] == "union_tag_not_found":
        *first, last = _SCORE_MODELS
        return f"score needs a 'kind' ({' or '.join(filter(None, [', '.join(first), last]))})"
    if err["type"] in (
        "greater_than_equal",
        "less_than_equal",
        "too_short",
        "string_pattern_mismatch",
    ):
        return f"{msg} (got {excerpt(err.get('input'))})"
    return msg


def _data_path(loc: tuple[str | int, ...], data: Any) -> Path_:
    """pydantic adds union tags (e.g. 'rings') to locations; keep only real data keys."""
    path: list[str | int] = []
    node = data
    for part in loc:
        if (isinstance(node, dict) and part in node) or (
            isinstance(node, list) and isinstance(part, int) and part < len(node)
        ):
            path.append(part)
            node = node[part]  # type: ignore[index]  # an int on the list branch (mypy loses the `or`)
        elif isinstance(node, dict) and isinstance(part, str) and part not in _SCORE_MODELS:
            path.append(part)  # a missing key: point at its parent, name the key
            node = None
    return tuple(path)


def _where(path: Path_, located: Located) -> str:
    for cut in range(len(path), -1, -1):
        if path[:cut] in located.where:
            return located.where[path[:cut]]
    return "<protocol>:1:1"


def _dotted(path: Path_) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _unknown_key(path: Path_, located: Located) -> str:
    key = path[-1]
    where = located.key_where.get(path) or _where(path, located)
    model = model_at(path[:-1], located.data)
    hint = (
        did_you_mean(key, model.model_fields)
        if model and isinstance(key, str) and len(key) <= 64
        else ""
    )
    parent = _dotted(path[:-1])
    return f"{where}: unknown key {excerpt(key)}{' in ' + parent if parent else ''}{hint}"


def model_at(path: Path_, data: Any) -> type[BaseModel] | None:
    """The schema model that governs the mapping at `path` in the raw data."""
    model: type[BaseModel] | None = schema.Protocol
    node = data
    for i, part in enumerate(path):
        # `path` is a path into `data`: its str parts index mappings, its int parts lists
        node = node[part] if isinstance(node, (dict, list)) else None  # type: ignore[index]
        if isinstance(part, int):
            continue
        if part in _LIST_ITEM_MODELS and i + 1 < len(path):
            model = _LIST_ITEM_MODELS[part]
        elif part in _DICT_MODELS:
            model = _DICT_MODELS[part]
        elif part == "score":
            kind: Any = node.get("kind") if isinstance(node, dict) else None
            model = _SCORE_MODELS.get(kind)
        elif (
            part == "sim"
            or part == "labels"
            or (model is not None and part in model.model_fields and i == len(path) - 1)
        ):
            model = None
    return model


def duplicate_id_errors(located: Located) -> list[str]:
    """Point at the second occurrence of each duplicated id (pydantic only sees the first)."""
    data = located.data if isinstance(located.data, dict) else {}
    lines: list[str] = []
    groups: list[tuple[Path_, Any, str]] = [
        (("tasks",), data.get("tasks"), "task id"),
        (("conditions",), data.get("conditions"), "condition id"),
    ]
    conditions = data.get("conditions")
    for i, cond in enumerate(conditions if isinstance(conditions, list) else []):
        if isinstance(cond, dict):
            groups.append((("conditions", i, "levels"), cond.get("levels"), "level id"))
    for base, items, label in groups:
        seen: set[str] = set()
        for j, item in enumerate(items if isinstance(items, list) else []):
            ident = item.get("id") if isinstance(item, dict) else None
            if not isinstance(ident, str):
                continue
            if ident in seen:
                lines.append(
                    f"{_where(base + (j, 'id'), located)}: duplicate {label} {excerpt(ident)}"
                )
            seen.add(ident)
    return lines


def extra_checks(protocol: schema.Protocol, located: Located) -> list[str]:
    """Checks that need the whole validated protocol (with locations)."""
    setups: list[tuple[Path_, str]] = [
        (("tasks", i, "setup"), t.setup) for i, t in enumerate(protocol.tasks)
    ]
    for i, cond in enumerate(protocol.conditions):
        setups.append((("conditions", i, "setup"), cond.setup))
        setups += [
            (("conditions", i, "levels", j, "setup"), lv.setup) for j, lv in enumerate(cond.levels)
        ]
    lines = [
        f"{_where(('sweeps', i, 'policy'), located)}: sweeps[{i}].policy: {msg}"
        for i, msg in sweep_errors(
            protocol.policies.baseline, list(protocol.policies.compare), list(protocol.sweeps)
        )
    ]
    for path, text in setups:
        problem = template_problem(text, SETUP_FIELDS)
        if problem:
            lines.append(f"{_where(path, located)}: {_dotted(path)}: {problem}")
    return lines + instruction_problems(protocol, located) + identity_problems(protocol, located)


def _uses_task_instruction(text: str) -> bool:
    fields = string.Formatter().parse(text)  # it passed template_problem, so it parses
    return any(name == tasks.INSTRUCTION_FIELD for _, name, _, _ in fields)


def instruction_problems(protocol: schema.Protocol, located: Located) -> list[str]:
    """A level's instruction written out in full (no {instruction}) replaces the words of
    every task its condition runs: right for one task, a mistake for two (one task would be
    told the other's instruction)."""
    lines = []
    for i, cond in enumerate(protocol.conditions):
        tasks = cond.tasks if cond.tasks is not None else [t.id for t in protocol.tasks]
        if len(tasks) < 2:
            continue
        texts: list[tuple[Path_, str | None]] = [
            (("conditions", i, "instruction"), cond.instruction)
        ]
        texts += [
            (("conditions", i, "levels", j, "instruction"), lv.instruction)
            for j, lv in enumerate(cond.levels)
        ]
        for path, text in texts:
            if text is not None and not _uses_task_instruction(text):
                lines.append(
                    f"{_where(path, located)}: {_dotted(path)}: a whole instruction (no "
                    f"{{instruction}}) under condition {cond.id!r}, which runs "
                    f"{len(tasks)} tasks ({', '.join(tasks)}): name one with `tasks:`, or "
                    "write it around {instruction}"
                )
    return lines


def identity_problems(protocol: schema.Protocol, located: Located) -> list[str]:
    """`identity.allow_change` may name only the protocol's policies (sweep variants too)."""
    names = list(dict.fromkeys([*protocol.policies.all, *protocol.policies.compare]))
    problem = unknown_policies(protocol.identity, names)
    path: Path_ = ("identity", "allow_change")
    return [f"{_where(path, located)}: {problem}"] if problem else []
