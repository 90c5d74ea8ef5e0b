"""YAML to plain data plus a map from each key path to its FILE:LINE:COL, in bounded time and memory.

PyYAML's composer keeps marks on every node; we build the data ourselves so that every
error can point at the exact place, and duplicate keys are errors instead of silent overwrites.

A protocol may come from someone else, so parsing is bounded before it starts: files are read
only when they are regular files, at most MAX_BYTES of them; a streaming pass over the parser's
events refuses deep nesting before the (recursive) composer sees it; building counts every node
it produces, aliases included, so an alias bomb or a self-referential anchor stops at MAX_NODES;
and only plain scalars, lists and mappings are accepted (no tags, no merge keys, no huge ints).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import yaml

from evo0_eval.textsafe import excerpt, visible

Path_ = tuple[str | int, ...]

MAX_BYTES = 1 << 20  # 1 MiB per file: the shipped protocols are ~3 kB
MAX_DEPTH = 64
MAX_NODES = 50_000  # nodes built per file, every alias expansion counted again
MAX_INT_DIGITS = 30
MAX_CHARS = 4 * MAX_BYTES  # text built per file: an alias to a long string counts each use

_SCALAR_TAGS = {f"tag:yaml.org,2002:{t}" for t in ("str", "int", "float", "bool", "null")}
_IMPLICIT_TAGS = _SCALAR_TAGS | {"tag:yaml.org,2002:timestamp"}
_COLLECTION_TAGS = {"tag:yaml.org,2002:seq", "tag:yaml.org,2002:map"}
_MERGE = "tag:yaml.org,2002:merge"
# libyaml when present: the pure-Python scanner is far slower, and hostile input is big.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


@dataclass
class Located:
    """Plain data from one YAML file, with a location for every path in it."""

    data: Any
    where: dict[Path_, str] = field(default_factory=dict)
    key_where: dict[Path_, str] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    text: str | None = None


class _Refused(Exception):
    """A construct we do not build; carries its one-line, located message."""


def _mark(file: str, node: yaml.Node | yaml.Event) -> str:
    mark = cast(yaml.Mark, node.start_mark)  # composed nodes and events always carry one
    return f"{file}:{mark.line + 1}:{mark.column + 1}"


def parse_yaml(text: str, file: str) -> Located:
    out = Located(data=None, text=text)
    try:
        _check_events(text, file)
        root = yaml.compose(text, Loader=_LOADER)
        if root is None:
            out.errors.append(f"{file}:1:1: the file is empty")
            return out
        out.data = _Builder(file, out).build(root, ())
    except _Refused as exc:
        out.errors.append(str(exc))
        out.data = None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        loc = f"{file}:{mark.line + 1}:{mark.column + 1}" if mark else f"{file}:1:1"
        problem = str(exc.problem or exc.context)
        out.errors.append(f"{loc}: YAML syntax error: {_short(problem)}")
    except yaml.reader.ReaderError as exc:
        # libyaml counts UTF-8 bytes, the Python reader characters
        seq = text.encode("utf-8", "surrogatepass") if _LOADER is not yaml.SafeLoader else text
        nl = b"\n" if isinstance(seq, bytes) else "\n"
        # nl is bytes exactly when seq is: the pair is never mixed
        line = seq.count(nl, 0, exc.position) + 1  # type: ignore[arg-type]
        col = exc.position - (seq.rfind(nl, 0, exc.position) + 1) + 1  # type: ignore[arg-type]
        char = chr(exc.character) if isinstance(exc.character, int) else exc.character
        out.errors.append(
            f"{file}:{line}:{col}: character {char!r} is not allowed in YAML "
            "(write it as an escape in a double-quoted string)"
        )
    except yaml.YAMLError as exc:
        out.errors.append(f"{file}:1:1: YAML error: {_short(str(exc))}")
    return out


def _short(message: str, limit: int = 120) -> str:
    """Parser messages can quote user text (an alias name, a character); keep them one short line."""
    one = visible(" ".join(message.split("\n")))
    return one if len(one) <= limit else one[:limit] + "..."


def _check_events(text: str, file: str) -> None:
    """Refuse nesting deeper than MAX_DEPTH and documents of more than MAX_NODES events, before
    the recursive composer could overflow the stack or build a huge node graph."""
    depth = 0
    count = 0
    for event in yaml.parse(text, Loader=_LOADER):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                raise _Refused(f"{_mark(file, event)}: nesting deeper than {MAX_DEPTH} levels")
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
        count += 1  # noqa: SIM113  events, not loop items: the loop also breaks off early
        if count > MAX_NODES:
            raise _Refused(f"{_mark(file, event)}: more than {MAX_NODES} YAML nodes")


class _Builder:
    """Builds plain data from composed nodes, counting nodes so shared aliases cannot explode."""

    def __init__(self, file: str, out: Located):
        self.file = file
        self.out = out
        self.count = 0
        self.chars = 0
        self.active: set[int] = set()

    def build(self, node: yaml.Node, path: Path_) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise _Refused(
                f"{_mark(self.file, node)}: more than {MAX_NODES} YAML nodes "
                "(aliases are expanded where they are used)"
            )
        if len(path) > MAX_DEPTH:
            raise _Refused(f"{_mark(self.file, node)}: nesting deeper than {MAX_DEPTH} levels")
        self.out.where[path] = _mark(self.file, node)
        if isinstance(node, yaml.ScalarNode):
            return self.scalar(node)
        if node.tag not in _COLLECTION_TAGS:
            raise self.refuse_tag(node)
        if id(node) in self.active:
            raise _Refused(f"{_mark(self.file, node)}: an anchor refers to itself")
        self.active.add(id(node))
        try:
            if isinstance(node, yaml.MappingNode):
                return self.mapping(node, path)
            return [self.build(item, path + (i,)) for i, item in enumerate(node.value)]
        finally:
            self.active.discard(id(node))

    def mapping(self, node: yaml.MappingNode, path: Path_) -> dict[Any, Any]:
        result: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            if key_node.tag == _MERGE:
                raise _Refused(
                    f"{_mark(self.file, key_node)}: merge keys (<<) are not supported; "
                    "use include: to share settings"
                )
            if not isinstance(key_node, yaml.ScalarNode):
                self.out.errors.append(
                    f"{_mark(self.file, key_node)}: mapping keys must be plain values"
                )
                continue
            key = self.scalar(key_node)
            if key in result:
                self.out.errors.append(
                    f"{_mark(self.file, key_node)}: duplicate key {excerpt(key)}"
                )
                continue
            self.out.key_where[path + (key,)] = _mark(self.file, key_node)
            result[key] = self.build(value_node, path + (key,))
        return result

    def scalar(self, node: yaml.ScalarNode) -> Any:
        if node.tag not in _IMPLICIT_TAGS:
            raise self.refuse_tag(node)
        self.chars += len(node.value)
        if self.chars > MAX_CHARS:
            raise _Refused(
                f"{_mark(self.file, node)}: more than {MAX_CHARS // MAX_BYTES} MiB of text "
                "(aliases are expanded where they are used)"
            )
        if node.tag == "tag:yaml.org,2002:int" and len(node.value.lstrip("+-")) > MAX_INT_DIGITS:
            raise _Refused(
                f"{_mark(self.file, node)}: integer with more than {MAX_INT_DIGITS} digits"
            )
        loader = yaml.SafeLoader("")
        try:
            return loader.construct_object(node, deep=True)
        except Exception as exc:  # noqa: BLE001 - PyYAML's constructors raise anything for a bad
            # explicitly tagged value (`!!timestamp abc`: AttributeError, `!!bool abc`: KeyError)
            kind = node.tag.rsplit(":", 1)[-1]
            said = str(exc) if isinstance(exc, (yaml.YAMLError, ValueError, OverflowError)) else ""
            why = _short(said.splitlines()[-1]) if said.strip() else f"not a {kind}"
            raise _Refused(
                f"{_mark(self.file, node)}: invalid {kind} {excerpt(node.value)}: {why}"
            ) from None
        finally:
            loader.dispose()

    def refuse_tag(self, node: yaml.Node) -> _Refused:
        tag = node.tag.replace("tag:yaml.org,2002:", "!!", 1)
        return _Refused(
            f"{_mark(self.file, node)}: YAML tag {excerpt(tag)} is not allowed "
            "(only plain values, lists and mappings)"
        )


def read_text_capped(path: Path, shown: str) -> tuple[str | None, str | None]:
    """(text, None) or (None, located error). Only a regular file is read, and at most
    MAX_BYTES + 1 bytes of it, so a device, FIFO or directory can neither hang nor exhaust memory."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        return None, f"{shown}:1:1: file not found"
    except (OSError, ValueError) as exc:
        return (
            None,
            f"{shown}:1:1: cannot read file: {_short(getattr(exc, 'strerror', None) or str(exc))}",
        )
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None, f"{shown}:1:1: not a regular file"
        with os.fdopen(fd, "rb", closefd=False) as fh:
            raw = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        return None, f"{shown}:1:1: cannot read file: {_short(exc.strerror or str(exc))}"
    finally:
        os.close(fd)
    if len(raw) > MAX_BYTES:
        return None, f"{shown}:1:1: file is larger than {MAX_BYTES // 1024} KiB"
    try:
        return raw.decode("utf-8"), None
    except UnicodeDecodeError as exc:
        return None, f"{shown}:1:1: not UTF-8 text (byte {exc.start})"


def read_yaml_file(path: Path, shown: str) -> Located:
    text, error = read_text_capped(path, shown)
    if error:
        return Located(data=None, errors=[error])
    assert text is not None  # read_text_capped gives text or an error, never neither
    located = parse_yaml(text, shown)
    located.where.setdefault((), f"{shown}:1:1")
    return located
