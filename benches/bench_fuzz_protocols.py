"""Fuzz `evo0-eval validate` with ~1,500 hostile protocols; print cases / tracebacks / hangs.

The hostile corpus of issue 14 (tests/protocol/fuzzkit.py), random structural mutations of the
shipped protocols (drop / duplicate / retype / swap containers / hostile scalars, 1-3 at a time),
random character edits of their text, all through the real loader and sim checks in-process
under a per-case alarm; then a sample through the CLI in subprocesses limited to 1 GiB of
address space. Goal: 0 tracebacks, 0 hangs, 0 malformed error lines.

    PYTHONPATH=$PWD python benches/bench_fuzz_protocols.py [CASES] [SEED]
"""

from __future__ import annotations

import copy
import random
import resource
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.protocol import fuzzkit
from tests.protocol.fuzzkit import HOSTILE, LOCATED, check, tree

OPS = ["drop", "duplicate", "retype", "swap", "hostile"]
JUNK = [
    "[",
    "]",
    "{",
    "}",
    ":",
    "- ",
    "&a ",
    "*a",
    "!!",
    "<<: ",
    "\n",
    "  ",
    "'",
    '"',
    "#",
    "{initial:>99999999}",
    "\\x00",
    "9" * 40,
    "include: /dev/zero\n",
    "|",
    ">",
    "? ",
    "%",
]


def structural(rng: random.Random) -> tuple[str, str]:
    name = rng.choice(fuzzkit.SHIPPED)
    data = fuzzkit.shipped_data(name)
    for _ in range(rng.randint(1, 3)):
        path = rng.choice([p for p, _ in fuzzkit.paths_of(data)])
        try:
            data = fuzzkit.mutate(
                data, path, rng.choice(OPS), copy.deepcopy(rng.choice(fuzzkit.HOSTILE_SCALARS))
            )
        except (KeyError, IndexError, TypeError):
            break
    return name, fuzzkit.dump(data)


def textual(rng: random.Random) -> tuple[str, str]:
    name = rng.choice(fuzzkit.SHIPPED)
    text = (fuzzkit.PROTOCOLS / name).read_text()
    for _ in range(rng.randint(1, 4)):
        at = rng.randrange(len(text) + 1)
        cut = rng.choice([0, 0, 1, 5, 40])
        text = text[:at] + rng.choice(JUNK) + text[at + cut :]
    return name, text


def run_cli(path: Path) -> tuple[str, list[str]]:
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
        resource.setrlimit(resource.RLIMIT_CPU, (60, 60))

    try:
        r = subprocess.run(
            [sys.executable, "-m", "evo0_eval", "validate", str(path)],
            capture_output=True,
            text=True,
            timeout=60,
            preexec_fn=limit,
        )
    except subprocess.TimeoutExpired:
        return "hang", []
    lines = r.stderr.strip().splitlines()
    if "Traceback" in r.stderr or r.returncode not in (0, 1):
        return "traceback", lines
    return ("ok" if r.returncode == 0 else "errors"), lines


def main() -> None:
    total = int(sys.argv[1]) if len(sys.argv) > 1 else 1500
    rng = random.Random(int(sys.argv[2]) if len(sys.argv) > 2 else 14)
    counts: Counter[str] = Counter()
    slowest = (0.0, "")
    examples: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        root = tree({}, base)
        cases: list[tuple[str, dict[str, str]]] = [(f"hostile:{n}", f) for n, f, _ in HOSTILE]
        while len(cases) < total - 20:
            kind = rng.choice(["structural", "structural", "textual"])
            name, text = structural(rng) if kind == "structural" else textual(rng)
            cases.append((f"{kind}:{name}", {name: text}))
        cli_sample = rng.sample(cases, 20)
        for label, files in cases:
            originals = {n: (root / n).read_bytes() if (root / n).exists() else None for n in files}
            target = tree(files, base)
            t = time.perf_counter()
            result = check(target)
            took = time.perf_counter() - t
            slowest = max(slowest, (took, label))
            counts["cases"] += 1
            counts[result.kind] += 1
            if not result.well_formed and result.kind == "errors":
                counts["malformed"] += 1
            if result.kind in ("traceback", "hang") or (
                result.kind == "errors" and not result.well_formed
            ):
                examples.append(
                    f"{label}: {result.kind} {result.detail[-300:] or result.lines[:2]}"
                )
            for n, raw in originals.items():
                (root / n).unlink() if raw is None else (root / n).write_bytes(raw)
        for _label, files in cli_sample:
            with tempfile.TemporaryDirectory() as one:
                kind, lines = run_cli(tree(files, Path(one)))
            counts["cli cases"] += 1
            counts[f"cli {kind}"] += 1
            if kind == "errors" and not all(LOCATED.match(line) for line in lines):
                counts["cli malformed"] += 1
    rss_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"fuzz cases run: {counts['cases']} in-process + {counts['cli cases']} via the CLI")
    print(
        f"  ok {counts['ok']}, located errors {counts['errors']}, tracebacks {counts['traceback']}, "
        f"hangs {counts['hang']}, malformed error lines {counts['malformed']}"
    )
    print(
        f"  CLI: ok {counts['cli ok']}, errors {counts['cli errors']}, tracebacks "
        f"{counts['cli traceback']}, hangs {counts['cli hang']}, malformed {counts['cli malformed']}"
    )
    print(
        f"  slowest case {slowest[0]:.2f} s ({slowest[1]}), peak RSS of the in-process run {rss_mib:.0f} MiB"
    )
    for line in examples[:10]:
        print("  " + line)
    bad = (
        counts["traceback"]
        + counts["hang"]
        + counts["malformed"]
        + counts["cli traceback"]
        + counts["cli hang"]
        + counts["cli malformed"]
    )
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
