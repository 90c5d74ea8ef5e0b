"""The statistics package has no import cycle, no lazy module attribute hiding one, and one
`Comparison` type for binary and ring results."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np

from evo0_eval import stats
from evo0_eval.stats import common, rings_large
from evo0_eval.stats.rings import compare_rings

STATS = Path(stats.__file__).parent


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_no_module_getattr_and_common_imports_no_sibling():
    for path in STATS.glob("*.py"):
        tree = ast.parse(path.read_text())
        assert not any(
            isinstance(n, ast.FunctionDef) and n.name == "__getattr__" for n in tree.body
        ), path.name
    siblings = {
        "evo0_eval.stats",
        "evo0_eval.stats.binary",
        "evo0_eval.stats.rings",
        "evo0_eval.stats.rings_large",
    }
    assert not _imports(STATS / "common.py") & siblings
    for name in ("binary.py", "rings.py", "rings_large.py"):
        assert "evo0_eval.stats" not in _imports(STATS / name), name


def test_each_module_imports_first_in_a_fresh_interpreter():
    for mod in ("rings", "rings_large", "binary", "common"):
        code = f"import evo0_eval.stats.{mod}"
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert res.returncode == 0, res.stderr


def test_one_comparison_type():
    rng = np.random.default_rng(0)
    binary = stats.compare_binary(8, 10, 3, 10)
    ring = compare_rings([5, 4, 3, 5, 4], [1, 2, 0, 1, 2], rng=rng)
    large = rings_large.compare({5: 3, 4: 2}, {1: 3, 0: 2})
    assert type(binary) is type(ring) is type(large) is common.Comparison
    assert not hasattr(stats, "RingComparison") and not hasattr(stats, "BinaryComparison")
