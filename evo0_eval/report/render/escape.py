"""Escaping for every output format. Notes, tags, names and bindings are user text: they
must show literally, never run as markup, LaTeX or a spreadsheet formula."""

from __future__ import annotations

import html
import re
import unicodedata

_MD_SPECIAL = re.compile(r"([\\`*_\[\]|~])")

_LATEX = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
    "<": r"\textless{}", ">": r"\textgreater{}", "|": r"\textbar{}", '"': r"\textquotedbl{}",
    "←": r"$\leftarrow$", "→": r"$\rightarrow$", "–": "--", "—": "---", "†": r"\dag{}",
    "·": r"\textperiodcentered{}", "π": r"$\pi$", "×": r"$\times$", "±": r"$\pm$",
    "≤": r"$\leq$", "≥": r"$\geq$", "…": r"\ldots{}", "°": r"\textdegree{}",
}

CSV_TRIGGERS = ("=", "+", "-", "@", "\t", "\r")


def md(text: object) -> str:
    """Literal text inside a Markdown table cell: HTML entities, the inline-markup characters
    escaped (with `[` escaped no link can form), no line breaks (a newline ends the row)."""
    s = html.escape(str(text), quote=False)
    s = _MD_SPECIAL.sub(r"\\\1", s)
    return s.replace("\r", " ").replace("\n", " ")


def latex(text: object) -> str:
    """Literal text for pdflatex: specials escaped, a few symbols mapped, accents stripped
    and any other non-ASCII character shown as '?' (pdflatex cannot typeset it reliably)."""
    out = []
    for ch in str(text).replace("\r", " ").replace("\n", " "):
        if ch in _LATEX:
            out.append(_LATEX[ch])
        elif ord(ch) < 128:
            out.append(ch)
        else:
            base = "".join(c for c in unicodedata.normalize("NFKD", ch) if ord(c) < 128)
            out.append(latex(base) if base else "?")
    return "".join(out)


def html_text(text: object) -> str:
    return html.escape(str(text), quote=True)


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
