"""The SQL of the bulk import: per-trial columns shipped whole, then three INSERT ... SELECT.

Binding a 22-value row costs the Python driver several times what SQLite then needs to
store it (docs/performance.md); so nothing is bound per trial. Each per-trial column goes
to a temporary table as ONE JSON array (`json_each` on SQLite, `json_array_elements_text`
on PostgreSQL: parsed in C), and the database joins the columns with the
few shapes (`store.writes.imported.TrialShape`) and the initial-condition labels itself.
The three numbers every trial has travel as one integer, `shape << 36 | pair << 14 |
initial index`: an initial index is < 16,384 (a task has at most 10,000 trials), a pair and
a shape id < 2^22 (an import has at most 2,000,000 rows).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

INDEX_BITS, PAIR_BITS = 14, 22
SHAPE_SHIFT = INDEX_BITS + PAIR_BITS
LABEL_STRIDE = 1 << INDEX_BITS

# (column, SQLite type, PostgreSQL type) of the shapes table: JSON columns as JSON on
# PostgreSQL so that they move into `outcomes` without a cast
SHAPE_COLUMNS = (
    ("id", "INTEGER PRIMARY KEY", "bigint PRIMARY KEY"),
    ("task_no", "INTEGER", "bigint"),
    ("task", "TEXT", "text"),
    ("condition", "TEXT", "text"),
    ("level", "TEXT", "text"),
    ("policy", "TEXT", "text"),
    ("status", "TEXT", "text"),
    ("scored", "INTEGER", "integer"),
    ("success", "BOOLEAN", "boolean"),
    ("score", "INTEGER", "integer"),
    ("tags", "TEXT", "json"),
    ("notes", "TEXT", "text"),
    ("operator", "TEXT", "text"),
    ("cached_operator", "TEXT", "text"),
    ("station", "TEXT", "text"),
    ("binding", "TEXT", "text"),
    ("artifact", "TEXT", "text"),
    ("invalid_reason", "TEXT", "text"),
    ("extra", "TEXT", "json"),
    ("cached_tags", "TEXT", "text"),
    ("cached_stages", "TEXT", "text"),
)
LABEL_COLUMNS = (("id", "INTEGER", "bigint"), ("label", "TEXT", "text"))
STAGE_COLUMNS = (
    ("shape", "INTEGER", "bigint"),
    ("position", "INTEGER", "integer"),
    ("stage", "TEXT", "text"),
    ("passed", "BOOLEAN", "boolean"),
)
# per-trial columns beside the packed one: (table, value type on SQLite, on PostgreSQL)
OPTIONAL = {
    "code": ("TEXT", "text"),
    "started_at": ("TEXT", "timestamp"),
    "ended_at": ("TEXT", "timestamp"),
    "replaces": ("INTEGER", "bigint"),
}


class Transport:
    """One dialect's way to create the temporary tables and fill them."""

    def __init__(self, dbapi, dialect: str):
        self.pg = dialect == "postgresql"
        self.dbapi = dbapi
        self.mark = "%s" if self.pg else "?"
        self.filled: set[str] = set()  # per-trial tables with rows in them

    def create(self) -> None:
        kind = 2 if self.pg else 1  # the column of SHAPE_COLUMNS with this dialect's type
        temp = "CREATE TEMPORARY TABLE {} ({})" + (" ON COMMIT DROP" if self.pg else "")
        big = "bigint" if self.pg else "INTEGER"
        key = "PRIMARY KEY"
        tables = {
            "import_shapes": ", ".join(f"{c[0]} {c[kind]}" for c in SHAPE_COLUMNS),
            "import_rows": f"seq {big} {key}, packed {big}",
            "import_labels": f"id {big} {key}, label text",
            "import_stages": f"shape {big}, position integer, stage text, "
            f"passed boolean, {key} (shape, position)",
        }
        for name, (lite, pg) in OPTIONAL.items():
            tables[f"import_{name}"] = f"seq {big} {key}, value {pg if self.pg else lite}"
        self.tables = list(tables)
        with self._cursor() as cur:
            for name, columns in tables.items():
                cur.execute(f"DROP TABLE IF EXISTS {'' if self.pg else 'temp.'}{name}")
                cur.execute(temp.format(name, columns))

    def drop(self) -> None:
        """SQLite keeps temporary tables for the life of the (pooled) connection: drop them
        in the import's transaction. PostgreSQL's go at commit by themselves."""
        if not self.pg:
            with self._cursor() as cur:
                for name in self.tables:
                    cur.execute(f"DROP TABLE temp.{name}")

    def rows(self, table: str, columns: Sequence[tuple[str, str, str]], rows: list[tuple]) -> None:
        """A few rows (shapes, labels, stages), as ONE JSON array of arrays: an executemany would
        take the GIL back after every row, and while the checking thread holds it each
        hand-over waits out Python's switch interval."""
        if not rows:
            return
        names = ", ".join(c[0] for c in columns)
        if self.pg:
            values = ", ".join(f"CAST(v->>{k} AS {c[2].split()[0]})" for k, c in enumerate(columns))
            source = "json_array_elements(CAST(%s AS json)) AS e(v)"
        else:
            values = ", ".join(f"json_extract(value, '$[{k}]')" for k in range(len(columns)))
            source = "json_each(?)"
        with self._cursor() as cur:
            cur.execute(
                f"INSERT INTO {table} ({names}) SELECT {values} FROM {source}",
                (json.dumps(rows, ensure_ascii=False, separators=(",", ":")),),
            )

    def column(self, table: str, text: str, seq0: int) -> None:
        """A per-trial column of one piece, as one JSON array (`store.writes.bulk_pieces`): item
        i is trial seq0 + i; nulls are left out (the LEFT JOIN reads them back as NULL)."""
        if self.pg:
            sql = (
                f"INSERT INTO {table} SELECT %s + n - 1, CAST(v AS {_pg_type(table)}) FROM "
                f"json_array_elements_text(CAST(%s AS json)) WITH ORDINALITY AS e(v, n) "
                f"WHERE v IS NOT NULL"
            )
        else:
            sql = (
                f"INSERT INTO {table} SELECT ? + key, value FROM json_each(?) "
                f"WHERE value IS NOT NULL"
            )
        with self._cursor() as cur:
            cur.execute(sql, (seq0, text))
        self.filled.add(table)

    def clear(self) -> None:
        """Empty the per-trial tables the last piece filled (the shapes, labels and stages
        stay: later pieces use them too)."""
        with self._cursor() as cur:
            if self.pg and self.filled:
                cur.execute(f"TRUNCATE {', '.join(sorted(self.filled))}")
            else:
                for name in sorted(self.filled):
                    cur.execute(f"DELETE FROM temp.{name}")
        self.filled = set()

    @contextmanager
    def _cursor(self) -> Iterator:
        cur = self.dbapi.cursor()  # sqlite3's cursor is no context manager
        try:
            yield cur
        finally:
            cur.close()

    def execute(self, sql: str, params: tuple = ()) -> None:
        with self._cursor() as cur:
            cur.execute(sql.replace("?", self.mark), params)

    @contextmanager
    def checks_rebuilt(self, tables: Sequence[str]) -> Iterator[None]:
        """PostgreSQL: the secondary indexes and foreign keys of `tables` dropped for the
        insert and rebuilt after it, in this transaction (definitions read back from the
        catalog, so they come back exactly). Row by row, PostgreSQL's foreign-key triggers
        and index updates cost far more per trial than sorting each index once and checking
        each key in one join. Until commit the tables are
        locked even against readers, so the caller does this only for an import at least
        as big as what the tables hold (the rebuild covers their old rows too)."""
        with self._cursor() as cur:
            cur.execute(
                "SELECT conrelid::regclass::text, conname, pg_get_constraintdef(oid) "
                "FROM pg_constraint WHERE contype = 'f' AND conrelid::regclass::text "
                "= ANY(%s) ORDER BY conrelid::regclass::text, conname",
                (list(tables),),
            )
            keys = cur.fetchall()
            cur.execute(
                "SELECT indexrelid::regclass::text, pg_get_indexdef(indexrelid) "
                "FROM pg_index WHERE NOT indisprimary AND indrelid::regclass::text "
                "= ANY(%s) ORDER BY 1",
                (list(tables),),
            )
            indexes = cur.fetchall()
            for table, name, _ in keys:
                cur.execute(f'ALTER TABLE {table} DROP CONSTRAINT "{name}"')
            for name, _ in indexes:
                cur.execute(f"DROP INDEX {name}")
        yield
        with self._cursor() as cur:
            cur.execute("SET LOCAL maintenance_work_mem = '256MB'")  # sorts in memory
            for _, definition in indexes:
                cur.execute(definition)
            for table, name, definition in keys:
                cur.execute(f'ALTER TABLE {table} ADD CONSTRAINT "{name}" {definition}')

    def default_code(self, seq: str) -> str:
        """The display code of a trial of a big import that had none: I + hex(seq)."""
        return f"('I' || to_hex({seq}))" if self.pg else f"printf('I%x', {seq})"


def _pg_type(table: str) -> str:
    if table == "import_rows":
        return "bigint"
    return OPTIONAL[table.removeprefix("import_")][1]


def moves(
    t: Transport, campaign_id: int, trial0: int, outcome0: int, staged: set[str]
) -> list[str]:
    """The statements that move the staged rows into trials, outcomes and stages (on
    PostgreSQL the first two are ONE statement: trials and outcomes reference each other,
    and the references are checked at the end of each statement). `staged` names the
    optional columns that were staged; the others are NULL, and not joined."""
    shape = f"(r.packed >> {SHAPE_SHIFT})"
    index = f"(r.packed & {LABEL_STRIDE - 1})"
    pair = f"((r.packed >> {INDEX_BITS}) & {(1 << PAIR_BITS) - 1})"
    scored = "s.scored = 1"
    inner = "JOIN" if t.pg else "CROSS JOIN"  # SQLite: keeps import_rows the outer loop
    value, joins = {}, {}
    for name in OPTIONAL:
        null = f"CAST(NULL AS {OPTIONAL[name][1]})" if t.pg else "NULL"  # typed, for CASE
        value[name] = f"{name}.value" if name in staged else null
        joins[name] = (
            f"LEFT JOIN import_{name} {name} ON {name}.seq = r.seq " if name in staged else ""
        )
    rows = f"FROM import_rows r {inner} import_shapes s ON s.id = {shape} "
    times = joins["started_at"] + joins["ended_at"]
    code = f"COALESCE({value['code']}, {t.default_code('r.seq')})"
    trials = (
        "INSERT INTO trials (id, campaign_id, seq, task, condition, level, initial, "
        "initial_index, policy, code, pair, status, replaces_id, outcome_id, binding, "
        "artifact, invalid_reason, success, score, operator, tags, stages, started_at, "
        "ended_at) "
        f"SELECT {trial0} + r.seq, {campaign_id}, r.seq, s.task, s.condition, s.level, "
        f"l.label, {index}, s.policy, {code}, {pair}, s.status, {trial0} + {value['replaces']}, "
        f"CASE WHEN {scored} THEN {outcome0} + r.seq END, s.binding, s.artifact, "
        "s.invalid_reason, s.success, s.score, s.cached_operator, s.cached_tags, "
        "s.cached_stages, "
        f"CASE WHEN {scored} THEN {value['started_at']} END, "
        f"CASE WHEN {scored} THEN {value['ended_at']} END "
        f"{rows}JOIN import_labels l ON l.id = s.task_no * {LABEL_STRIDE} + {index} "
        f"{times}{joins['code']}{joins['replaces']}ORDER BY r.seq"
    )
    outcomes = (
        "INSERT INTO outcomes (id, trial_id, version, success, score, tags, notes, operator, "
        "started_at, ended_at, recorded_at, reason, extra, station) "
        f"SELECT {outcome0} + r.seq, {trial0} + r.seq, 1, s.success, s.score, s.tags, "
        f"s.notes, s.operator, {value['started_at']}, {value['ended_at']}, ?, NULL, s.extra, "
        f"s.station {rows}{times}WHERE {scored} ORDER BY r.seq"
    )
    stages = (
        "INSERT INTO outcome_stages (outcome_id, position, stage, passed) "
        f"SELECT {outcome0} + r.seq, g.position, g.stage, g.passed FROM import_rows r "
        f"{inner} import_stages g ON g.shape = {shape} ORDER BY r.seq, g.position"
    )
    if t.pg:
        return [f"WITH moved AS ({trials}) {outcomes}", stages]
    return [trials, outcomes, stages]
