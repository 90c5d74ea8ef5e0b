"""Database failures as one line each: what went wrong with the file or server and what to do,
never the SQL statement or a traceback. Used at the store boundary (open_store, Store.session)
and by the CLI's last-resort handler."""

from __future__ import annotations

from evo0_eval.errors import UserError

# Driver module -> what `pip install` needs (the module and the distribution differ for some).
DRIVER_PACKAGES = {
    "psycopg2": "psycopg2-binary",
    "psycopg": "'psycopg[binary]'",
    "MySQLdb": "mysqlclient",
    "pymysql": "PyMySQL",
    "asyncpg": "asyncpg",
    "pg8000": "pg8000",
    "oracledb": "oracledb",
    "pyodbc": "pyodbc",
}

# SQLite's own messages (lower case, prefix match) -> the advice shown instead.
_SQLITE_HINTS = (
    (
        "attempt to write a readonly database",
        "the database is read-only (check the file's permissions and its mount)",
    ),
    (
        "unable to open database file",
        "cannot open the database file: its folder must be writable, because SQLite keeps "
        "-wal and -shm files beside it",
    ),
    (
        "database or disk is full",
        "the disk is full (or the database reached its size limit): the last change was not "
        "saved; free space and run again",
    ),
    (
        "database is locked",
        "the database is busy: another process held it past the 10 s timeout; try again",
    ),
    ("file is not a database", "not a SQLite database file"),
    (
        "database disk image is malformed",
        "the database file is damaged (malformed); restore it from a backup",
    ),
    ("disk i/o error", "disk I/O error while using the database (check the disk and its mount)"),
)

# A database server's messages (lower case, substring match) -> what to do; the driver's own
# first line follows, since it names the host, port, database or role concerned.
_SERVER_HINTS = (
    (
        "connection refused",
        "cannot reach the database server: is it running there and accepting TCP connections?",
    ),
    ("timeout expired", "the database server did not answer in time (check host and port)"),
    ("could not translate host name", "unknown database host"),
    ("password authentication failed", "the database server refused the login"),
    (
        "no password supplied",
        "the database server wants a password: put it in the URL "
        "(USER:PASSWORD@HOST) or in ~/.pgpass",
    ),
    ("does not exist", "the database or role does not exist on the server: create it first"),
    ("terminating connection", "the database server closed the connection; run again"),
    ("server closed the connection", "the database server closed the connection; run again"),
    (
        "value too long for type",
        "a text (a protocol name, version, id, label or operator) is "
        "longer than its database column; PostgreSQL enforces the "
        "length, SQLite does not: shorten it",
    ),
)

_MAX_DETAIL = 200


def _first_line(text: str) -> str:
    line = (text.strip().splitlines() or [""])[0].strip()
    return line if len(line) <= _MAX_DETAIL else line[:_MAX_DETAIL] + "..."


def is_db_failure(exc: BaseException) -> bool:
    """True for the database errors a user can act on: the file, the disk, the server. An
    IntegrityError or ProgrammingError is a bug in evo0-eval and keeps its traceback."""
    from sqlalchemy import exc as sa_exc

    if isinstance(exc, sa_exc.OperationalError):
        return True
    if isinstance(exc, sa_exc.DataError):  # a server refusing a value SQLite would store
        return True
    return type(exc) is sa_exc.DatabaseError  # e.g. "file is not a database"


def describe(exc: BaseException) -> str:
    """One short sentence for a DBAPI error: a known SQLite condition's advice, otherwise the
    driver's first line without SQLAlchemy's `[SQL: ...]` echo."""
    orig = getattr(exc, "orig", None) or exc
    detail = _first_line(str(orig))
    low = detail.lower()
    for prefix, advice in _SQLITE_HINTS:
        if low.startswith(prefix):
            return advice
    for fragment, advice in _SERVER_HINTS:
        if fragment in low:
            return f"{advice} ({_server_detail(detail)})"
    return f"database error: {detail}"


def _server_detail(detail: str) -> str:
    """psycopg prefixes `connection failed: `; the rest names the server and what it said."""
    return detail.removeprefix("connection failed: ")


def db_failure(exc: BaseException, label: str) -> UserError:
    return UserError(describe(exc), location=label)


def engine_failure(exc: Exception, url: str, label: str) -> UserError:
    """create_engine's refusals: an unknown URL scheme, an unparsable URL, a missing driver."""
    from sqlalchemy import exc as sa_exc

    scheme = url.split("://", 1)[0]
    if isinstance(exc, ImportError):
        module = (exc.name or "").split(".")[0] or "its driver"
        package = DRIVER_PACKAGES.get(module, module)
        return UserError(
            f"the {scheme} driver {module!r} is not installed: install the driver: "
            f"pip install {package}",
            location=label,
        )
    if isinstance(exc, sa_exc.NoSuchModuleError):
        return UserError(
            f"unknown database kind {scheme!r}: pass a file path, sqlite:///FILE or "
            "a server URL such as postgresql+psycopg://USER@HOST/DB",
            location=label,
        )
    if isinstance(exc, sa_exc.ArgumentError):
        return UserError(
            "not a database URL or file path: " + _first_line(str(exc)), location=label
        )
    return UserError("cannot use this database: " + _first_line(str(exc)), location=label)
