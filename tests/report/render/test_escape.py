"""Control characters in user text (ESC/OSC/CSI sequences, BEL, NUL, DEL, C1) never reach a
terminal, a Markdown viewer, pdflatex, a browser or a spreadsheet raw: every format shows them
as `\\xNN`. Rich markup in user text is shown literally in the terminal."""

from __future__ import annotations

import csv
import io
import json
import re

import pytest

from evo0_eval.report.render.data import render_json, write_csv
from evo0_eval.report.render.escape import controls, csv_text, html_text, json_text, latex, md
from evo0_eval.report.render.html import render_html
from evo0_eval.report.render.latex import render_latex
from evo0_eval.report.render.markdown import render_markdown
from tests.report.render.test_render import _have_latex, _pdflatex, fixed_report

HOSTILE = (
    "\x1b]0;pwned\x07 \x1b[2J\x1b[31mred\x1b[0m \x9b31m \x9d8;;http://e.x\x9c "
    "nul\x00 del\x7f bs\x08 cr\r [link=http://e.x]click[/link] [red on red]hid[/] [/]"
)
RAW = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def test_controls_become_visible():
    assert controls("a\x1b[31mb") == "a\\x1b[31mb"
    assert controls("\x9b\x7f\x00") == "\\x9b\\x7f\\x00"
    assert controls("tab\tnew\nline") == "tab\tnew\nline"  # tab and newline are text
    assert controls("a\r\nb\rc") == "a\nb\nc"
    assert controls("é ← π") == "é ← π"  # printable non-ASCII is untouched


@pytest.mark.parametrize("escape", [md, latex, html_text, controls])
def test_every_escape_removes_raw_controls(escape):
    out = escape(HOSTILE)
    assert not RAW.search(out.replace("\n", "").replace("\t", "")), repr(out)


def test_csv_text_shows_controls_and_neutralises_formulas():
    assert csv_text("=\x1bcmd") == "'=\\x1bcmd"
    assert csv_text("\x1b=x") == "\\x1b=x"  # not a formula once visible
    assert csv_text(3) == 3


def _hostile_report():
    report = fixed_report({"evo0": "scripted:" + HOSTILE})
    report.notes.append(HOSTILE)
    return report


def test_no_format_lets_a_control_through(tmp_path):
    report = _hostile_report()
    for text in (render_markdown(report), render_latex(report), render_html(report)):
        assert not RAW.search(text.replace("\n", "").replace("\t", "")), text[:200]
        assert "\\x1b" in text.replace("\\textbackslash{}", "\\")
    for path in write_csv(report, tmp_path):
        for row in csv.reader(path.open(encoding="utf-8")):
            for cell in row:
                assert not RAW.search(cell.replace("\n", "").replace("\t", "")), cell


def test_terminal_shows_controls_and_markup_literally():
    from rich.console import Console

    from evo0_eval.report.render.terminal import render_terminal

    out = io.StringIO()
    console = Console(file=out, width=400, force_terminal=False, color_system=None)
    render_terminal(_hostile_report(), console)  # a label "[/]" must not crash Rich
    text = out.getvalue()
    assert not RAW.search(text.replace("\n", "").replace("\t", "")), repr(text[:300])
    assert "[link=http://e.x]click[/link]" in text and "[red on red]hid[/]" in text
    assert "\\x1b]0;pwned\\x07" in text


@pytest.mark.skipif(not _have_latex(), reason="pdflatex with booktabs not installed")
def test_latex_with_escape_characters_compiles(tmp_path):
    res = _pdflatex(render_latex(_hostile_report()), tmp_path)
    assert res.returncode == 0, res.stdout[-2000:]


def test_json_escapes_c1_and_keeps_the_data():
    report = _hostile_report()
    text = render_json(report)
    assert not RAW.search(text.replace("\n", "").replace("\t", "")), text[:200]
    assert "\\u009b31m" in text
    assert HOSTILE in json.loads(text)["notes"]  # parsed back, the exact user text
    assert json_text('"\u2028é"') == '"\\u2028é"'


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:constrained_layout not applied")  # a very long label
def test_plot_text_is_plain_and_shows_controls(tmp_path):
    """A `$` in a binding would be mathtext (an odd count fails the figure at save time);
    controls show as `\\xNN` in every title, tick and legend entry."""
    from matplotlib.text import Text

    from evo0_eval.report.render.plots import figures, save_figures

    report = fixed_report({"evo0": "scripted:$x^" + HOSTILE})
    figs = figures(report)
    texts = [t.get_text() for _, _, fig in figs for t in fig.findobj(Text)]
    assert any("$x^" in t for t in texts)
    assert not any(RAW.search(t.replace("\n", "").replace("\t", "")) for t in texts)
    save_figures(figs, tmp_path, formats=("png",))
