"""SQLite store: sessions, their episodes, saved probes/simulations and display names."""

from __future__ import annotations

import queue
import secrets
import sqlite3
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pidlab.encoding import dumps, loads

ResultKind = Literal["probe", "simulation"]

_SCHEMA_VERSION = 1
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value BLOB NOT NULL
);
CREATE TABLE IF NOT EXISTS sessions (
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
CREATE INDEX IF NOT EXISTS sessions_by_owner ON sessions (owner, created_at DESC);
CREATE INDEX IF NOT EXISTS sessions_by_time ON sessions (created_at DESC);
CREATE INDEX IF NOT EXISTS sessions_by_status ON sessions (status);
CREATE TABLE IF NOT EXISTS episodes (
    session_id TEXT NOT NULL,
    idx INTEGER NOT NULL,
    cost REAL NOT NULL,
    gains TEXT NOT NULL,
    frame TEXT NOT NULL,
    PRIMARY KEY (session_id, idx)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS results (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    owner TEXT NOT NULL,
    plant TEXT NOT NULL,
    created_at REAL NOT NULL,
    result TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS results_by_kind ON results (kind, created_at DESC);
CREATE TABLE IF NOT EXISTS identities (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    updated_at REAL NOT NULL
);
"""

def new_id() -> str:
    """An unguessable id: 24 random bytes (192 bits), URL-safe."""
    return secrets.token_urlsafe(24)


def _text(obj: Any) -> str:
    return dumps(obj).decode()


@dataclass(frozen=True)
class EpisodeRow:
    """One finished episode as stored: cost, gains and the (decimated) stream frame."""

    index: int
    cost: float
    gains: dict[str, Any]
    frame: str


@dataclass(frozen=True)
class SessionSummary:
    """The small columns of a session, enough for a listing."""

    id: str
    owner: str
    plant: Any
    status: str
    reason: str | None
    created_at: float
    updated_at: float
    n_episodes: int
    best_cost: float | None
    best_episode: int | None


@dataclass(frozen=True)
class SessionRow(SessionSummary):
    """Everything stored about a session except its episodes.

    ``summary`` is the core's session summary (request, convergence, best gains...)
    as of the last write; ``document`` the final session document once it ended.
    """

    summary: dict[str, Any]
    document: dict[str, Any] | None


@dataclass(frozen=True)
class ResultSummary:
    """A saved probe or simulation, without its (possibly large) result."""

    id: str
    kind: str
    owner: str
    plant: Any
    created_at: float


_SUMMARY_COLUMNS = (
    "id, owner, plant, status, reason, created_at, updated_at, n_episodes, best_cost, best_episode"
)


def _summary(row: sqlite3.Row) -> SessionSummary:
    return SessionSummary(
        id=row["id"],
        owner=row["owner"],
        plant=loads(row["plant"]),
        status=row["status"],
        reason=row["reason"],
        created_at=row["created_at"],
        updated_at=row["updated_at"],
        n_episodes=row["n_episodes"],
        best_cost=row["best_cost"],
        best_episode=row["best_episode"],
    )


class Store:
    """All persistence, in one SQLite file in WAL mode.

    Every write goes through one connection under one lock, so writers never
    contend with each other ("database is locked" cannot happen inside one
    process); readers borrow connections from a small pool and, thanks to WAL,
    never block the writer. ``synchronous=NORMAL`` in WAL mode: every commit
    survives a crash or kill -9 of the server (the WAL is written before the
    commit returns); only a power cut or kernel crash can lose the last
    commits, never corrupt the database. That saves an fsync per commit, which
    is a sizeable part of a short session.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._closed = False
        self._readers: queue.SimpleQueue[sqlite3.Connection] = queue.SimpleQueue()
        self._all_readers: list[sqlite3.Connection] = []
        self._readers_lock = threading.Lock()
        self._writer = self._connect()
        self._writer.execute("PRAGMA journal_mode=WAL")
        with self._lock:
            self._writer.executescript(_SCHEMA)
            self._writer.execute(f"PRAGMA user_version={_SCHEMA_VERSION}")

    # -- connections -------------------------------------------------------
    def _connect(self, *, read_only: bool = False) -> sqlite3.Connection:
        conn = sqlite3.connect(
            self.path, timeout=30.0, isolation_level=None, check_same_thread=False
        )
        conn.row_factory = sqlite3.Row
        conn.execute("PRAGMA busy_timeout=30000")
        conn.execute("PRAGMA synchronous=NORMAL")
        if read_only:
            conn.execute("PRAGMA query_only=1")
        return conn

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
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
    def _read(self) -> Iterator[sqlite3.Connection]:
        try:
            conn = self._readers.get_nowait()
        except queue.Empty:
            conn = self._connect(read_only=True)
            with self._readers_lock:
                self._all_readers.append(conn)
        try:
            yield conn
        finally:
            if self._closed:
                conn.close()
            else:
                self._readers.put(conn)

    def close(self) -> None:
        """Close every connection (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.close()
        with self._readers_lock:
            for conn in self._all_readers:
                conn.close()
            self._all_readers.clear()

    def integrity_check(self) -> str:
        """``PRAGMA integrity_check``: ``"ok"`` for a sound database."""
        with self._read() as conn:
            return str(conn.execute("PRAGMA integrity_check").fetchone()[0])

    # -- server secret -----------------------------------------------------
    def secret(self) -> bytes:
        """The server's signing key, created on first use and kept across restarts."""
        with self._read() as conn:
            row = conn.execute("SELECT value FROM meta WHERE key = 'secret'").fetchone()
        if row is not None:
            return bytes(row["value"])
        with self._write() as conn:
            conn.execute(
                "INSERT OR IGNORE INTO meta (key, value) VALUES ('secret', ?)",
                (secrets.token_bytes(32),),
            )
            row = conn.execute("SELECT value FROM meta WHERE key = 'secret'").fetchone()
        return bytes(row["value"])

    # -- sessions ----------------------------------------------------------
    def create_session(
        self,
        session_id: str,
        *,
        owner: str,
        plant: Any,
        created_at: float,
        summary: dict[str, Any],
    ) -> None:
        """Insert a new session as ``queued``."""
        with self._write() as conn:
            conn.execute(
                "INSERT INTO sessions (id, owner, plant, status, reason, created_at, updated_at,"
                " summary) VALUES (?, ?, ?, 'queued', NULL, ?, ?, ?)",
                (session_id, owner, _text(plant), created_at, created_at, _text(summary)),
            )

    def record_progress(
        self,
        session_id: str,
        *,
        updated_at: float,
        episodes: Sequence[EpisodeRow] = (),
        status: str | None = None,
        summary: dict[str, Any] | None = None,
        best: tuple[int, float] | None = None,
    ) -> None:
        """Append episodes, update the summary and/or change the status, in one transaction."""
        with self._write() as conn:
            if episodes:
                conn.executemany(
                    "INSERT OR REPLACE INTO episodes (session_id, idx, cost, gains, frame)"
                    " VALUES (?, ?, ?, ?, ?)",
                    [(session_id, e.index, e.cost, _text(e.gains), e.frame) for e in episodes],
                )
            sets = [
                "updated_at = ?",
                "n_episodes = (SELECT COUNT(*) FROM episodes WHERE session_id = ?)",
            ]
            args: list[Any] = [updated_at, session_id]
            if status is not None:
                sets.append("status = ?")
                args.append(status)
            if summary is not None:
                sets.append("summary = ?")
                args.append(_text(summary))
            if best is not None:
                sets += ["best_episode = ?", "best_cost = ?"]
                args += [best[0], best[1]]
            conn.execute(f"UPDATE sessions SET {', '.join(sets)} WHERE id = ?", (*args, session_id))

    def finish_session(
        self,
        session_id: str,
        *,
        status: str,
        reason: str | None,
        updated_at: float,
        episodes: Sequence[EpisodeRow],
        document: dict[str, Any] | None,
        best_trajectory: Any | None,
        summary: dict[str, Any],
        best: tuple[int, float] | None,
    ) -> None:
        """Store the last episodes and the final document, and end the session, atomically."""
        doc_text = _text(document) if document is not None else None
        traj_text = _text(best_trajectory) if best_trajectory is not None else None
        with self._write() as conn:
            if episodes:
                conn.executemany(
                    "INSERT OR REPLACE INTO episodes (session_id, idx, cost, gains, frame)"
                    " VALUES (?, ?, ?, ?, ?)",
                    [(session_id, e.index, e.cost, _text(e.gains), e.frame) for e in episodes],
                )
            sets = (
                "status = ?, reason = ?, updated_at = ?, document = ?, best_trajectory = ?,"
                " summary = ?, n_episodes = (SELECT COUNT(*) FROM episodes WHERE session_id = ?)"
            )
            args: list[Any] = [
                status, reason, updated_at, doc_text, traj_text, _text(summary), session_id
            ]
            if best is not None:
                sets += ", best_episode = ?, best_cost = ?"
                args += [best[0], best[1]]
            conn.execute(f"UPDATE sessions SET {sets} WHERE id = ?", (*args, session_id))

    def recover_interrupted(self, *, now: float, running_reason: str, queued_reason: str) -> int:
        """Mark sessions left ``running``/``queued`` by a dead server as ``failed``."""
        with self._write() as conn:
            n = conn.execute(
                "UPDATE sessions SET status = 'failed', reason = ?, updated_at = ?"
                " WHERE status = 'running'",
                (running_reason, now),
            ).rowcount
            n += conn.execute(
                "UPDATE sessions SET status = 'failed', reason = ?, updated_at = ?"
                " WHERE status = 'queued'",
                (queued_reason, now),
            ).rowcount
        return n

    def get_session(self, session_id: str) -> SessionRow | None:
        """The stored session, or ``None``."""
        with self._read() as conn:
            row = conn.execute(
                f"SELECT {_SUMMARY_COLUMNS}, summary, document FROM sessions WHERE id = ?",
                (session_id,),
            ).fetchone()
        if row is None:
            return None
        s = _summary(row)
        return SessionRow(
            **s.__dict__,
            summary=loads(row["summary"]),
            document=loads(row["document"]) if row["document"] is not None else None,
        )

    def session_owner(self, session_id: str) -> str | None:
        """Who owns the session, or ``None`` if there is no such session."""
        with self._read() as conn:
            row = conn.execute("SELECT owner FROM sessions WHERE id = ?", (session_id,)).fetchone()
        return None if row is None else str(row["owner"])

    def best_trajectory(self, session_id: str) -> Any | None:
        """The best episode's full trajectory, stored when the session ended."""
        with self._read() as conn:
            row = conn.execute(
                "SELECT best_trajectory FROM sessions WHERE id = ?", (session_id,)
            ).fetchone()
        if row is None or row["best_trajectory"] is None:
            return None
        return loads(row["best_trajectory"])

    def episodes(self, session_id: str) -> list[dict[str, Any]]:
        """The stored episodes as ``{"index", "cost", "gains"}``, in order."""
        with self._read() as conn:
            rows = conn.execute(
                "SELECT idx, cost, gains FROM episodes WHERE session_id = ? ORDER BY idx",
                (session_id,),
            ).fetchall()
        return [{"index": r["idx"], "cost": r["cost"], "gains": loads(r["gains"])} for r in rows]

    def frames(self, session_id: str, limit: int = -1) -> list[str]:
        """The stored stream frames (JSON text), in episode order (the first ``limit``)."""
        with self._read() as conn:
            rows = conn.execute(
                "SELECT frame FROM episodes WHERE session_id = ? ORDER BY idx LIMIT ?",
                (session_id, limit),
            ).fetchall()
        return [str(r["frame"]) for r in rows]

    def list_sessions(self, *, owner: str | None, limit: int) -> list[SessionSummary]:
        """Sessions newest first; only ``owner``'s unless ``owner`` is ``None``."""
        where, args = ("WHERE owner = ?", [owner]) if owner is not None else ("", [])
        with self._read() as conn:
            rows = conn.execute(
                f"SELECT {_SUMMARY_COLUMNS} FROM sessions {where}"
                " ORDER BY created_at DESC, rowid DESC LIMIT ?",
                (*args, limit),
            ).fetchall()
        return [_summary(r) for r in rows]

    def delete_session(self, session_id: str) -> bool:
        """Delete a session and its episodes; ``False`` if it did not exist."""
        with self._write() as conn:
            conn.execute("DELETE FROM episodes WHERE session_id = ?", (session_id,))
            return conn.execute("DELETE FROM sessions WHERE id = ?", (session_id,)).rowcount > 0

    # -- saved probes and simulations --------------------------------------
    def save_result(
        self,
        kind: ResultKind,
        result_id: str,
        *,
        owner: str,
        plant: Any,
        created_at: float,
        result: dict[str, Any],
    ) -> None:
        """Keep a probe or simulation result."""
        with self._write() as conn:
            conn.execute(
                "INSERT INTO results (id, kind, owner, plant, created_at, result)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (result_id, kind, owner, _text(plant), created_at, _text(result)),
            )

    def get_result(self, kind: ResultKind, result_id: str) -> tuple[ResultSummary, str] | None:
        """A saved result's summary and its JSON text, or ``None``."""
        with self._read() as conn:
            row = conn.execute(
                "SELECT id, kind, owner, plant, created_at, result FROM results"
                " WHERE id = ? AND kind = ?",
                (result_id, kind),
            ).fetchone()
        if row is None:
            return None
        summary = ResultSummary(
            id=row["id"],
            kind=row["kind"],
            owner=row["owner"],
            plant=loads(row["plant"]),
            created_at=row["created_at"],
        )
        return summary, str(row["result"])

    def list_results(
        self, kind: ResultKind, *, owner: str | None, limit: int
    ) -> list[ResultSummary]:
        """Saved results of one kind, newest first."""
        where = "WHERE kind = ?" + (" AND owner = ?" if owner is not None else "")
        args = [kind] + ([owner] if owner is not None else [])
        with self._read() as conn:
            rows = conn.execute(
                f"SELECT id, kind, owner, plant, created_at FROM results {where}"
                " ORDER BY created_at DESC, rowid DESC LIMIT ?",
                (*args, limit),
            ).fetchall()
        return [
            ResultSummary(
                id=r["id"], kind=r["kind"], owner=r["owner"], plant=loads(r["plant"]),
                created_at=r["created_at"],
            )
            for r in rows
        ]

    def delete_result(self, kind: ResultKind, result_id: str) -> bool:
        """Delete a saved result; ``False`` if it did not exist."""
        with self._write() as conn:
            return (
                conn.execute(
                    "DELETE FROM results WHERE id = ? AND kind = ?", (result_id, kind)
                ).rowcount
                > 0
            )

    # -- display names -----------------------------------------------------
    def display_name(self, identity: str) -> str | None:
        """The name an identity chose, or ``None``."""
        with self._read() as conn:
            row = conn.execute("SELECT name FROM identities WHERE id = ?", (identity,)).fetchone()
        return None if row is None else str(row["name"])

    def display_names(self, identities: Sequence[str]) -> dict[str, str]:
        """Names of several identities at once (those without a name are left out)."""
        unique = sorted(set(identities))
        if not unique:
            return {}
        names: dict[str, str] = {}
        with self._read() as conn:
            for start in range(0, len(unique), 500):
                chunk = unique[start : start + 500]
                marks = ",".join("?" * len(chunk))
                for r in conn.execute(
                    f"SELECT id, name FROM identities WHERE id IN ({marks})", chunk
                ):
                    names[str(r["id"])] = str(r["name"])
        return names

    def set_display_name(self, identity: str, name: str | None, *, now: float) -> None:
        """Set (or with ``None`` clear) an identity's display name."""
        with self._write() as conn:
            if name is None:
                conn.execute("DELETE FROM identities WHERE id = ?", (identity,))
            else:
                conn.execute(
                    "INSERT INTO identities (id, name, updated_at) VALUES (?, ?, ?)"
                    " ON CONFLICT (id) DO UPDATE SET name = excluded.name,"
                    " updated_at = excluded.updated_at",
                    (identity, name, now),
                )
