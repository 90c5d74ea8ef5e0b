"""Renderers: golden Markdown and LaTeX for a fixed campaign, LaTeX compiles, best values
bold, counts visible, hostile text escaped in every format, plots written as PNG and SVG."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from evo0_eval.protocol.schema import Protocol
from evo0_eval.report.render.data import render_json, write_csv
from evo0_eval.report.render.escape import csv_cell, csv_uncell, latex, md
from evo0_eval.report.render.html import render_html, safe_href
from evo0_eval.report.render.latex import render_latex
from evo0_eval.report.render.markdown import render_markdown
from evo0_eval.report.tables.build import Part, build_report
from evo0_eval.report.tables.spec import table_info
from evo0_eval.store.reads.counts import Artifact, CellCounts
from tests.conftest import requires

GOLDEN = Path(__file__).with_name("golden")
TASKS = Protocol.model_validate(
    {
        "name": "golden-tasks",
        "version": "1",
        "policies": {"baseline": "pi0", "compare": ["evo0"]},
        "tasks": [
            {
                "id": "ring",
                "title": "Ring",
                "instruction": "centre",
                "trials": 10,
                "score": {"kind": "rings", "max": 5},
            },
            {"id": "pick", "title": "Pick", "instruction": "pick", "trials": 10},
            {"id": "place", "title": "Place", "instruction": "place", "trials": 8},
        ],
    }
)
CONDS = Protocol.model_validate(
    {
        "name": "golden-conditions",
        "version": "1",
        "policies": {"baseline": "pi0", "compare": ["evo0"]},
        "tasks": [{"id": "can", "title": "Can", "instruction": "shelve it", "trials": 10}],
        "conditions": [
            {
                "id": "shift",
                "title": "Target shift",
                "levels": [
                    {"id": "s10", "title": "10 mm back", "magnitude": 10, "unit": "mm"},
                    {"id": "s20", "title": "20 mm back", "magnitude": 20, "unit": "mm"},
                ],
            },
            {"id": "base", "title": "Base"},
            {
                "id": "distractor",
                "title": "Distractor",
                "score": {"kind": "stages", "stages": ["picked", "placed"]},
            },
        ],
    }
)
PROVENANCE = {
    "app_version": "test",
    "campaign_ids": [1, 2],
    "time_span": {"start": None, "end": None},
    "operators": ["alice"],
    "protocols": [
        {
            "campaign_id": i,
            "name": p.name,
            "version": "1",
            "sha256": "ab" * 32,
            "app_version": "test",
            "backend": "operator",
            "seed": 0,
            "first_trial_at": f"2025-01-0{i}T10:00:00",
            "last_trial_at": f"2025-01-0{i}T12:00:00",
            "operators": ["alice"],
            "bindings": {},
            "trials": {"done": 20, "invalid": 1, "pending": 0},
        }
        for i, p in ((1, TASKS), (2, CONDS))
    ],
}


def _cc(key, policy, n, k=0, invalid=0, hist=None, stages=None):
    return CellCounts(
        1,
        *key,
        policy,
        n=n,
        successes=k,
        invalid=invalid,
        ring_hist=dict(hist or {}),
        stage_passes=dict(stages or {}),
    )


def fixed_report(bindings: dict[str, str] | None = None):
    a = {
        ("ring", None, None, "pi0"): _cc(("ring", None, None), "pi0", 10, hist={5: 2, 3: 4, 0: 4}),
        ("ring", None, None, "evo0"): _cc(
            ("ring", None, None), "evo0", 10, hist={5: 5, 4: 3, 1: 2}
        ),
        ("pick", None, None, "pi0"): _cc(("pick", None, None), "pi0", 10, 3, invalid=1),
        ("pick", None, None, "evo0"): _cc(("pick", None, None), "evo0", 10, 9),
        ("place", None, None, "pi0"): _cc(("place", None, None), "pi0", 8, 4),
        ("place", None, None, "evo0"): _cc(("place", None, None), "evo0", 8, 4),
    }
    b = {}
    for (cond, level), (k0, k1) in {
        ("base", "base"): (7, 7),
        ("shift", "s10"): (5, 6),
        ("shift", "s20"): (2, 4),
    }.items():
        b[("can", cond, level, "pi0")] = _cc(("can", cond, level), "pi0", 10, k0)
        b[("can", cond, level, "evo0")] = _cc(("can", cond, level), "evo0", 10, k1)
    for policy, (pk, pl) in (("pi0", (6, 2)), ("evo0", (10, 7))):
        b[("can", "distractor", "distractor", policy)] = _cc(
            ("can", "distractor", "distractor"),
            policy,
            10,
            pl,
            stages={0: ("picked", pk), 1: ("placed", pl)},
        )
    for policy, uri in (bindings or {}).items():
        for counts in (a, b):
            for key, c in counts.items():
                if key[-1] == policy:
                    counts[key] = dataclasses.replace(c, bindings=c.bindings | {uri})
    parts = [Part(table_info(TASKS, TASKS.name, 1), a), Part(table_info(CONDS, CONDS.name, 2), b)]
    report = build_report(parts, rng=np.random.default_rng(0))
    report.provenance = PROVENANCE
    return report


UPDATE_GOLDEN = "EVO0_UPDATE_GOLDEN"


def golden_update_requested(env: dict[str, str]) -> bool:
    """Rewrite the golden files only when a person asks (EVO0_UPDATE_GOLDEN=1), never in CI:
    a CI run that rewrote them would pass whatever the renderers now print."""
    if env.get(UPDATE_GOLDEN) != "1":
        return False
    if env.get("CI", "").lower() in ("true", "1"):
        raise RuntimeError(f"{UPDATE_GOLDEN}=1 is refused in CI (CI={env['CI']})")
    return True


def _golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if golden_update_requested(dict(os.environ)):
        path.parent.mkdir(exist_ok=True)
        path.write_text(text)
    assert text == path.read_text(), f"{name} changed; rerun with {UPDATE_GOLDEN}=1 if intended"


def test_golden_update_needs_the_flag_and_is_refused_in_ci():
    assert not golden_update_requested({})
    assert not golden_update_requested({"UPDATE_GOLDEN": "1"})  # the old name no longer writes
    assert golden_update_requested({UPDATE_GOLDEN: "1"})
    with pytest.raises(RuntimeError, match="refused in CI"):
        golden_update_requested({UPDATE_GOLDEN: "1", "CI": "true"})


def test_golden_markdown():
    _golden("report.md", render_markdown(fixed_report()))


def test_golden_latex():
    _golden("report.tex", render_latex(fixed_report()))


def test_layouts_bold_best_and_show_counts():
    text = render_markdown(fixed_report())
    assert "**90.0%** (9/10)" in text and "30.0% (3/10; 1 invalid)" in text
    assert "**50.0%**" not in text  # place: 4/8 vs 4/8 is a tie: nothing bold
    assert "| Policy | ring (10) | pick (10) | place (8) | Average (28)\\* |" in text
    rows = [r for r in text.splitlines() if r.startswith("| ") and "golden" not in r]
    base = next(r for r in rows if r.startswith("| Base |"))
    assert base.index("Base") < text.index("Target shift")  # base first
    assert "picked" in text and "placed (overall)" in text
    # staged pick row: 10/10 vs 6/10 does not survive Holm over the table's 5 comparisons
    # (every stage is tested now), so it is not bold: bold only where the comparison resolved
    assert "100.0% (10/10)" in text and "**100.0%** (10/10)" not in text
    assert "**72.7%" not in text  # the Average is descriptive, never tested: never bold


def _pdflatex(tex: str, tmp_path: Path) -> subprocess.CompletedProcess:
    (tmp_path / "r.tex").write_text(tex)
    return subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "r.tex"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )


def _have_latex() -> bool:
    if shutil.which("pdflatex") is None or shutil.which("kpsewhich") is None:
        return False
    found = subprocess.run(["kpsewhich", "booktabs.sty"], capture_output=True, text=True)
    return bool(found.stdout.strip())


@requires(
    _have_latex(),
    "pdflatex with booktabs",
    "apt-get install texlive-latex-base texlive-latex-recommended",
)
def test_latex_compiles_with_hostile_text(tmp_path):
    report = fixed_report({"evo0": "scripted:noisy?x=<b>&$#_%{}~^\\|", "pi0": "scripted:π0 ← ü"})
    res = _pdflatex(render_latex(report), tmp_path)
    assert res.returncode == 0, res.stdout[-2000:]
    assert (tmp_path / "r.pdf").stat().st_size > 1000


HOSTILE = "<script>alert(1)</script> & $x$ 50% #1 _u_ {b} ~ ^ \\ | *s* [l](http://e.x) =cmd"


def test_escapes():
    assert "<script>" not in md(HOSTILE) and "&lt;script&gt;" in md(HOSTILE)
    assert "\\|" in md(HOSTILE) and "\\[l\\]" in md(HOSTILE) and "\n" not in md("a\nb")
    tex = latex(HOSTILE)
    assert not re.search(
        r"(?<!\\)[#$%_{}&]",
        tex.replace(r"\textbackslash{}", "")
        .replace(r"\textless{}", "")
        .replace(r"\textgreater{}", "")
        .replace(r"\textasciitilde{}", "")
        .replace(r"\textasciicircum{}", "")
        .replace(r"\textbar{}", ""),
    )
    assert r"\textbackslash{}" in tex and r"\textless{}script\textgreater{}" in tex
    for formula in ("=cmd", "+1+1", "-2+3", "@SUM(A1)", "\tx", "\rx"):
        assert csv_cell(formula) == "'" + formula and csv_uncell(csv_cell(formula)) == formula
    assert csv_cell(-0.25) == -0.25 and csv_cell("ok") == "ok"
    assert safe_href("javascript:alert(1)") is None and safe_href("data:text/html,x") is None
    assert safe_href("videos/t 1.mp4") == "videos/t%201.mp4"


def test_hostile_text_in_every_format(tmp_path):
    report = fixed_report({"evo0": "scripted:" + HOSTILE})
    report.notes.append(HOSTILE)
    report.protocols = [
        {
            "name": "p",
            "version": "1",
            "sha256": "x",
            "description": HOSTILE,
            "policies": {"baseline": "pi0", "compare": ["evo0"]},
            "blinding": True,
            "tasks": [
                {
                    "id": "t",
                    "title": HOSTILE,
                    "instruction": HOSTILE,
                    "trials": 1,
                    "score": "binary",
                }
            ],
            "conditions": [],
        }
    ]
    report.artifacts = [
        Artifact(1, 2, "t", None, None, "evo0", "done", "javascript:alert(1)"),
        Artifact(1, 3, "t", None, None, "evo0", "done", "videos/<x>.mp4"),
    ]
    html = render_html(report)
    assert "<script" not in html.lower() and 'href="javascript' not in html
    assert "&lt;script&gt;" in html and 'href="videos/%3Cx%3E.mp4"' in html
    assert not re.search(r"""(src|href)=["']?https?:""", html) and "url(" not in html
    markdown = render_markdown(report)
    assert "<script>" not in markdown and "&lt;script&gt;" in markdown
    tables = [ln for ln in markdown.splitlines() if ln.startswith("| Policy")]
    widths = {
        len(re.findall(r"(?<!\\)\|", ln)) for ln in markdown.splitlines() if ln.startswith("| evo0")
    }
    assert tables and widths == {len(re.findall(r"(?<!\\)\|", tables[0]))}
    data = json.loads(render_json(report))
    assert data["notes"][-1] == HOSTILE
    for path in write_csv(report, tmp_path):
        for row in csv.reader(path.open()):
            assert not any(cell.startswith(("=", "+", "@")) for cell in row), row


def test_terminal_shows_markup_literally():
    from rich.console import Console

    from evo0_eval.report.render.terminal import render_terminal

    report = fixed_report({"evo0": "scripted:[bold red]x[/]"})
    console = Console(file=io.StringIO(), width=200, record=True)
    render_terminal(report, console)
    assert "evo0 ← scripted:[bold red]x[/]" in console.export_text()


def test_plots_png_and_svg(tmp_path):
    from evo0_eval.report.render.plots import figures, save_figures

    figs = figures(fixed_report())
    names = {(t, n) for t, n, _ in figs}
    assert names == {
        ("golden-tasks", "success"),
        ("golden-tasks", "rings"),
        ("golden-tasks", "posterior"),
        ("golden-conditions", "success"),
        ("golden-conditions", "degradation-shift"),
        ("golden-conditions", "drop"),
        ("golden-conditions", "posterior"),
    }
    paths = save_figures(figs, tmp_path)
    files = [p for ps in paths.values() for p in ps]
    assert len(files) == 14
    for p in files:
        head = p.read_bytes()[:8]
        assert head.startswith(b"\x89PNG") if p.suffix == ".png" else b"<?xml" in head
    svg = (tmp_path / "golden-conditions-degradation-shift.svg").read_text()
    assert "<script" not in svg and not re.search(r"""href=["']https?:""", svg)


def test_plots_survive_all_or_nothing_cells(tmp_path, db_url):
    """k = 0 and k = n cells: Wilson bounds can cross the rate by 1e-17; bars must still draw."""
    from evo0_eval.scoring import Outcome
    from tests.conftest import PROTOCOLS
    from tests.report.conftest import invoke, record_all

    db = db_url
    record_all(
        db,
        PROTOCOLS / "realworld.yaml",  # 20/20 gives a Wilson upper bound 1 - 1e-16
        lambda t: (
            Outcome(score=5) if t.task == "centering" else Outcome(success=t.policy == "evo0")
        ),
    )
    r = invoke("report", "--db", db, "--format", "html", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert list(tmp_path.glob("*.html"))


def test_artifact_links_are_computed_without_changing_the_report(tmp_path):
    """Links relative to the output folder are made while rendering; the report's artifact
    rows stay as stored (a second render to another folder gets its own links)."""
    report = fixed_report()
    report.artifacts = [Artifact(1, 2, "t", None, None, "evo0", "done", "videos/a.mp4")]
    before = list(report.artifacts)
    out = tmp_path / "reports" / "html"
    out.mkdir(parents=True)
    html = render_html(report, out_dir=out)
    rel = os.path.relpath(Path("videos/a.mp4").resolve(), out.resolve())
    assert f'href="{rel}"' in html and report.artifacts == before
    assert 'href="videos/a.mp4"' in render_html(report)  # no folder: the stored path
