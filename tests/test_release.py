"""Release hygiene: one version source, an SPDX licence with its text shipped, typed package."""

import importlib.metadata
import tomllib
from pathlib import Path

import evo0_eval

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_version_has_one_source():
    project = PYPROJECT["project"]
    assert "version" not in project, "the version is written in pyproject.toml as well"
    assert "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "evo0_eval.__version__"
    }
    assert importlib.metadata.version("evo0-eval") == evo0_eval.__version__


def test_licence_is_an_spdx_string_with_its_text():
    assert PYPROJECT["project"]["license"] == "Apache-2.0"
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text
    assert "LICENSE" in PYPROJECT["project"]["license-files"]
    # PEP 639 licence strings need setuptools >= 77 at build time.
    assert any(
        r.replace(" ", "").startswith("setuptools>=") and int(r.split(">=")[1].split(".")[0]) >= 77
        for r in PYPROJECT["build-system"]["requires"]
    )


def test_package_ships_py_typed():
    assert (ROOT / "evo0_eval" / "py.typed").is_file()
    assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"]["evo0_eval"]


def test_changelog_and_contributing_exist():
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert "## [Unreleased]" in changelog
    assert f"## [{evo0_eval.__version__}]" in changelog
    assert (ROOT / "CONTRIBUTING.md").is_file()
