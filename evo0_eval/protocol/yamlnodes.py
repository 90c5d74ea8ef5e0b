"""YAML to plain data plus a map from each key path to its FILE:LINE:COL.

PyYAML's composer keeps marks on every node; we build the data ourselves so that every
error can point at the exact place, and duplicate keys are errors instead of silent overwrites.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

Path_ = tuple[str | int, ...]


@dataclass
class Located:
    """Plain data from one YAML file, with a location for every path in it."""

    data: Any
    where: dict[Path_, str] = field(default_factory=dict)
    key_where: dict[Path_, str] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)


def _mark(file: str, node: yaml.Node) -> str:
    return f"{file}:{node.start_mark.line + 1}:{node.start_mark.column + 1}"


def parse_yaml(text: str, file: str) -> Located:
    out = Located(data=None)
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        loc = f"{file}:{mark.line + 1}:{mark.column + 1}" if mark else f"{file}:1:1"
        out.errors.append(f"{loc}: YAML syntax error: {exc.problem or exc.context}")
        return out
    except yaml.YAMLError as exc:
        out.errors.append(f"{file}:1:1: YAML error: {exc}")
        return out
    if root is None:
        out.errors.append(f"{file}:1:1: the file is empty")
        return out
    out.data = _build(root, (), file, out)
    return out


def _build(node: yaml.Node, path: Path_, file: str, out: Located) -> Any:
    out.where[path] = _mark(file, node)
    if isinstance(node, yaml.MappingNode):
        result: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = _scalar(key_node)
            if isinstance(key, (list, dict)):
                out.errors.append(f"{_mark(file, key_node)}: mapping keys must be plain values")
                continue
            if key in result:
                out.errors.append(f"{_mark(file, key_node)}: duplicate key {key!r}")
                continue
            out.key_where[path + (key,)] = _mark(file, key_node)
            result[key] = _build(value_node, path + (key,), file, out)
        return result
    if isinstance(node, yaml.SequenceNode):
        return [_build(item, path + (i,), file, out) for i, item in enumerate(node.value)]
    return _scalar(node)


def _scalar(node: yaml.Node) -> Any:
    if not isinstance(node, yaml.ScalarNode):
        return [] if isinstance(node, yaml.SequenceNode) else {}
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_object(node, deep=True)
    finally:
        loader.dispose()


def read_yaml_file(path: Path, shown: str) -> Located:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return Located(data=None, errors=[f"{shown}:1:1: file not found"])
    except (OSError, UnicodeDecodeError) as exc:
        return Located(data=None, errors=[f"{shown}:1:1: cannot read file: {exc}"])
    located = parse_yaml(text, shown)
    located.where.setdefault((), f"{shown}:1:1")
    return located
