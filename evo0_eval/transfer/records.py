"""Reading an import file into (line, row) records without losing or inventing anything.

A spreadsheet's mistakes must not become silently different data: an unterminated quote that
would swallow the following rows into one note, a duplicated or misspelt header, a row with
too few or too many values, latin-1 or UTF-16 text, binary data, a field past the CSV limit,
or a JSON line nested thousands deep. Problems that make the rest of the file unreadable raise
`ImportErrors` at once; a bad row is yielded as a `RowError` so every bad line is reported
together. Either way each message is `FILE:LINE: message` and nothing is imported.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from evo0_eval.errors import UserError
from evo0_eval.report.render.escape import csv_uncell
from evo0_eval.store.reads.execution import METRIC_COLUMNS
from evo0_eval.store.reads.trial_table import COLUMNS

MAX_BYTES = 512 * 1024 * 1024  # a million exported trials are ~150 MB
MAX_ROWS = 2_000_000  # each row is held as a trial until the one bulk write
FIELD_LIMIT = 131_072  # the csv module's default field limit, applied to JSON values too
# The free-text columns, which export may break over lines (a CSV quoted value): what the
# store holds there is read back as it was written, line breaks included (an operator name
# recorded before names were checked at entry, say). A break in any other column is an
# unterminated quote.
MULTILINE = frozenset({"notes", "invalid_reason", "operator", "binding", "artifact", "station"})
MAX_SHOWN = 20
SHAPE_KEYS = (
    "task",
    "condition",
    "level",
    "policy",
    "status",
    "success",
    "score",
    "stages",
    "tags",
    "notes",
    "operator",
    "station",
    "binding",
    "artifact",
    "invalid_reason",
    *METRIC_COLUMNS,
)
"""The columns a trial's shape (`store.writes.imported.TrialShape`) is made of; the others
(initial, code, times) vary from trial to trial. The execution metrics go into the outcome's
`extra` (a trial with metrics, like one with an artifact, is a shape of its own)."""
_NEWLINE = re.compile(r"\r\n|\r|\n")
_ROW_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


class ImportErrors(UserError):
    """Every bad row, each as FILE:LINE: message."""

    def __init__(self, lines: list[str], more: int = 0):
        more += max(0, len(lines) - MAX_SHOWN)
        shown = lines[:MAX_SHOWN] + ([f"... and {more} more"] if more else [])
        super().__init__("\n".join(shown) + "\nnothing was imported")
        self.lines = lines


class RowError(ValueError):
    """One row is wrong; reading goes on so that every bad row is reported."""


def _fatal(path: Path, line: int, message: str) -> ImportErrors:
    return ImportErrors([f"{path}:{line}: {message}"])


def read_text(path: Path) -> str:
    """The file as text: a regular file, at most MAX_BYTES, strict UTF-8 (a BOM is allowed)."""
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise UserError("not a regular file", location=str(path))
        if st.st_size > MAX_BYTES:
            raise UserError(
                f"larger than {MAX_BYTES >> 20} MiB; split it into several imports",
                location=str(path),
            )
        with open(path, "rb") as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise UserError(f"cannot read: {exc.strerror or exc}", location=str(path)) from None
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise _fatal(path, 1, "UTF-16 text; save the file as UTF-8")
    nul = data.find(b"\x00")
    if nul >= 0:
        raise _fatal(
            path,
            data.count(b"\n", 0, nul) + 1,
            "a NUL byte: binary data or UTF-16/32 text, not a UTF-8 CSV or JSONL file",
        )
    bom = 3 if data.startswith(b"\xef\xbb\xbf") else 0
    try:
        return data[bom:].decode("utf-8")
    except UnicodeDecodeError as exc:
        at = exc.start + bom
        column = at - data.rfind(b"\n", 0, at)
        raise _fatal(
            path,
            data.count(b"\n", 0, at) + 1,
            f"not UTF-8 (byte 0x{data[at]:02x} at column {column}); save the file as "
            "UTF-8 (a spreadsheet's 'CSV UTF-8' format)",
        ) from None


class Source:
    """A decoded import file and, once `records()` has been consumed, what was in it: the
    counts let the success message show the rows read against the lines of the file."""

    def __init__(self, path: Path, text: str | None = None):
        """`text`: the file's text as an earlier Source read it (a second reading)."""
        self.path = path
        suffix = path.suffix.lower()
        if suffix not in (".csv", ".jsonl", ".ndjson"):
            raise UserError("import reads .csv or .jsonl files", location=str(path))
        self.kind = "csv" if suffix == ".csv" else "jsonl"
        self.text = read_text(path) if text is None else text
        self.lines = _line_breaks(self.text) + (
            0 if not self.text or self.text[-1] in "\r\n" else 1
        )
        self.rows = 0
        self.header = 0
        self.blank = 0
        self.breaks = 0  # line breaks inside quoted CSV values

    def records(self) -> Iterator[tuple[int, dict[str, Any] | RowError]]:
        """(line number, row or the reason it is bad) for every non-blank row."""
        return self._csv() if self.kind == "csv" else self._jsonl()

    def summary(self) -> str:
        parts = [f"{self.header} header"] if self.header else []
        if self.breaks:
            parts.append(f"{self.breaks} line breaks inside quoted values")
        if self.blank:
            parts.append(f"{self.blank} blank")
        detail = f" ({', '.join(parts)})" if parts else ""
        return f"{self.rows} rows read from {self.lines} lines{detail}"

    def _count(self, line: int) -> None:
        self.rows += 1
        if self.rows > MAX_ROWS:
            raise _fatal(
                self.path, line, f"more than {MAX_ROWS:,} rows; split the file into several imports"
            )

    def _csv(self) -> Iterator[tuple[int, dict[str, Any] | RowError]]:
        reader = csv.reader(io.StringIO(self.text, newline=""), strict=True)
        names: list[str] | None = None
        start = 1
        while True:
            try:
                fields = next(reader)
            except StopIteration:
                return
            except csv.Error as exc:
                raise _fatal(
                    self.path, start, _csv_problem(str(exc), reader.line_num - start)
                ) from None
            end, line, start = reader.line_num, start, reader.line_num + 1
            if not "".join(fields).strip():
                self.blank += end - line + 1
                continue
            if end != line:
                self._check_breaks(fields, names, line, end)
            if names is None:
                names = self.check_header(fields, line)
                continue
            self._count(line)
            yield line, _csv_row(names, fields)

    def check_header(self, fields: list[str], line: int) -> list[str]:
        """The column names, stripped; a repeated or unknown one is fatal (ImportErrors)."""
        self.header = 1
        names = [v.strip() for v in fields]
        seen: set[str] = set()
        for name in names:
            if name and name in seen:
                raise _fatal(self.path, line, f"column {name[:40]!r} appears twice in the header")
            seen.add(name)
        unknown = [n for n in names if n and n not in COLUMNS and n not in METRIC_COLUMNS]
        if unknown:
            raise _fatal(
                self.path,
                line,
                f"unknown column {unknown[0][:40]!r} (columns: {', '.join(COLUMNS)})",
            )
        return names

    def _check_breaks(
        self, fields: list[str], names: list[str] | None, line: int, end: int
    ) -> None:
        """A record over several lines is legitimate only as a quoted note; anywhere else
        it is an unterminated quote that swallowed the rows after it."""
        if end == line:
            return
        for i, value in enumerate(fields):
            breaks = len(_NEWLINE.findall(value))
            if not breaks:
                continue
            name = names[i] if names is not None and i < len(names) else None
            swallowed = next(
                (
                    no
                    for no, text in enumerate(_NEWLINE.split(value)[1:], line + 1)
                    if _looks_like_row(text, names)
                ),
                None,
            )
            if name not in MULTILINE or swallowed is not None:
                why = (
                    f"line {swallowed}, inside the quoted {name}, is a row of its own"
                    if swallowed is not None and name in MULTILINE
                    else f"the quoted value runs on to line {end}"
                )
                raise _fatal(self.path, line, f"unterminated quote starting here ({why})")
            self.breaks += breaks

    def _jsonl(self) -> Iterator[tuple[int, dict[str, Any] | RowError]]:
        for no, text in enumerate(self.text.split("\n"), start=1):
            if not text.strip():
                self.blank += no <= self.lines  # not the empty text after a final newline
                continue
            self._count(no)
            try:
                yield no, _json_row(text)
            except RowError as exc:
                yield no, exc


def _line_breaks(text: str) -> int:
    """How many line breaks (CRLF, CR or LF, as _NEWLINE counts them) `text` holds, in C."""
    return text.count("\n") + text.count("\r") - text.count("\r\n")


def _looks_like_row(text: str, names: list[str] | None) -> bool:
    """A line inside a quoted note that has the header's width and an id-like task and
    policy is a row the quote swallowed, not prose (which has spaces after its commas)."""
    if names is None or "task" not in names or "policy" not in names:
        return False
    fields = next(csv.reader([text]), [])
    return len(fields) == len(names) and all(
        _ROW_ID.fullmatch(fields[names.index(key)]) for key in ("task", "policy")
    )


def _csv_problem(message: str, spanned: int) -> str:
    """The csv module's complaint as the user's mistake; `spanned` > 0 when the record ran
    past the line it started on, which is what an unterminated quote does."""
    if "end of data" in message:
        return "unterminated quote starting here (the quoted value runs to the end of the file)"
    if "field limit" in message:
        why = " (an unterminated quote starting here?)" if spanned else ""
        return f"a value longer than {FIELD_LIMIT} characters{why}"
    if "expected after" in message:
        if spanned:
            return (
                f"unterminated quote starting here (a quote {spanned} lines below closes "
                "it and is followed by more text)"
            )
        return 'a quoted value is followed by more text (write "" for a quote inside quotes)'
    return f"not a valid CSV row: {message}"


def _csv_row(names: list[str], fields: list[str]) -> dict[str, Any] | RowError:
    """The row as a dict; the common row (every column named, no value quoted with a
    leading ' by export, within the limit) is built without a per-value Python step."""
    if (
        len(fields) == len(names)
        and "" not in names
        and "'" not in "".join(fields)
        and (max(map(len, fields), default=0) <= FIELD_LIMIT)
    ):
        return dict(zip(names, fields))
    if len(fields) != len(names):
        few = "few" if len(fields) < len(names) else "many"
        return RowError(
            f"too {few} values: {len(fields)} where the header has {len(names)} columns"
        )
    row: dict[str, Any] = {}
    for name, value in zip(names, fields):
        if len(value) > FIELD_LIMIT:
            return RowError(
                f"the {name or 'unnamed'} value is longer than {FIELD_LIMIT} characters"
            )
        if name:
            row[name] = csv_uncell(value)
        elif value.strip():
            return RowError(f"a value ({value[:20]!r}) in a column with no header")
    return row


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """json.loads keeps the last of two equal keys; a row that says `success` twice is
    ambiguous, as a duplicated CSV header is."""
    row = dict(pairs)
    if len(row) != len(pairs):
        seen: set[str] = set()
        # set.add gives None, so the `or` marks each key seen in the same pass
        twice = next(k for k, _ in pairs if k in seen or seen.add(k))  # type: ignore[func-returns-value]
        raise RowError(f"key {twice[:40]!r} appears twice")
    return row


def _no_constant(name: str) -> Any:
    raise RowError(f"{name} is not a value import accepts")


def _json_row(text: str) -> dict[str, Any]:
    try:
        row = json.loads(text, parse_constant=_no_constant, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise RowError(f"not JSON: {exc.msg} (column {exc.colno})") from None
    except RecursionError:
        raise RowError("not a trial: JSON nested too deeply") from None
    except ValueError as exc:  # int() past sys.get_int_max_str_digits()
        if isinstance(exc, RowError):
            raise
        raise RowError("a number with too many digits") from None
    if not isinstance(row, dict):
        raise RowError("each line must be a JSON object")
    for key, value in row.items():
        _check_json_value(key, value)
    return row


_SCALAR = (str, int, float, bool, type(None))


def _check_json_value(key: str, value: Any) -> None:
    """Only the shapes export writes: scalars, a list of tags, stages as {name: bool} or a
    list; so nothing nested reaches validation and no value passes the CSV field limit."""
    if key not in COLUMNS and key not in METRIC_COLUMNS:  # metrics: into the outcome's extra
        raise RowError(f"unknown column {key[:40]!r} (columns: {', '.join(COLUMNS)})")
    if isinstance(value, str) and len(value) > FIELD_LIMIT:
        raise RowError(f"the {key} value is longer than {FIELD_LIMIT} characters")
    if isinstance(value, _SCALAR):
        return
    if key == "tags" and isinstance(value, list):
        items = value
    elif key == "stages" and isinstance(value, (list, dict)):
        items = list(value.values()) if isinstance(value, dict) else value
    else:
        raise RowError(f"{key} must be text or a number, not a JSON {_json_type(value)}")
    for item in items:
        if not isinstance(item, (str, bool)) or (isinstance(item, str) and len(item) > 200):
            raise RowError(
                f"each of {key} must be short text or true/false, not a JSON {_json_type(item)}"
            )


def _json_type(value: Any) -> str:
    names: dict[type, str] = {dict: "object", list: "array", str: "string"}
    return names.get(type(value), "number")
