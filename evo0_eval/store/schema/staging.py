"""The private file a new SQLite database is built in, and removing the ones a killed import left.

`store_kept_on_success` builds a new database as `.NAME.PID.new` beside NAME and links it into
place only when the import succeeds. A `kill -9` (or a power cut) leaves that file, hidden and
possibly large, with SQLite's `-journal`, `-wal` and `-shm` beside it, and nothing else would
ever remove it. Every later open of NAME does, but only what nobody can still be writing: a
name of exactly that form beside NAME, whose PID is not this process and names no process
here, and whose file no SQLite connection holds a lock on. The lock test covers an import
whose PID means nothing here (another host sharing the folder, another PID namespace): its
write transaction holds SQLite's lock bytes from the first row to the commit.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

SUFFIXES = ("-journal", "-wal", "-shm")
# SQLite's lock bytes in the main file (os_unix.c): PENDING, RESERVED and the SHARED range.
_LOCK_START = 0x40000000
_LOCK_LEN = 2 + 510


def staging_path(path: Path) -> Path:
    """Where this process builds a new database that will be named `path`."""
    return path.with_name(f".{path.name}.{os.getpid()}.new")


def remove_stale(path: Path) -> list[Path]:
    """Remove what killed imports into `path` left beside it; returns what was removed.
    Never raises: a folder that cannot be listed, or a file that cannot be removed, is left."""
    pattern = re.compile(
        rf"\.{re.escape(path.name)}\.([1-9][0-9]{{0,9}})\.new"
        rf"({'|'.join(map(re.escape, SUFFIXES))})?"
    )
    try:
        names = os.listdir(path.parent)
    except OSError:
        return []
    found: dict[int, list[str]] = {}
    for name in names:
        match = pattern.fullmatch(name)
        if match:
            found.setdefault(int(match.group(1)), []).append(name)
    removed: list[Path] = []
    for pid, group in sorted(found.items()):
        main = path.with_name(f".{path.name}.{pid}.new")
        if pid == os.getpid() or _alive(pid) or (main.name in group and _in_use(main)):
            continue
        for name in sorted(group, key=len, reverse=True):  # companions first, the file last
            target = path.with_name(name)
            try:
                if stat.S_ISREG(os.lstat(target).st_mode):
                    target.unlink()
                    removed.append(target)
            except OSError:
                continue
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # someone else's process, or a PID we cannot ask about: keep its file
    return True


def _in_use(file: Path) -> bool:
    """Whether any process holds (or is taking) one of SQLite's locks on `file`. The test
    lock is taken without waiting and released at once; any doubt counts as in use."""
    try:
        import fcntl
    except ImportError:
        return True
    try:
        fd = os.open(
            file,
            os.O_RDWR | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0),
        )
    except OSError:
        return True
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return True
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB, _LOCK_LEN, _LOCK_START, os.SEEK_SET)
        fcntl.lockf(fd, fcntl.LOCK_UN, _LOCK_LEN, _LOCK_START, os.SEEK_SET)
        return False
    except OSError:
        return True
    finally:
        os.close(fd)
