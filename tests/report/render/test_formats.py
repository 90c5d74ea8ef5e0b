"""The report-format registry (`report.render.formats`): every registered format through the
real CLI, the one-line refusal of an unknown name, and a format added by registration alone."""

from __future__ import annotations

import dataclasses
import json

import pytest

from evo0_eval.report.render import formats
from tests.conftest import cli


def _show(*args: str):
    return cli("reference", "show", "evo0-paper", *args)


def test_an_unknown_format_is_one_line_with_a_hint_and_nothing_is_written(tmp_path):
    out = tmp_path / "rep"
    res = _show("--format", "htm", "--out", str(out))
    assert res.returncode == 1
    (line,) = res.stderr.strip().splitlines()
    assert "unknown report format 'htm' (did you mean 'html'?)" in line
    assert "--format" in line and ", ".join(formats.format_names()) in line
    assert "Traceback" not in res.stderr and not out.exists()


def test_help_lists_the_registered_formats():
    res = cli("report", "--help")
    assert res.returncode == 0
    text = " ".join(res.stdout.replace("│", " ").split())
    for name in formats.format_names():
        assert name in text


@pytest.mark.parametrize("name", ["table", "md", "latex", "html", "csv", "json"])
def test_each_format_writes_what_its_entry_says(name, tmp_path):
    fmt = formats.report_format(name)
    out = tmp_path / name
    res = _show("--format", name, "--out", str(out))
    assert res.returncode == 0, res.stderr
    names = {p.name for p in out.iterdir()}
    if fmt.suffix is not None:
        assert f"report.{fmt.suffix}" in names
    elif name == "csv":
        assert "report-cells.csv" in names
    else:
        assert names == {"report.txt"}
    printed = _show("--format", name, "--out", "-")
    if fmt.prints:
        assert printed.returncode == 0 and printed.stdout.strip(), printed.stderr
        if name == "json":
            assert "cells" in json.loads(printed.stdout)
    else:
        assert printed.returncode == 1
        assert "writes several files; give a folder" in printed.stderr


def test_a_registered_format_is_accepted_everywhere(monkeypatch, tmp_path):
    """A new format is one registration: the CLI, the folder checks and write_report use it."""
    calls = []

    def write(report, folder, out, stem, plots):
        calls.append(report)
        path = folder / f"{stem}.names"
        path.write_text("\n".join(c.task for c in report.cells))
        return [path]

    monkeypatch.setattr(formats, "_FORMATS", dict(formats._FORMATS))
    formats.register(formats.ReportFormat("names", write, suffix="names"))
    res = _show("--format", "names", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    assert len(calls) == 1 and (tmp_path / "report.names").read_text()
    with pytest.raises(ValueError, match="already registered"):
        formats.register(dataclasses.replace(formats.JSON))
