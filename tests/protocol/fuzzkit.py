"""Shared by the protocol fuzz tests and benches/bench_fuzz_protocols.py: hostile protocols,
structural mutations of the shipped ones, and one bounded, classified check per case.

A case is a dict {relative path: text} written into a copy of the shipped protocol tree; the
first key is the file to validate. `check` loads it through the real loader and sim validation
(what `evo0-eval validate` runs) and classifies the result, never letting an exception escape.
"""

from __future__ import annotations

import re
import shutil
import signal
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]
PROTOCOLS = REPO / "protocols"
SHIPPED = sorted(
    p.relative_to(PROTOCOLS).as_posix()
    for p in [*PROTOCOLS.glob("*.yaml"), *PROTOCOLS.glob("sim/*.yaml")]
)
LOCATED = re.compile(r"^[^\n]+:\d+:\d+: [^\n]+$")
CASE_SECONDS = 10

MINI = """\
name: mini
version: 1
policies: {baseline: a, compare: [b]}
tasks:
  - {id: t, title: T, instruction: i, trials: 2, setup: "on {initial}"}
"""


def _bomb(levels: int = 12, width: int = 9) -> str:
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    return MINI + "sim:\n" + "".join(f"  {line}\n" for line in lines)


def _task(extra: str) -> str:
    return MINI.replace('setup: "on {initial}"}', 'setup: "on {initial}"' + extra + "}")


# (name, {file: text}, needle expected in the single error line)
HOSTILE: list[tuple[str, dict[str, str], str]] = [
    ("alias_bomb", {"p.yaml": _bomb()}, "YAML nodes"),
    ("self_anchor", {"p.yaml": MINI + "sim: &s {loop: *s}\n"}, "refers to itself"),
    ("self_anchor_seq", {"p.yaml": MINI + "sim: {a: &s [*s]}\n"}, "refers to itself"),
    ("deep_flow", {"p.yaml": MINI + "sim: " + "[" * 5000 + "]" * 5000 + "\n"}, "nesting"),
    (
        "deep_block",
        {
            "p.yaml": MINI
            + "sim:\n"
            + "".join("  " * (i + 1) + f"k{i}:\n" for i in range(100))
            + "  " * 101
            + "x\n"
        },
        "nesting deeper",
    ),
    ("custom_tag", {"p.yaml": MINI + "sim: !evil {a: 1}\n"}, "YAML tag '!evil'"),
    (
        "custom_scalar_tag",
        {"p.yaml": MINI.replace("version: 1", "version: !evil 1")},
        "YAML tag '!evil'",
    ),
    (
        "python_object",
        {"p.yaml": MINI + "sim: !!python/object:os.system {a: 1}\n"},
        "'!!python/object",
    ),
    ("python_name", {"p.yaml": MINI + "description: !!python/name:os.system ''\n"}, "python/name"),
    ("bad_binary", {"p.yaml": MINI + "description: !!binary '@@@not base64'\n"}, "is not allowed"),
    ("set_tag", {"p.yaml": MINI + "sim: !!set {a, b}\n"}, "is not allowed"),
    ("merge_key", {"p.yaml": MINI + "base: &b {x: 1}\nsim:\n  <<: *b\n"}, "merge keys"),
    (
        "huge_int",
        {"p.yaml": MINI.replace("version: 1", "version: 1\nseed: " + "9" * 5000)},
        "more than 30 digits",
    ),
    ("huge_int_sim", {"p.yaml": MINI + "sim: {n: -" + "1" * 5000 + "}\n"}, "more than 30 digits"),
    ("bad_timestamp", {"p.yaml": MINI + "sim: {when: 2024-13-45}\n"}, "invalid timestamp"),
    ("bad_int_tag", {"p.yaml": MINI + "sim: {n: !!int abc}\n"}, "invalid int"),
    ("bad_float_tag", {"p.yaml": MINI + "sim: {n: !!float abc}\n"}, "invalid float"),
    ("nul_include", {"p.yaml": 'include: "base\\0.yaml"\n' + MINI}, "NUL byte"),
    ("include_urandom", {"p.yaml": "include: /dev/urandom\n" + MINI}, "outside"),
    ("include_etc_shadow", {"p.yaml": "include: /etc/shadow\n" + MINI}, "outside"),
    ("include_dotdot", {"sim/p.yaml": "include: ../../../etc/passwd\n" + MINI}, "outside"),
    ("include_dir", {"p.yaml": "include: sim\n" + MINI}, "not a regular file"),
    (
        "include_not_mapping",
        {"p.yaml": "include: list.yaml\n" + MINI, "list.yaml": "[1, 2]\n"},
        "not a mapping",
    ),
    (
        "include_scalar",
        {"p.yaml": "include: s.yaml\n" + MINI, "s.yaml": "just text\n"},
        "not a mapping",
    ),
    ("include_number", {"p.yaml": "include: 5\n" + MINI}, "include must be a file name"),
    (
        "include_diamond",
        {
            "p.yaml": "include: [" + ", ".join(["d.yaml"] * 70) + "]\n" + MINI,
            "d.yaml": "description: x\n",
        },
        "more than 64 files",
    ),
    ("too_big", {"p.yaml": MINI + "description: '" + "x" * (1 << 20) + "'\n"}, "larger than"),
    ("not_utf8", {"p.yaml": MINI + "description: caf\udce9\n"}, "not UTF-8"),
    ("raw_escape", {"p.yaml": MINI + "description: a\x1bb\n"}, "is not allowed in YAML"),
    (
        "format_width",
        {"p.yaml": MINI.replace("on {initial}", "{initial:>2000000000}")},
        "format spec",
    ),
    (
        "format_attr",
        {"p.yaml": MINI.replace("on {initial}", "{initial.__init__.__globals__}")},
        "unknown placeholder",
    ),
    (
        "format_index",
        {"p.yaml": MINI.replace("on {initial}", "{initial[0]}")},
        "unknown placeholder",
    ),
    ("format_conversion", {"p.yaml": MINI.replace("on {initial}", "{initial!r}")}, "conversion"),
    (
        "format_unbalanced",
        {"p.yaml": MINI.replace("on {initial}", "on {initial")},
        "literal braces",
    ),
    (
        "level_setup_width",
        {
            "p.yaml": MINI
            + "conditions:\n  - {id: c, title: C, levels: [{id: l, title: L, setup: '{initial:9999999}'}]}\n"
        },
        "format spec",
    ),
    (
        "executor_width",
        {"p.yaml": MINI + "executor: {command: [run, '{initial:>2000000000}']}\n"},
        "format spec",
    ),
    (
        "executor_attr",
        {"p.yaml": MINI + "executor: {command: [run, '{policy.__class__}']}\n"},
        "unknown placeholder",
    ),
    (
        "executor_artifact",
        {"p.yaml": MINI + "executor: {command: [run], artifact: '{trial!s}'}\n"},
        "conversion",
    ),
    ("sim_list", {"p.yaml": MINI + "sim: [1, 2]\n"}, "sim"),
    ("task_sim_scalar", {"p.yaml": _task(", sim: 5")}, "sim"),
    ("conditions_mapping", {"p.yaml": MINI + "conditions: {a: 1}\n"}, "conditions"),
    ("conditions_scalar", {"p.yaml": MINI + "conditions: 5\n"}, "conditions"),
    (
        "condition_sim_list",
        {"p.yaml": MINI + "conditions:\n  - {id: c, title: C, sim: [a]}\n"},
        "sim",
    ),
    ("trials_true", {"p.yaml": MINI.replace("trials: 2", "trials: true")}, "valid integer"),
    ("trials_text", {"p.yaml": MINI.replace("trials: 2", "trials: '2'")}, "valid integer"),
    ("trials_float", {"p.yaml": MINI.replace("trials: 2", "trials: 2.0")}, "valid integer"),
    ("seed_text", {"p.yaml": MINI + "seed: '3'\n"}, "valid integer"),
    ("blinding_text", {"p.yaml": MINI + "blinding: 'no'\n"}, "valid boolean"),
    ("schema_version_true", {"p.yaml": MINI + "schema_version: true\n"}, "integer 1"),
    ("huge_key", {"p.yaml": MINI + "? " + "k" * 100_000 + "\n: 1\n"}, "unknown key"),
    ("long_implicit_key", {"p.yaml": MINI + "k" * 2000 + ": 1\n"}, "YAML syntax error"),
    (
        "alias_long_text",
        {
            "p.yaml": MINI
            + "sim:\n  a: &a '"
            + "x" * 900_000
            + "'\n  b: ["
            + ", ".join(["*a"] * 10)
            + "]\n"
        },
        "MiB of text",
    ),
    (
        "huge_pattern_value",
        {"p.yaml": MINI.replace("name: mini", "name: '" + "x y" * 50_000 + "'")},
        "name",
    ),
    ("multi_document", {"p.yaml": MINI + "---\n" + MINI}, "YAML syntax error"),
    ("undefined_alias", {"p.yaml": MINI + "sim: *nowhere\n"}, "undefined alias"),
    ("empty", {"p.yaml": ""}, "empty"),
    ("top_level_list", {"p.yaml": "[1, 2]\n"}, "must be a mapping"),
    ("complex_key", {"p.yaml": MINI + "? [a, b]\n: 1\n"}, "plain values"),
]


@dataclass
class Result:
    kind: str  # ok | errors | traceback | hang
    lines: list[str]
    detail: str = ""

    @property
    def well_formed(self) -> bool:
        """ok, or at least one error and every error one located line."""
        if self.kind == "ok":
            return True
        return (
            self.kind == "errors"
            and bool(self.lines)
            and all(LOCATED.match(line) for line in self.lines)
        )


class _Hang(Exception):
    pass


@contextmanager
def deadline(seconds: int):
    """SIGALRM-based bound on one case (main thread only), so a hang is counted, not waited on.
    Any timer already armed (pytest-timeout's) is re-armed with what was left of it."""
    import time

    def fire(signum, frame):
        raise _Hang()

    old = signal.signal(signal.SIGALRM, fire)
    start = time.monotonic()
    previous, _ = signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        if previous:
            signal.setitimer(signal.ITIMER_REAL, max(previous - (time.monotonic() - start), 0.01))


def tree(files: dict[str, str], base: Path) -> Path:
    """A copy of protocols/ under `base` with `files` written over it; returns the first file."""
    root = base / "protocols"
    if not root.exists():
        shutil.copytree(PROTOCOLS, root, ignore=shutil.ignore_patterns("reference"))
    for name, text in files.items():
        target = root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(text.encode("utf-8", "surrogateescape"))
    return root / next(iter(files), "")


def check(path: Path, seconds: int = CASE_SECONDS) -> Result:
    """Run the real loader and sim checks on `path`; classify instead of raising."""
    import traceback

    from evo0_eval.cli.protocol_cmds import load_checked
    from evo0_eval.errors import ProtocolErrors

    try:
        with deadline(seconds):
            load_checked(path)
    except ProtocolErrors as exc:
        return Result("errors", list(exc.lines))
    except _Hang:
        return Result("hang", [], str(path))
    except BaseException:  # noqa: BLE001 - classifying every escape is the point
        return Result("traceback", [], traceback.format_exc(limit=-3))
    return Result("ok", [])


def check_files(files: dict[str, str], seconds: int = CASE_SECONDS) -> Result:
    with tempfile.TemporaryDirectory() as tmp:
        return check(tree(files, Path(tmp)), seconds)


# ---- structural mutations of the shipped protocols -------------------------------------

HOSTILE_SCALARS = [
    None,
    True,
    0,
    -1,
    2**70,
    1.5,
    float("nan"),
    "",
    "[/]",
    "[link=http://x]y[/link]",
    "\x1b]8;;http://x\x07",
    "{initial:>2000000000}",
    "{initial.__init__}",
    "x" * 5000,
    "/etc/shadow",
    "../../etc/passwd",
    "\u0665",
    "\uff15",
    [],
    {},
    [1, [2, [3]]],
    {"a": {"b": 1}},
]


def paths_of(data, prefix=()):
    """Every (path, value) in a nested structure, the root included."""
    yield prefix, data
    if isinstance(data, dict):
        for k, v in data.items():
            yield from paths_of(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from paths_of(v, prefix + (i,))


def _parent(data, path):
    node = data
    for part in path[:-1]:
        node = node[part]
    return node


def mutate(data, path, op: str, scalar):
    """Apply one structural mutation in place: drop / duplicate / retype / swap / hostile."""
    if not path:
        return scalar if op in ("retype", "hostile") else data
    parent, key = _parent(data, path), path[-1]
    value = parent[key]
    if op == "drop":
        del parent[key]
    elif op == "duplicate" and isinstance(parent, list):
        parent.append(value)
    elif op == "duplicate" and isinstance(parent, dict):
        parent[f"{key}_copy"] = value
    elif op == "swap":
        parent[key] = (
            list(value.values())
            if isinstance(value, dict)
            else {str(i): v for i, v in enumerate(value)}
            if isinstance(value, list)
            else [value]
        )
    elif op == "retype":
        parent[key] = (
            str(value) if not isinstance(value, str) else int(value) if value.isdigit() else [value]
        )
    else:
        parent[key] = scalar
    return data


def dump(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def shipped_data(name: str):
    return yaml.safe_load((PROTOCOLS / name).read_text())


# ---- round two (issue 26): constructor errors, long names, errors of merged protocols ----

_LONG = "a" * 5000
HOSTILE_ROUND2: list[tuple[str, dict[str, str], str]] = [
    (
        "timestamp_tag_text",
        {"p.yaml": MINI + "sim: {when: !!timestamp abc}\n"},
        "invalid timestamp",
    ),
    (
        "timestamp_tag_hour",
        {"p.yaml": MINI + "sim: {when: !!timestamp 2024-01-01T25:00:00}\n"},
        "invalid timestamp",
    ),
    ("bool_tag_text", {"p.yaml": MINI + "sim: {on: !!bool abc}\n"}, "invalid bool"),
    (
        "bool_tag_version",
        {"p.yaml": MINI.replace("version: 1", "version: !!bool maybe")},
        "invalid bool",
    ),
    ("int_tag_empty", {"p.yaml": MINI + "sim: {n: !!int ''}\n"}, "invalid int"),
    ("float_tag_empty", {"p.yaml": MINI + "sim: {n: !!float ''}\n"}, "invalid float"),
    ("include_name_too_long", {"p.yaml": f"include: {_LONG}.yaml\n" + MINI}, "cannot read include"),
    ("include_part_too_long", {"p.yaml": f"include: sim/{_LONG[:300]}/x.yaml\n" + MINI}, "include"),
    (
        "include_list_too_long",
        {"p.yaml": f"include: [{_LONG}.yaml]\n" + MINI},
        "cannot read include",
    ),
    ("task_id_list", {"p.yaml": MINI.replace("{id: t,", "{id: [t],")}, "tasks[0].id"),
    ("task_id_mapping", {"p.yaml": MINI.replace("{id: t,", "{id: {a: 1},")}, "tasks[0].id"),
    # errors of the whole protocol (pydantic's model checks) in a file that includes another
    (
        "merged_duplicate_tag",
        {
            "p.yaml": "include: base.yaml\n" + MINI + "failure_tags: [x, x]\n",
            "base.yaml": "description: shared\n",
        },
        "duplicate failure tag",
    ),
    (
        "merged_unknown_task",
        {
            "p.yaml": "include: base.yaml\n"
            + MINI
            + "conditions: [{id: c, title: C, tasks: [nope]}]\n",
            "base.yaml": "description: shared\n",
        },
        "unknown task",
    ),
]


def located_in(line: str, root: Path) -> bool:
    """Stricter than LOCATED: the line names a real file of the case's tree (not a placeholder
    such as `<protocol>`), and a line of that file that exists."""
    match = re.match(r"^(.+?):(\d+):(\d+): \S", line)
    if not match or not match.group(1).startswith(str(root)):
        return False
    file = Path(match.group(1))
    if not file.is_file():
        return False
    lines = file.read_bytes().count(b"\n") + 1
    return 1 <= int(match.group(2)) <= lines
