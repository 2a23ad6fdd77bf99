"""The SQLite connection: one writer under a lock, a pool of readers, migrations at open.

WAL mode: readers never block the writer. ``synchronous=NORMAL`` in WAL mode: every commit
survives a crash or kill -9 of the server (the WAL is written before the commit returns);
only a power cut or kernel crash can lose the last commits, never corrupt the database.
That saves an fsync per commit, which is a sizeable part of a short session.

Every write goes through one connection under one lock, so writers never contend
("database is locked" cannot happen inside one process). The lock is a thread lock held
only by worker threads: nothing on the event loop may call into this module directly.
"""

from __future__ import annotations

import logging
import queue
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pidlab.service.store import migrations

log = logging.getLogger("pidlab.store")


class Database:
    """One SQLite file, opened and migrated to :data:`migrations.LATEST`."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._closed = False
        self._readers: queue.SimpleQueue[sqlite3.Connection] = queue.SimpleQueue()
        self._all_readers: list[sqlite3.Connection] = []
        self._readers_lock = threading.Lock()
        self._writer = self._connect()
        with self._lock:
            done = migrations.migrate(self._writer)
        if done:
            freed = self.reclaim()  # pages of the tables a step rebuilt or dropped
            log.info("database %s migrated through steps %s (%d free pages given back)",
                     self.path, done, freed)

    def _connect(self, *, read_only: bool = False) -> sqlite3.Connection:
        conn = sqlite3.connect(
            self.path, timeout=30.0, isolation_level=None, check_same_thread=False
        )
        conn.row_factory = sqlite3.Row
        conn.execute("PRAGMA busy_timeout=30000")
        if not read_only:
            conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        if read_only:
            conn.execute("PRAGMA query_only=1")
        return conn

    @contextmanager
    def write(self) -> Iterator[sqlite3.Connection]:
        """One ``BEGIN IMMEDIATE`` transaction on the writer: committed, or rolled back."""
        with self._lock:
            if self._closed:
                raise RuntimeError("the store is closed")
            conn = self._writer
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")

    @contextmanager
    def read(self) -> Iterator[sqlite3.Connection]:
        """A read-only connection borrowed from the pool.

        A connection borrowed when the store closes stays open until it is given back:
        closing it under a query running in another thread crashed the interpreter.
        """
        try:
            conn = self._readers.get_nowait()
        except queue.Empty:
            with self._readers_lock:
                if self._closed:
                    raise RuntimeError("the store is closed") from None
                conn = self._connect(read_only=True)
                self._all_readers.append(conn)
        try:
            yield conn
        finally:
            with self._readers_lock:
                if self._closed:
                    conn.close()
                    self._all_readers.remove(conn)
                else:
                    self._readers.put(conn)

    def reclaim(self, max_pages: int = 0) -> int:
        """Give free pages back to the file system (``incremental_vacuum``); 0 = all.

        The database is in ``auto_vacuum = INCREMENTAL`` mode (migration 4), so after
        deletes the file shrinks here instead of staying at its largest size forever.
        Returns how many pages were free before.
        """
        with self._lock:
            if self._closed:
                return 0
            free = int(self._writer.execute("PRAGMA freelist_count").fetchone()[0])
            if free:
                # executescript steps the pragma to completion (execute frees one page)
                self._writer.executescript(f"PRAGMA incremental_vacuum({int(max_pages)});")
            return free

    def close(self) -> None:
        """Close the writer and every idle reader (idempotent); a reader borrowed now is
        closed when it is given back, and no new one is lent."""
        with self._lock:
            if self._closed:
                return
            with self._readers_lock:
                self._closed = True
            self._writer.close()
        with self._readers_lock:
            while True:
                try:
                    conn = self._readers.get_nowait()
                except queue.Empty:
                    break
                conn.close()
                self._all_readers.remove(conn)

    def integrity_check(self) -> str:
        """``PRAGMA integrity_check``: ``"ok"`` for a sound database."""
        with self.read() as conn:
            return str(conn.execute("PRAGMA integrity_check").fetchone()[0])
