"""Escaping for every output format. Notes, tags, names and bindings are user text: they
must show literally, never run as markup, LaTeX, a spreadsheet formula or a terminal control
sequence. Every format first makes control characters visible (`controls`): a raw ESC would
let an OSC/CSI sequence retitle, hide or rewrite a terminal, and U+001B stops pdflatex."""

from __future__ import annotations

import html
import re
import unicodedata

_MD_SPECIAL = re.compile(r"([\\`*_\[\]|~])")

_LATEX = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<": r"\textless{}",
    ">": r"\textgreater{}",
    "|": r"\textbar{}",
    '"': r"\textquotedbl{}",
    "←": r"$\leftarrow$",
    "→": r"$\rightarrow$",
    "–": "--",
    "—": "---",
    "†": r"\dag{}",
    "·": r"\textperiodcentered{}",
    "π": r"$\pi$",
    "×": r"$\times$",
    "±": r"$\pm$",
    "≤": r"$\leq$",
    "≥": r"$\geq$",
    "…": r"\ldots{}",
    "°": r"\textdegree{}",
}

CSV_TRIGGERS = ("=", "+", "-", "@", "\t", "\r")

_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f]")
"""C0 controls except tab and newline, DEL and the C1 controls (U+0080-U+009F, which some
terminals read as CSI/OSC introducers like ESC [ and ESC ])."""


_JSON_RAW = re.compile("[\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def json_text(dumped: str) -> str:
    """A `json.dumps(..., ensure_ascii=False)` document with DEL, the C1 controls and the
    line/paragraph separators written as `\\u00NN` escapes: the parsed data is unchanged
    (json.dumps already escapes C0), but `cat report.json` cannot feed a terminal a raw
    8-bit CSI or a bidi override, and JavaScript readers of the file see no literal U+2028."""
    return _JSON_RAW.sub(lambda m: f"\\u{ord(m.group()):04x}", dumped)


def controls(text: object) -> str:
    """`text` with each control character shown as `\\xNN` (ESC -> `\\x1b`); a CR LF pair
    or a lone CR becomes a newline, which each format then handles as its own line break."""
    s = str(text).replace("\r\n", "\n").replace("\r", "\n")
    return _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}", s)


def md(text: object) -> str:
    """Literal text inside a Markdown table cell: HTML entities, the inline-markup characters
    escaped (with `[` escaped no link can form), no line breaks (a newline ends the row)."""
    s = html.escape(controls(text), quote=False)
    s = _MD_SPECIAL.sub(r"\\\1", s)
    return s.replace("\r", " ").replace("\n", " ")


def latex(text: object) -> str:
    """Literal text for pdflatex: specials escaped, a few symbols mapped, accents stripped
    and any other non-ASCII character shown as '?' (pdflatex cannot typeset it reliably)."""
    out = []
    for ch in controls(text).replace("\n", " "):
        if ch in _LATEX:
            out.append(_LATEX[ch])
        elif ord(ch) < 128:
            out.append(ch)
        else:
            base = "".join(c for c in unicodedata.normalize("NFKD", ch) if ord(c) < 128)
            out.append(latex(base) if base else "?")
    return "".join(out)


def html_text(text: object) -> str:
    return html.escape(controls(text), quote=True)


def csv_text(value: object) -> object:
    """A report CSV cell: control characters visible, then formula-neutralised. (The trial
    export keeps text as stored and uses `csv_cell` alone, so `import` reads it back.)"""
    return csv_cell(controls(value)) if isinstance(value, str) else value


def csv_cell(value: object) -> object:
    """Neutralise spreadsheet formulas: text starting with = + - @ (or a tab/CR) gets a
    leading apostrophe, which spreadsheets show as text. Numbers pass through."""
    if isinstance(value, str) and value.startswith(CSV_TRIGGERS):
        return "'" + value
    return value


def csv_uncell(value: str) -> str:
    """Undo `csv_cell` when reading back an exported file."""
    if value.startswith("'") and value[1:].startswith(CSV_TRIGGERS):
        return value[1:]
    return value
