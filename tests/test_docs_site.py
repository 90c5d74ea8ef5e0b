"""The docs site (issue 25): the generated reference pages are current (scripts/gen_cli_docs.py
--check, which CI's scripts/docs.sh also runs), a stale one is named and fails, and the site's
nav names every page that exists and no page that does not (mkdocs --strict refuses both)."""

from __future__ import annotations

import importlib.util
import sys

import pytest
import yaml

from tests.conftest import REPO


def _generator():
    spec = importlib.util.spec_from_file_location(
        "gen_cli_docs", REPO / "scripts" / "gen_cli_docs.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("gen_cli_docs", module)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def gen():
    return _generator()


def test_the_generated_pages_are_current(gen, capsys):
    assert gen.main(["--check"]) == 0, capsys.readouterr().err


def test_a_stale_page_is_named_and_fails_the_check_until_regenerated(
    gen, tmp_path, monkeypatch, capsys
):
    cli_page, schema_page = tmp_path / "cli.md", tmp_path / "protocol-schema.md"
    cli_page.write_text(gen.cli_page().replace("--reason", "--why"), encoding="utf-8")
    schema_page.write_text(gen.schema_page(), encoding="utf-8")
    monkeypatch.setattr(gen, "CLI_PAGE", cli_page)
    monkeypatch.setattr(gen, "SCHEMA_PAGE", schema_page)
    monkeypatch.setattr(gen, "ROOT", tmp_path)
    assert gen.main(["--check"]) == 1
    err = capsys.readouterr().err
    assert "stale: cli.md" in err and "protocol-schema.md" not in err
    assert "--why" in cli_page.read_text(encoding="utf-8")  # --check writes nothing
    assert gen.main([]) == 0 and gen.main(["--check"]) == 0


def test_the_cli_page_has_every_command_and_the_schema_page_every_key(gen):
    cli = gen.cli_page()
    for path in gen.commands():
        assert f"## `{' '.join(('evo0-eval', *path))}`" in cli
    assert "## `evo0-eval stats stopping`" in cli and "--n-max" in cli
    schema = gen.schema_page()
    for key in ("`include`", "`analysis`", "`stopping`", "`sweeps`", "`sim`", "## Stopping"):
        assert key in schema


def _nav_pages(nav) -> list[str]:
    out = []
    for item in nav:
        value = next(iter(item.values())) if isinstance(item, dict) else item
        out += _nav_pages(value) if isinstance(value, list) else [value]
    return out


def test_the_nav_names_every_page_and_only_pages_that_exist():
    config = yaml.safe_load((REPO / "mkdocs.yml").read_text(encoding="utf-8"))
    nav = _nav_pages(config["nav"])
    pages = sorted(p.name for p in (REPO / "docs").glob("*.md"))
    assert not set(nav) - set(pages), "mkdocs.yml's nav names pages docs/ lacks"
    assert not set(pages) - set(nav), "a page of docs/ missing from mkdocs.yml's nav"
    assert config["theme"]["font"] is False  # offline: no web fonts
    assert [p for p in config.get("plugins", []) if p not in ("search",)] == []


def test_every_relative_link_of_a_page_stays_inside_the_site():
    """A link from a page to a file outside docs/ (`../examples/x.yaml`) is a 404 on the built
    site, and mkdocs --strict fails on it; this says which page and link, in the fast lane."""
    import re

    docs = REPO / "docs"
    bad = []
    for page in sorted(docs.glob("*.md")):
        text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.DOTALL)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            path = target.split("#", 1)[0]
            if "://" in target or target.startswith(("#", "mailto:")) or not path:
                continue
            resolved = (docs / path).resolve()
            if docs.resolve() not in resolved.parents or not resolved.is_file():
                bad.append(f"{page.name}: {target}")
    assert not bad, bad
