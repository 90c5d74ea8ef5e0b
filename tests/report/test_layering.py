"""report/ (and regress/) hold no SQL and no hidden concurrency: no module imports
SQLAlchemy, the ORM models or a Session, none starts threads, and importing all of them leaves
SQLAlchemy unloaded (the counts they read come from `store.reads.queries` as plain frozen data)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import evo0_eval

PKG = Path(evo0_eval.__file__).parent
FORBIDDEN = (
    "sqlalchemy",
    "evo0_eval.store.schema.models",
    "evo0_eval.store.writes",
    "evo0_eval.store.schema.db",
    "evo0_eval.store.reads.queries",
    "evo0_eval.store.reads.report_counts",
    "evo0_eval.store.reads.unchanged",
    "threading",
    "concurrent",
)


def _modules() -> list[Path]:
    return [
        *(PKG / "report").rglob("*.py"),
        *(PKG / "regress").rglob("*.py"),
        PKG / "store" / "reads" / "counts.py",
    ]


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_no_report_module_imports_the_database_or_threads():
    assert len(_modules()) > 20
    for path in _modules():
        bad = {n for n in _imports(path) if n.startswith(FORBIDDEN)}
        assert not bad, f"{path.relative_to(PKG)} imports {sorted(bad)}"


def test_importing_every_report_module_leaves_sqlalchemy_unloaded():
    names = [".".join(p.relative_to(PKG.parent).with_suffix("").parts) for p in _modules()]
    names = [n.removesuffix(".__init__") for n in names]
    code = (
        "import importlib, sys\n"
        f"for n in {names!r}: importlib.import_module(n)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'sqlalchemy')[:3])"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]", res.stdout


def test_a_binary_json_report_leaves_statsmodels_and_pandas_unloaded(paper_db, tmp_path):
    """The real-world campaign's JSON report (binary and ring cells, a pooled CMH) needs
    scipy only: statsmodels would bring pandas, the largest import of a report's start; and
    the pinned protocol parses without the YAML loader (protocol.pinned)."""
    code = (
        "import sys\n"
        "from evo0_eval.cli.main import main\n"
        f"sys.argv = ['evo0-eval', 'report', '--db', {paper_db!r}, '--campaign', '1',"
        " '--format', 'json', '--out', '-']\n"
        "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('statsmodels', 'pandas', 'yaml')),"
        " file=sys.stderr)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert '"comparisons"' in res.stdout
    assert res.stderr.strip().splitlines()[-1] == "[]", res.stderr
