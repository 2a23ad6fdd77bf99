"""Ordered schema migrations on ``PRAGMA user_version``.

The database records the number of the last step applied in ``user_version``. Opening it
reads that number and applies every later step in order, each in its own transaction
together with the new ``user_version`` (so a crash leaves the database at one step or the
next, never in between). A database from a newer pidlab (a higher number than
:data:`LATEST`) is refused rather than guessed at.

To change the schema, append a step; never edit one that has shipped: lab databases
written by every earlier release go through the same list.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable
from dataclasses import dataclass

from pidlab.encoding import dumps, loads


class NewerDatabase(RuntimeError):
    """The file was written by a newer pidlab whose schema this one does not know."""


@dataclass(frozen=True)
class Step:
    """One schema change: ``apply(conn)`` runs inside a transaction unless ``vacuum``."""

    version: int
    name: str
    apply: Callable[[sqlite3.Connection], None]
    vacuum: bool = False


def _script(conn: sqlite3.Connection, sql: str) -> None:
    """Run ``;``-separated statements inside the caller's transaction.

    (``executescript`` would commit the open transaction first.)
    """
    for statement in sql.split(";"):
        if statement.strip():
            conn.execute(statement)


def _initial(conn: sqlite3.Connection) -> None:
    """Version 1: the schema of the first releases (``user_version`` written, never read)."""
    _script(conn, """
        CREATE TABLE meta (key TEXT PRIMARY KEY, value BLOB NOT NULL);
        CREATE TABLE sessions (
            id TEXT PRIMARY KEY,
            owner TEXT NOT NULL,
            plant TEXT NOT NULL,
            status TEXT NOT NULL,
            reason TEXT,
            created_at REAL NOT NULL,
            updated_at REAL NOT NULL,
            summary TEXT NOT NULL,
            document TEXT,
            best_trajectory TEXT,
            n_episodes INTEGER NOT NULL DEFAULT 0,
            best_cost REAL,
            best_episode INTEGER
        );
        CREATE INDEX sessions_by_owner ON sessions (owner, created_at DESC);
        CREATE INDEX sessions_by_time ON sessions (created_at DESC);
        CREATE INDEX sessions_by_status ON sessions (status);
        CREATE TABLE episodes (
            session_id TEXT NOT NULL,
            idx INTEGER NOT NULL,
            cost REAL NOT NULL,
            gains TEXT NOT NULL,
            frame TEXT NOT NULL,
            PRIMARY KEY (session_id, idx)
        ) WITHOUT ROWID;
        CREATE TABLE results (
            id TEXT PRIMARY KEY,
            kind TEXT NOT NULL,
            owner TEXT NOT NULL,
            plant TEXT NOT NULL,
            created_at REAL NOT NULL,
            result TEXT NOT NULL
        );
        CREATE INDEX results_by_kind ON results (kind, created_at DESC);
        CREATE TABLE identities (id TEXT PRIMARY KEY, name TEXT NOT NULL, updated_at REAL NOT NULL);
    """)


def _setup_and_progress(conn: sqlite3.Connection) -> None:
    """Version 2: a session's setup written once, its progress per flush, no final copy.

    Version 1 rewrote the whole summary (request, Jacobian, plant...) after every flush and
    stored at the end a document repeating every episode. Now ``setup`` holds what never
    changes, ``progress`` the few fields that do (:data:`PROGRESS_KEYS`), and the document
    is assembled from them and the episodes table when read. An ended v1 session's
    document is the authority for its summary (it has the comparison); the episodes it
    lists are the rows of the episodes table, so nothing is lost by dropping it.
    """
    from pidlab.service.store.sessions import split_summary

    conn.execute("ALTER TABLE sessions ADD COLUMN setup TEXT NOT NULL DEFAULT '{}'")
    conn.execute("ALTER TABLE sessions ADD COLUMN progress TEXT NOT NULL DEFAULT '{}'")
    rows = conn.execute("SELECT id, summary, document FROM sessions").fetchall()
    for session_id, summary, document in rows:
        if document is not None:
            doc = loads(document)
            source = {k: v for k, v in doc.items() if k not in ("id", "status", "reason",
                                                               "episodes")}
        else:
            source = loads(summary)
        setup, progress = split_summary(source)
        conn.execute("UPDATE sessions SET setup = ?, progress = ? WHERE id = ?",
                     (dumps(setup).decode(), dumps(progress).decode(), session_id))
    conn.execute("ALTER TABLE sessions DROP COLUMN summary")
    conn.execute("ALTER TABLE sessions DROP COLUMN document")


def _result_sizes(conn: sqlite3.Connection) -> None:
    """Version 3: each saved result's size in bytes and an owner index, for quotas."""
    conn.execute("ALTER TABLE results ADD COLUMN bytes INTEGER NOT NULL DEFAULT 0")
    conn.execute("UPDATE results SET bytes = length(CAST(result AS BLOB))")
    conn.execute("CREATE INDEX results_by_owner ON results (owner)")


def _incremental_vacuum(conn: sqlite3.Connection) -> None:
    """Version 4: ``auto_vacuum = INCREMENTAL``, so deletes can give space back.

    Changing the mode of an existing file takes a ``VACUUM`` (outside any transaction);
    on an empty new database it is instant.
    """
    conn.execute("PRAGMA auto_vacuum = INCREMENTAL")
    conn.execute("VACUUM")


def _large_pages(conn: sqlite3.Connection) -> None:
    """Version 5: 16 KiB pages (SQLite's default is 4 KiB).

    An episode row carries its stream frame (about 16 kB), so with 4 KiB pages every row
    spills into a chain of overflow pages; committing a 52-episode session took several
    times longer than with 16 KiB pages (measured: ~10 ms against ~2 ms). The page size of
    a WAL database can only change outside WAL mode, hence the round trip.
    """
    conn.execute("PRAGMA journal_mode = DELETE")
    conn.execute("PRAGMA page_size = 16384")
    conn.execute("VACUUM")
    conn.execute("PRAGMA journal_mode = WAL")


def _grid_jobs(conn: sqlite3.Connection) -> None:
    """Version 6: finished sweep and robustness jobs (``store.grid``), so a restart keeps them."""
    _script(conn, """
        CREATE TABLE grid_jobs (
            id TEXT PRIMARY KEY,
            kind TEXT NOT NULL,
            owner TEXT NOT NULL,
            status TEXT NOT NULL,
            created_at REAL NOT NULL,
            updated_at REAL NOT NULL,
            document TEXT NOT NULL
        );
        CREATE INDEX grid_jobs_by_time ON grid_jobs (updated_at)
    """)


def _session_names(conn: sqlite3.Connection) -> None:
    """Version 7: a name the student gives a session (``PATCH /api/sessions/{id}``)."""
    conn.execute("ALTER TABLE sessions ADD COLUMN name TEXT")


def _episodes_with_rowid(conn: sqlite3.Connection) -> None:
    """Version 8: the episodes table as an ordinary (rowid) table, its key an index.

    Version 1 made it ``WITHOUT ROWID``, which keeps each whole row inside the key's
    B-tree; SQLite advises that only for rows under about a twentieth of a page, and an
    episode row carries its packed frame (7–36 kB). Committing a 52-episode catamaran
    session's rows took 1.86 ms, against 0.81 ms as a rowid table, and reading its
    episodes' costs and gains back 105 against 50 µs (the same rows, 16 KiB pages, in
    one run). The rows are copied unchanged; the old table's pages go to the free list,
    which :class:`~pidlab.service.store.db.Database` gives back to the file system after
    migrating, so a lab's database does not stay twice its size after the upgrade.
    """
    _script(conn, """
        CREATE TABLE episodes_v8 (
            session_id TEXT NOT NULL,
            idx INTEGER NOT NULL,
            cost REAL NOT NULL,
            gains TEXT NOT NULL,
            frame TEXT NOT NULL,
            PRIMARY KEY (session_id, idx)
        );
        INSERT INTO episodes_v8 (session_id, idx, cost, gains, frame)
            SELECT session_id, idx, cost, gains, frame FROM episodes ORDER BY session_id, idx;
        DROP TABLE episodes;
        ALTER TABLE episodes_v8 RENAME TO episodes
    """)


STEPS: tuple[Step, ...] = (
    Step(1, "initial schema", _initial),
    Step(2, "session setup and progress, no stored document", _setup_and_progress),
    Step(3, "saved result sizes", _result_sizes),
    Step(4, "incremental auto-vacuum", _incremental_vacuum, vacuum=True),
    Step(5, "16 KiB pages", _large_pages, vacuum=True),
    Step(6, "finished grid jobs", _grid_jobs),
    Step(7, "session names", _session_names),
    Step(8, "episodes in a rowid table", _episodes_with_rowid),
)
LATEST = STEPS[-1].version


def version(conn: sqlite3.Connection) -> int:
    """The database's ``user_version``: the last step applied (0 for a new file)."""
    return int(conn.execute("PRAGMA user_version").fetchone()[0])


def migrate(conn: sqlite3.Connection, steps: tuple[Step, ...] = STEPS) -> list[int]:
    """Apply the steps after the database's version, in order; return the ones applied.

    ``conn`` must be in autocommit mode (``isolation_level=None``).
    """
    current = version(conn)
    latest = steps[-1].version
    if current > latest:
        raise NewerDatabase(
            f"this database is at schema version {current}, newer than this pidlab knows "
            f"({latest}); upgrade pidlab or use another data directory"
        )
    applied = []
    for step in steps:
        if step.version <= current:
            continue
        if step.vacuum:
            step.apply(conn)  # VACUUM cannot run in a transaction; the step is idempotent
            conn.execute(f"PRAGMA user_version = {step.version}")
        else:
            conn.execute("BEGIN IMMEDIATE")
            try:
                step.apply(conn)
                conn.execute(f"PRAGMA user_version = {step.version}")
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")
        applied.append(step.version)
    return applied
