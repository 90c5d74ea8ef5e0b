"""The type-check contract (issue 20, item 3): `mypy` (no arguments: `[tool.mypy]` in
pyproject.toml) covers the whole package with no module skipped, the pure packages under the
strict flags, and every per-line `# type: ignore` names its error code and says why, on its
line or in the comment just above it. mypy itself runs in CI (it takes minutes, not a test's
seconds); these checks keep its configuration from quietly loosening."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PURE = (
    "evo0_eval.protocol.*",
    "evo0_eval.scores.*",
    "evo0_eval.schedule.*",
    "evo0_eval.stats.*",
)
# What --strict turns on that can be set per module (`strict` itself is global only).
STRICT_FLAGS = (
    "disallow_any_generics",
    "disallow_subclassing_any",
    "disallow_untyped_calls",
    "disallow_untyped_defs",
    "disallow_incomplete_defs",
    "check_untyped_defs",
    "disallow_untyped_decorators",
    "warn_return_any",
    "no_implicit_reexport",
    "strict_equality",
    "extra_checks",
)
IGNORE = re.compile(r"#\s*type:\s*ignore(?P<codes>\[[a-z0-9, -]+\])?(?P<rest>.*)$")


def _mypy() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]


def _modules(override: dict) -> list[str]:
    mods = override["module"]
    return [mods] if isinstance(mods, str) else list(mods)


def test_mypy_checks_the_whole_package_and_skips_no_module():
    cfg = _mypy()
    assert cfg["files"] == ["evo0_eval"]
    assert cfg.get("warn_unused_ignores") is True
    assert "ignore-without-code" in cfg.get("enable_error_code", [])
    overrides = cfg.get("overrides", [])
    skipped = [m for o in overrides if o.get("ignore_errors") for m in _modules(o)]
    assert skipped == [], f"modules mypy does not check: {skipped}"
    untyped = [
        m
        for o in overrides
        if o.get("ignore_missing_imports")
        for m in _modules(o)
        if m.split(".")[0] == "evo0_eval"
    ]
    assert untyped == [], "ignore_missing_imports is for third-party packages only"


def test_the_pure_packages_are_checked_with_the_strict_flags():
    strict = [o for o in _mypy().get("overrides", []) if set(PURE) <= set(_modules(o))]
    assert strict, f"no override names all of {PURE}"
    missing = [f for f in STRICT_FLAGS if not any(o.get(f) is True for o in strict)]
    assert missing == [], f"strict flags not set on the pure packages: {missing}"


def _justified(lines: list[str], i: int, rest: str) -> bool:
    """A comment after the ignore, or a comment line above it (above the lines of the same
    statement that carry ignores of their own)."""
    if "#" in rest and rest.split("#", 1)[1].strip():
        return True
    j = i - 1
    while j >= 0 and IGNORE.search(lines[j]) and not lines[j].lstrip().startswith("#"):
        j -= 1
    return j >= 0 and lines[j].lstrip().startswith("#")


def test_every_type_ignore_names_its_code_and_says_why():
    bad = []
    for path in sorted((ROOT / "evo0_eval").rglob("*.py")):
        lines = path.read_text(encoding="utf-8").splitlines()
        for i, line in enumerate(lines):
            m = IGNORE.search(line)
            if m is None:
                continue
            if not m["codes"] or not _justified(lines, i, m["rest"]):
                bad.append(f"{path.relative_to(ROOT)}:{i + 1}: {line.strip()}")
    assert bad == [], "type: ignore without a code or a reason:\n" + "\n".join(bad)
