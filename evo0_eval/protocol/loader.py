"""Load a protocol file: resolve `include:`, validate, and report every error with its location.

Merge rule (as lm-evaluation-harness, but typed): local keys win; mappings merge key by key;
lists of items with an `id` (tasks, conditions, levels) merge item by item on `id`, new ids
appended; any other list is replaced whole. Include cycles are errors.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from evo0_eval.errors import ProtocolErrors
from evo0_eval.protocol import limits
from evo0_eval.protocol.pinned import protocol_from_json as protocol_from_json  # re-exported
from evo0_eval.protocol.schema import Protocol
from evo0_eval.protocol.validation import (
    duplicate_id_errors,
    extra_checks,
    format_validation_error,
)
from evo0_eval.protocol.yamlnodes import Located, Path_, read_yaml_file
from evo0_eval.textsafe import excerpt, visible


@dataclass
class LoadedProtocol:
    protocol: Protocol
    path: Path
    source_text: str
    canonical_json: str
    sha256: str
    where: dict[Path_, str] = field(default_factory=dict, repr=False)

    def locate(self, path: tuple[str | int, ...]) -> str:
        """FILE:LINE:COL of the deepest known prefix of `path` (for later validators)."""
        for cut in range(len(path), -1, -1):
            if path[:cut] in self.where:
                return self.where[path[:cut]]
        return f"{self.path}:1:1"


def load_protocol(
    path: str | os.PathLike[str], *, allow_include_outside: bool = False, planned: bool = True
) -> LoadedProtocol:
    """Load and validate; raise ProtocolErrors listing every problem found.

    Includes must stay inside the protocol's tree (see `include_root`) unless
    `allow_include_outside`: a protocol from elsewhere cannot make us read, and then quote in
    error messages, arbitrary files such as /etc/shadow. The size caps (protocol/limits.py)
    are checked on the merged mapping before the model builds anything; `planned=False`
    (an import, whose trials come from its file) leaves the planned-trials cap out."""
    file = Path(path)
    root = None if allow_include_outside else include_root(file)
    merged = _resolve(file, stack=(), ctx=_Context(root))
    if merged.errors:
        raise ProtocolErrors(_dedupe(merged.errors))
    if not isinstance(merged.data, dict):
        raise ProtocolErrors(
            [f"{merged.where.get((), str(file) + ':1:1')}: a protocol must be a mapping"]
        )
    too_big = limits.problems(
        merged.data, _locator(merged, file), limits.current(), planned=planned
    )
    if too_big:
        raise ProtocolErrors(too_big)
    errors = duplicate_id_errors(merged)
    try:
        protocol = Protocol.model_validate(merged.data)
    except ValidationError as exc:
        errors.extend(format_validation_error(exc, merged))
        raise ProtocolErrors(_dedupe(errors)) from None
    errors.extend(extra_checks(protocol, merged))
    if errors:
        raise ProtocolErrors(_dedupe(errors))
    canonical = canonical_json(protocol)
    return LoadedProtocol(
        protocol=protocol,
        path=file,
        source_text=merged.text or "",
        canonical_json=canonical,
        sha256=hashlib.sha256(canonical.encode()).hexdigest(),
        where=merged.where,
    )


def _locator(merged: Located, file: Path) -> limits.Where:
    """FILE:LINE:COL of the deepest located prefix of a data path."""

    def where(path: tuple[str | int, ...]) -> str:
        for cut in range(len(path), -1, -1):
            if path[:cut] in merged.where:
                return merged.where[path[:cut]]
        return f"{file}:1:1"

    return where


ROOT_MARKER = ".evo0-protocols"


def include_root(file: Path) -> Path:
    """The directory tree includes may read from: the top-level file's directory, widened to the
    nearest enclosing directory that holds a `.evo0-protocols` marker file (so that
    protocols/sim/x.yaml may include ../x.yaml when protocols/ is marked)."""
    start = file.absolute().parent.resolve()
    for directory in (start, *start.parents):
        if (directory / ROOT_MARKER).is_file():
            return directory
    return start


# Keys added to the schema after campaigns were first pinned: omitted from the canonical JSON
# while unset, so a protocol that does not use them hashes exactly as before they existed
# (a changed sha256 would refuse to resume every campaign recorded earlier).
LATER_KEYS = {
    "protocol": ("stopping",),
    "task": ("stopping", "reference_photo"),
    "condition": ("instruction",),
    "level": ("instruction",),
}
# Keys added after the canonical form froze: left out at their default, so an unchanged
# protocol keeps its sha256 (and an unfinished campaign keeps resuming) across upgrades.
_LATER_DEFAULTS = {"ask_tags": "on_failure"}


def canonical_json(protocol: Protocol) -> str:
    data = protocol.model_dump(mode="json")
    _drop_unset(data, LATER_KEYS["protocol"])
    for task in data.get("tasks", []):
        _drop_unset(task, LATER_KEYS["task"])
    for condition in data.get("conditions", []):
        _drop_unset(condition, LATER_KEYS["condition"])
        for level in condition.get("levels", []):
            _drop_unset(level, LATER_KEYS["level"])
    for key, default in _LATER_DEFAULTS.items():
        if data.get(key) == default:
            del data[key]
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def _drop_unset(data: dict[str, Any], keys: tuple[str, ...]) -> None:
    for key in keys:
        if data.get(key, 0) is None:
            del data[key]


MAX_FILES = 64


@dataclass
class _Context:
    """Shared by one load: the include root (None = anywhere) and the files read so far, so a
    diamond of includes repeated many times cannot multiply the work."""

    root: Path | None
    files: int = 0


def _resolve(file: Path, stack: tuple[Path, ...], ctx: _Context) -> Located:
    shown = str(file)
    ctx.files += 1
    if ctx.files > MAX_FILES:
        return Located(data=None, errors=[f"{shown}:1:1: more than {MAX_FILES} files included"])
    located = read_yaml_file(file, shown)
    if located.errors or not isinstance(located.data, dict) or "include" not in located.data:
        return located
    includes = located.data.pop("include")
    inc_where = located.where.get(("include",), f"{shown}:1:1")
    names = includes if isinstance(includes, list) else [includes]
    base = Located(data={})
    for name in names:
        target, error = _include_target(file, name, stack, ctx.root)
        if error:
            located.errors.append(f"{inc_where}: {error}")
            continue
        assert target is not None  # _include_target gives a target or an error
        included = _resolve(target, stack + (file.resolve(),), ctx)
        if ctx.files > MAX_FILES:
            located.errors.extend(included.errors)
            break
        if included.errors:
            located.errors.extend(included.errors)
        elif not isinstance(included.data, dict):
            located.errors.append(f"{inc_where}: included file {excerpt(name)} is not a mapping")
        else:
            base = _merge_located(base, included)
    if located.errors:
        return Located(data=None, errors=located.errors)
    merged = _merge_located(base, located)
    merged.text = located.text
    return merged


def _include_target(
    file: Path, name: Any, stack: tuple[Path, ...], root: Path | None
) -> tuple[Path | None, str | None]:
    """The resolved file an include names, or the one-line reason it may not be read."""
    if not isinstance(name, str) or not name:
        return None, "include must be a file name or a list of them"
    if "\x00" in name:
        return None, f"include name {excerpt(name)} contains a NUL byte"
    try:
        target = (file.parent / name).resolve()
    except (OSError, RuntimeError, ValueError):
        return None, f"cannot resolve include {excerpt(name)}"
    if root is not None and not target.is_relative_to(root):
        return None, (
            f"include {excerpt(name)} is outside the protocol's directory {excerpt(str(root), 60)} "
            "(use --allow-include-outside to permit it)"
        )
    if target in stack or target == file.resolve():
        chain = " -> ".join(str(p) for p in (*stack, file.resolve(), target))
        return None, f"include cycle: {chain}"
    try:
        found = target.exists()
    except OSError as exc:  # a name too long for the file system (ENAMETOOLONG), a loop...
        return None, f"cannot read include {excerpt(name)}: {visible(exc.strerror or exc)}"
    if not found:
        return (
            None,
            f"included file not found: {visible(name) if len(name) <= 40 else excerpt(name)}",
        )
    return target, None


def _merge_located(base: Located, top: Located) -> Located:
    where = dict(base.where)
    key_where = dict(base.key_where)
    data = _merge(base.data, top.data, (), where, top.where, key_where, top.key_where)
    if () in top.where:  # the including file's top: where protocol-wide errors point
        where[()] = top.where[()]
    return Located(
        data=data, where=where, key_where=key_where, errors=base.errors + top.errors, text=top.text
    )


_Where = dict[Path_, str]  # a Located's `where` or `key_where`


def _merge(
    low: Any,
    high: Any,
    path: Path_,
    where: _Where,
    high_where: _Where,
    key_where: _Where,
    high_key_where: _Where,
) -> Any:
    def take(p: Path_, src_p: Path_) -> None:
        for table, src in ((where, high_where), (key_where, high_key_where)):
            for k, v in src.items():
                if k[: len(src_p)] == src_p:
                    table[p + k[len(src_p) :]] = v

    if isinstance(low, dict) and isinstance(high, dict):
        out = dict(low)
        for key, value in high.items():
            if key in low:
                out[key] = _merge(
                    low[key], value, path + (key,), where, high_where, key_where, high_key_where
                )
            else:
                out[key] = value
                take(path + (key,), path + (key,))
        return out
    if _is_id_list(low) and _is_id_list(high):
        return _merge_id_lists(low, high, path, where, high_where, key_where, high_key_where, take)
    for table in (where, key_where):
        for k in [k for k in table if k[: len(path)] == path and len(k) > len(path)]:
            del table[k]
    take(path, path)
    return high


def _merge_id_lists(
    low: list[Any],
    high: list[Any],
    path: Path_,
    where: _Where,
    high_where: _Where,
    key_where: _Where,
    high_key_where: _Where,
    take: Callable[[Path_, Path_], None],
) -> list[Any]:
    index = {item["id"]: i for i, item in enumerate(low)}
    out = list(low)
    for j, item in enumerate(high):
        if item["id"] in index:
            i = index[item["id"]]
            remapped = {
                path + (i,) + k[len(path) + 1 :]: v
                for k, v in high_where.items()
                if k[: len(path) + 1] == path + (j,)
            }
            remapped_keys = {
                path + (i,) + k[len(path) + 1 :]: v
                for k, v in high_key_where.items()
                if k[: len(path) + 1] == path + (j,)
            }
            out[i] = _merge(low[i], item, path + (i,), where, remapped, key_where, remapped_keys)
        else:
            new_i = len(out)
            out.append(item)
            for table, src in ((where, high_where), (key_where, high_key_where)):
                for k, v in src.items():
                    if k[: len(path) + 1] == path + (j,):
                        table[path + (new_i,) + k[len(path) + 1 :]] = v
    return out


def _is_id_list(value: Any) -> bool:
    return (
        isinstance(value, list)
        and bool(value)
        and all(isinstance(v, dict) and isinstance(v.get("id"), str) for v in value)
    )


def _dedupe(lines: list[str]) -> list[str]:
    return list(dict.fromkeys(lines))
