"""Finished sweep and robustness jobs: their final documents, so a restart keeps them.

A running job lives in memory (``pidlab.service.grid``); when it ends, its document is
written here once. ``GET``, export and delete fall back to this table for a job the server
no longer holds in memory. The newest :data:`MAX_KEPT` are kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pidlab.encoding import dumps, loads

if TYPE_CHECKING:
    from pidlab.service.store.db import Database

#: Finished grid jobs kept in the database (the oldest beyond are deleted).
MAX_KEPT = 1000


@dataclass(frozen=True)
class GridRow:
    id: str
    kind: str  # "sweep" | "robustness"
    owner: str
    status: str
    created_at: float
    updated_at: float
    document: dict[str, Any]


class GridRepository:
    """The ``grid_jobs`` table."""

    def __init__(self, db: Database, *, max_kept: int = MAX_KEPT) -> None:
        self._db = db
        self.max_kept = max_kept

    def save(self, job_id: str, *, kind: str, owner: str, status: str, created_at: float,
             updated_at: float, document: dict[str, Any]) -> None:
        text = dumps(document).decode()
        with self._db.write() as conn:
            conn.execute(
                "INSERT OR REPLACE INTO grid_jobs (id, kind, owner, status, created_at, "
                "updated_at, document) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (job_id, kind, owner, status, created_at, updated_at, text))
            conn.execute(
                "DELETE FROM grid_jobs WHERE id IN (SELECT id FROM grid_jobs ORDER BY "
                "updated_at DESC, id LIMIT -1 OFFSET ?)", (self.max_kept,))

    def get(self, job_id: str) -> GridRow | None:
        with self._db.read() as conn:
            row = conn.execute("SELECT * FROM grid_jobs WHERE id = ?", (job_id,)).fetchone()
        if row is None:
            return None
        return GridRow(row["id"], row["kind"], row["owner"], row["status"], row["created_at"],
                       row["updated_at"], loads(row["document"]))

    def delete(self, job_id: str) -> bool:
        with self._db.write() as conn:
            return conn.execute("DELETE FROM grid_jobs WHERE id = ?", (job_id,)).rowcount > 0
