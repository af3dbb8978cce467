"""The registry's directory of temporary files, and its cleaning.

Every temporary file the server writes (an upload in flight) is created here by
:meth:`ScratchDir.file`, which holds an exclusive ``flock`` on it from its creation until it is
deleted. A file nobody holds a lock on belongs to no live process: its writer was killed before
it could delete it. :meth:`ScratchDir.clean` removes exactly those, so that it is safe while
other processes (a second server on the same database, ``skillbank db gc``) use the directory;
the kernel drops a killed process's locks, so nothing else has to know who died.

The directory is ``Settings.temp_dir`` when set; by default :func:`default_temp_dir` derives it
from the database URL (beside a SQLite file, else under the system's temporary directory), so
that the server and ``skillbank db gc`` on the same database find the same directory.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import logging
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import sqlalchemy as sa

from skillbank.config import Settings

logger = logging.getLogger(__name__)

PREFIX = "skillbank-"


@dataclass(frozen=True)
class CleanReport:
    """What :meth:`ScratchDir.clean` removed."""

    files_removed: int
    bytes_removed: int


def default_temp_dir(database_url: str) -> Path:
    """The temporary directory of the registry on ``database_url``.

    ``<name>.tmp`` beside a SQLite database file; for an in-memory SQLite database or a
    server database, ``skillbank-<hash of the URL>.tmp`` under the system's temporary directory.
    """
    url = sa.make_url(database_url)
    if url.get_backend_name() == "sqlite" and url.database not in (None, "", ":memory:"):
        database = Path(str(url.database))
        beside = database.with_suffix(".tmp")
        return beside if beside != database else database.with_name(database.name + ".d")
    plain = url.render_as_string(hide_password=True)
    digest = hashlib.sha256(plain.encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"skillbank-{digest}.tmp"


def temp_dir_of(settings: Settings) -> Path:
    """The temporary directory ``settings`` name, or the default one of their database."""
    if settings.temp_dir:
        return Path(settings.temp_dir)
    return default_temp_dir(settings.database_url)


def _try_lock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the open file ``fd`` (nobody removed or replaced it)."""
    try:
        named = path.stat()
    except FileNotFoundError:
        return False
    held = os.fstat(fd)
    return (named.st_dev, named.st_ino) == (held.st_dev, held.st_ino)


class ScratchDir:
    """A directory of locked temporary files, cleaned of those whose writer died."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    def _ensure(self) -> None:
        self.path.mkdir(parents=True, exist_ok=True, mode=0o700)

    @contextlib.contextmanager
    def file(self, prefix: str = "upload-", suffix: str = "") -> Iterator[tuple[Path, BinaryIO]]:
        """A new temporary file, locked while the block runs and deleted when it ends."""
        self._ensure()
        while True:
            fd, name = tempfile.mkstemp(prefix=PREFIX + prefix, suffix=suffix, dir=self.path)
            path = Path(name)
            fcntl.flock(fd, fcntl.LOCK_EX)
            if _same_file(fd, path):
                break
            os.close(fd)  # a cleaner took it between its creation and the lock: another one
        handle = os.fdopen(fd, "w+b")
        try:
            yield path, handle
        finally:
            path.unlink(missing_ok=True)  # before the lock goes, so no cleaner sees it unlocked
            handle.close()

    def clean(self) -> CleanReport:
        """Remove the files of this directory that no live process holds; what was removed."""
        files = removed = 0
        try:
            entries = list(os.scandir(self.path))
        except FileNotFoundError:
            return CleanReport(0, 0)
        for entry in entries:
            if not entry.name.startswith(PREFIX) or not entry.is_file(follow_symlinks=False):
                continue
            path = Path(entry.path)
            try:
                fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
            except FileNotFoundError:
                continue
            try:
                if _try_lock(fd) and _same_file(fd, path):
                    size = os.fstat(fd).st_size
                    path.unlink()
                    files, removed = files + 1, removed + size
            finally:
                os.close(fd)
        if files:
            logger.info("removed %d temporary files (%d bytes) from %s", files, removed, self.path)
        return CleanReport(files, removed)
