"""An exclusive lock on the data directory: one server per folder.

Two servers on one data directory corrupt each other's view (the second would mark the
first's running sessions failed, its stops and deletes would miss the first's sessions).
The server holds ``fcntl.flock(LOCK_EX)`` on ``<data dir>/pidlab.lock`` from before it
opens the database until it has closed it; the kernel drops the lock if the process dies,
so a kill -9 never leaves a stale lock behind.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

log = logging.getLogger("pidlab")

try:
    import fcntl
except ImportError:  # pragma: no cover - not a POSIX system
    fcntl = None  # type: ignore[assignment]

LOCK_NAME = "pidlab.lock"


class DataDirLocked(RuntimeError):
    """Another server holds the data directory; the message says which and what to do."""


class DataDirLock:
    """``with DataDirLock(path):`` or :meth:`acquire` / :meth:`release`."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)
        self.path = self.data_dir / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> DataDirLock:
        """Take the lock or raise :class:`DataDirLocked` at once (never waits)."""
        self.data_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        if fcntl is None:  # pragma: no cover
            log.warning("no fcntl here: the data directory is not locked against a second server")
            self._fd = fd
            return self
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise DataDirLocked(
                f"the data directory {self.data_dir} is in use by another pidlab server "
                f"(pid {holder}); stop that one, or give this one another PIDLAB_DATA_DIR"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Let the directory go (idempotent)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)

    def __enter__(self) -> DataDirLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
