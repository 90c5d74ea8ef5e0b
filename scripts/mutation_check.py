"""A small mutation check: does the suite notice when a module's logic changes?

For one module it makes first-order mutants from the syntax tree — a comparison flipped
(`<` ↔ `<=`, `==` ↔ `!=`, ...), an arithmetic operator swapped (`+` ↔ `-`, `*` ↔ `/`), `and`
↔ `or`, a boolean constant negated, an integer constant moved by one — and runs the given
tests against each mutant in a private copy of the repository (a `git worktree` of HEAD plus
the working tree's version of the module), so the checkout others work in is never touched. A
mutant is *killed* when the tests fail. Survivors are printed with their line so a person can
judge each: an equivalent mutant (same behaviour) or a missing test.

    python scripts/mutation_check.py evo0_eval/stats/common.py tests/stats/test_holm.py
    python scripts/mutation_check.py MODULE TESTS... --max 40 --seed 1

The idea is the classic one (DeMillo, Lipton and Sayward, "Hints on test data selection",
1978); tools such as mutmut do the same at scale. This one stays small so CI's machines need
nothing more than pytest.
"""

from __future__ import annotations

import argparse
import ast
import random
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

COMPARE_SWAPS: dict[type[ast.cmpop], str] = {
    ast.Lt: "<=",
    ast.LtE: "<",
    ast.Gt: ">=",
    ast.GtE: ">",
    ast.Eq: "!=",
    ast.NotEq: "==",
}
BINOP_SWAPS: dict[type[ast.operator], str] = {
    ast.Add: "-",
    ast.Sub: "+",
    ast.Mult: "/",
    ast.Div: "*",
    ast.FloorDiv: "/",
}


@dataclass(frozen=True)
class Mutant:
    line: int
    col: int
    end_col: int
    old: str
    new: str

    def apply(self, source: str) -> str:
        lines = source.splitlines(keepends=True)
        text = lines[self.line - 1]
        lines[self.line - 1] = text[: self.col] + self.new + text[self.end_col :]
        return "".join(lines)


def _operator_span(line: str, start: int, end: int, token: str) -> int | None:
    """Column of `token` in line[start:end], where an operator sits between two operands."""
    at = line.find(token, start, end)
    return None if at < 0 else at


def mutants(source: str) -> list[Mutant]:
    """Every first-order mutant of `source` on a single line (multi-line nodes are skipped)."""
    lines = source.splitlines()
    out: list[Mutant] = []
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.FunctionDef | ast.ClassDef | ast.Module | ast.AsyncFunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    for node in ast.walk(ast.parse(source)):
        if id(node) in docstrings:
            continue
        if isinstance(node, ast.Compare) and node.lineno == node.end_lineno:
            text = lines[node.lineno - 1]
            left_end = node.left.end_col_offset or 0
            right_start = node.comparators[0].col_offset
            for token in ("<=", ">=", "==", "!=", "<", ">"):
                kind = type(node.ops[0])
                if kind in COMPARE_SWAPS and _symbol(kind) == token:
                    at = _operator_span(text, left_end, right_start, token)
                    if at is not None:
                        out.append(
                            Mutant(node.lineno, at, at + len(token), token, COMPARE_SWAPS[kind])
                        )
                    break
        elif isinstance(node, ast.BinOp) and node.lineno == node.end_lineno:
            kind = type(node.op)
            if kind in BINOP_SWAPS:
                text = lines[node.lineno - 1]
                token = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}.get(kind, "//")
                at = _operator_span(
                    text, node.left.end_col_offset or 0, node.right.col_offset, token
                )
                if at is not None:
                    out.append(Mutant(node.lineno, at, at + len(token), token, BINOP_SWAPS[kind]))
        elif isinstance(node, ast.BoolOp) and node.lineno == node.end_lineno:
            text = lines[node.lineno - 1]
            token, new = (" and ", " or ") if isinstance(node.op, ast.And) else (" or ", " and ")
            first = node.values[0].end_col_offset or 0
            at = _operator_span(text, first, node.values[1].col_offset, token)
            if at is not None:
                out.append(Mutant(node.lineno, at, at + len(token), token, new))
        elif isinstance(node, ast.Constant) and node.lineno == node.end_lineno:
            old = lines[node.lineno - 1][node.col_offset : node.end_col_offset]
            if node.value is True or node.value is False:
                out.append(
                    Mutant(
                        node.lineno,
                        node.col_offset,
                        node.end_col_offset or 0,
                        old,
                        str(not node.value),
                    )
                )
            elif type(node.value) is int and old.isdigit():
                out.append(
                    Mutant(
                        node.lineno,
                        node.col_offset,
                        node.end_col_offset or 0,
                        old,
                        str(node.value + 1),
                    )
                )
    return sorted(set(out), key=lambda m: (m.line, m.col))


def _symbol(kind: type[ast.cmpop]) -> str:
    return {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}[
        kind
    ]


def _run(tests: list[str], cwd: Path, timeout: float) -> bool:
    """True when the tests pass (the mutant survives)."""
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    try:
        done = subprocess.run(cmd, cwd=cwd, capture_output=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return False  # a mutant that hangs the tests is noticed
    return done.returncode == 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("module", help="path of the module to mutate, from the repository root")
    ap.add_argument("tests", nargs="+", help="test files or node ids that should notice")
    ap.add_argument("--max", type=int, default=30, help="mutants to try (a seeded sample)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant run")
    args = ap.parse_args(argv)
    module = Path(args.module)
    source = (ROOT / module).read_text()
    found = mutants(source)
    chosen = sorted(
        random.Random(args.seed).sample(found, min(args.max, len(found))),
        key=lambda m: (m.line, m.col),
    )
    with tempfile.TemporaryDirectory(prefix="mutation-") as tmp:
        copy = Path(tmp) / "repo"
        subprocess.run(
            ["git", "worktree", "add", "--detach", "-q", str(copy), "HEAD"], cwd=ROOT, check=True
        )
        try:
            for rel in [module, *(Path(t.split("::")[0]) for t in args.tests)]:
                shutil.copy2(ROOT / rel, copy / rel)  # the working tree's versions
            if not _run(args.tests, copy, args.timeout):
                print(f"{module}: the tests fail on the unmutated code; nothing to measure")
                return 2
            survivors = []
            for m in chosen:
                (copy / module).write_text(m.apply(source))
                if _run(args.tests, copy, args.timeout):
                    survivors.append(m)
            (copy / module).write_text(source)
        finally:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(copy)], cwd=ROOT, check=False
            )
    killed = len(chosen) - len(survivors)
    print(f"{module}: {killed}/{len(chosen)} mutants killed ({len(found)} possible)")
    for m in survivors:
        print(f"  survived {module}:{m.line}: {m.old.strip()!r} -> {m.new.strip()!r}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
