"""A real, throw-away PostgreSQL server for the test session (no mock, no SQLite stand-in).

Debian's binaries (`postgresql` package, installed by scripts/install.sh) run `initdb` and
`pg_ctl` as the `postgres` user when the tests run as root (CI), or as the current user
otherwise. The cluster lives in a temp folder, listens on 127.0.0.1 and a free port only,
trusts loopback connections and skips fsync (a crash loses nothing worth keeping). The
evo0-eval schema is migrated once into `evo0_template`; each test gets its own database
copied from it (`CREATE DATABASE ... TEMPLATE`), which takes milliseconds."""

from __future__ import annotations

import atexit
import itertools
import os
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

PG_BIN_DIRS = sorted(Path("/usr/lib/postgresql").glob("*/bin"), reverse=True)
TEMPLATE = "evo0_template"
# Searched after $PATH: a root shell reached by `su` without `-` (or `env -i PATH=/usr/bin:/bin`)
# has no /usr/sbin on PATH, yet that is where Debian keeps runuser.
SYSTEM_DIRS = ("/usr/local/sbin", "/usr/local/bin", "/usr/sbin", "/usr/bin", "/sbin", "/bin")


def find_tool(name: str, path: str | None = None) -> str | None:
    """`shutil.which` on $PATH (or `path`), then in the system folders $PATH may lack."""
    search = os.pathsep.join(
        [path if path is not None else os.environ.get("PATH", ""), *SYSTEM_DIRS]
    )
    return shutil.which(name, path=search)


def pg_bin(path: str | None = None) -> Path | None:
    """The folder holding initdb and pg_ctl (newest Debian version first, then $PATH and the
    system folders)."""
    for folder in PG_BIN_DIRS:
        if (folder / "initdb").exists() and (folder / "pg_ctl").exists():
            return folder
    found = find_tool("initdb", path)
    return Path(found).parent if found and (Path(found).parent / "pg_ctl").exists() else None


def driver_missing() -> str | None:
    try:
        import psycopg  # noqa: F401
    except ImportError as exc:
        return f"the psycopg driver is not installed ({exc}); pip install '.[postgres]'"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PgServer:
    """One cluster: `start()`, `fresh_url()` per test, `stop()` at the end of the session."""

    def __init__(self, bindir: Path):
        self.bindir = bindir
        self.root = Path(tempfile.mkdtemp(prefix="evo0-pg-"))
        self.data = self.root / "data"
        self.port = _free_port()
        self.as_root = os.geteuid() == 0
        self.runuser = find_tool("runuser") if self.as_root else None
        self.user = "postgres" if self.as_root else _current_user()
        self._names = itertools.count()

    def _run(self, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
        cmd = [str(self.bindir / args[0]), *args[1:]]
        if self.as_root:  # initdb refuses to run as root
            cmd = [self.runuser or "runuser", "-u", "postgres", "--", *cmd]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=self.root)

    def start(self) -> None:
        if self.as_root:
            shutil.chown(self.root, "postgres")
        self.root.chmod(0o700)
        done = self._run(
            "initdb",
            "-D",
            str(self.data),
            "-U",
            self.user,
            "-A",
            "trust",
            "-E",
            "UTF8",
            "--locale=C",
            "--no-sync",
        )
        if done.returncode != 0:
            raise RuntimeError(f"initdb failed: {done.stderr.strip()[-500:]}")
        options = (
            f"-c listen_addresses=127.0.0.1 -c port={self.port} -c fsync=off "
            f"-c synchronous_commit=off -c full_page_writes=off "
            f"-c unix_socket_directories={self.root} -c max_connections=200"
        )
        done = self._run(
            "pg_ctl",
            "-D",
            str(self.data),
            "-l",
            str(self.root / "log"),
            "-o",
            options,
            "-w",
            "-t",
            "60",
            "start",
        )
        if done.returncode != 0:
            log = (
                (self.root / "log").read_text(errors="replace")[-800:]
                if (self.root / "log").exists()
                else ""
            )
            raise RuntimeError(f"pg_ctl start failed: {done.stderr.strip()[-300:]} {log}")

    def url(self, database: str) -> str:
        return f"postgresql+psycopg://{self.user}@127.0.0.1:{self.port}/{database}"

    def admin(self, sql: str) -> None:
        """Run one statement outside a transaction (CREATE/DROP DATABASE need that)."""
        import psycopg

        with psycopg.connect(
            host="127.0.0.1", port=self.port, user=self.user, dbname="postgres", autocommit=True
        ) as conn:
            conn.execute(sql)

    def make_template(self) -> None:
        """Migrate the schema once; every test database is a copy of this one."""
        from evo0_eval.store.schema.db import open_store

        self.admin(f"CREATE DATABASE {TEMPLATE} TEMPLATE template0")
        open_store(self.url(TEMPLATE)).close()

    def fresh_url(self, *, migrated: bool = True) -> str:
        name = f"t_{next(self._names)}"
        source = TEMPLATE if migrated else "template0"
        self.admin(f"CREATE DATABASE {name} TEMPLATE {source}")
        return self.url(name)

    def stop(self) -> None:
        """Idempotent: called by the fixture's teardown and again at exit."""
        if self.data.exists():
            self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop", timeout=60)
        shutil.rmtree(self.root, ignore_errors=True)


def _current_user() -> str:
    import getpass

    return getpass.getuser()


def start_server() -> PgServer:
    """Start a server or raise RuntimeError saying why not (the fixture turns that into
    `needs()`: a skip locally, a failure under CI=true)."""
    missing = driver_missing()
    if missing:
        raise RuntimeError(missing)
    bindir = pg_bin()
    if bindir is None:
        raise RuntimeError("no initdb/pg_ctl found (apt-get install postgresql)")
    if os.geteuid() == 0 and not find_tool("runuser"):
        raise RuntimeError("running as root without runuser: cannot start initdb as postgres")
    for attempt in range(3):  # pytest-xdist workers each start one; a port may be taken between
        server = PgServer(bindir)  # _free_port() and the server's bind
        atexit.register(server.stop)  # also when the session ends without fixture teardown
        try:
            server.start()
            server.make_template()
            return server
        except RuntimeError:
            server.stop()
            if attempt == 2:
                raise
        except BaseException:
            server.stop()
            raise
    raise AssertionError("unreachable")
