"""Saved probes and simulations, with a quota per owner (count and bytes)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from pidlab.encoding import dumps, loads

if TYPE_CHECKING:
    from pidlab.service.store.db import Database

ResultKind = Literal["probe", "simulation"]


class QuotaExceeded(Exception):
    """Saving would pass a per-owner quota: the API answers ``status`` with this sentence.

    429 when the number of saved results is at its limit (deleting some frees room),
    413 when the result itself, or the owner's saved bytes with it, are too large.
    """

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


@dataclass(frozen=True)
class ResultSummary:
    """A saved probe or simulation, without its (possibly large) result."""

    id: str
    kind: str
    owner: str
    plant: Any
    created_at: float


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


class ResultRepository:
    """The ``results`` table."""

    def __init__(self, db: Database, *, max_per_owner: int, max_bytes_per_owner: int) -> None:
        self._db = db
        self.max_per_owner = max_per_owner
        self.max_bytes_per_owner = max_bytes_per_owner

    def save(self, kind: ResultKind, result_id: str, *, owner: str, plant: Any,
             created_at: float, result: dict[str, Any]) -> None:
        """Keep a result, or raise :class:`QuotaExceeded` (checked in the same transaction)."""
        text = dumps(result)
        size = len(text)
        if size > self.max_bytes_per_owner:
            raise QuotaExceeded(413, f"this {kind} is {_mb(size)}, more than the "
                                f"{_mb(self.max_bytes_per_owner)} one person may save; run it "
                                "without save, or with a shorter duration")
        with self._db.write() as conn:
            count, used = conn.execute(
                "SELECT COUNT(*), COALESCE(SUM(bytes), 0) FROM results WHERE owner = ?", (owner,)
            ).fetchone()
            if count >= self.max_per_owner:
                raise QuotaExceeded(429, f"you have {count} saved probes and simulations, the "
                                    f"most one person may keep ({self.max_per_owner}); delete "
                                    "some to save more")
            if used + size > self.max_bytes_per_owner:
                raise QuotaExceeded(413, f"your saved probes and simulations take {_mb(used)}; "
                                    f"this {kind} ({_mb(size)}) would pass the "
                                    f"{_mb(self.max_bytes_per_owner)} one person may keep; "
                                    "delete some to save more")
            conn.execute(
                "INSERT INTO results (id, kind, owner, plant, created_at, result, bytes)"
                " VALUES (?, ?, ?, ?, ?, ?, ?)",
                (result_id, kind, owner, dumps(plant).decode(), created_at, text.decode(), size),
            )

    def get(self, kind: ResultKind, result_id: str) -> tuple[ResultSummary, str] | None:
        """A saved result's summary and its JSON text, or ``None``."""
        with self._db.read() as conn:
            row = conn.execute(
                "SELECT id, kind, owner, plant, created_at, result FROM results"
                " WHERE id = ? AND kind = ?",
                (result_id, kind),
            ).fetchone()
        if row is None:
            return None
        return _summary(row), str(row["result"])

    def owner(self, kind: ResultKind, result_id: str) -> str | None:
        """Who saved it, or ``None`` if there is no such result (without reading it)."""
        with self._db.read() as conn:
            row = conn.execute("SELECT owner FROM results WHERE id = ? AND kind = ?",
                               (result_id, kind)).fetchone()
        return None if row is None else str(row["owner"])

    def recent(self, kind: ResultKind, *, owner: str | None, limit: int) -> list[ResultSummary]:
        """Saved results of one kind, newest first."""
        where = "WHERE kind = ?" + (" AND owner = ?" if owner is not None else "")
        args = [kind] + ([owner] if owner is not None else [])
        with self._db.read() as conn:
            rows = conn.execute(
                f"SELECT id, kind, owner, plant, created_at FROM results {where}"
                " ORDER BY created_at DESC, rowid DESC LIMIT ?",
                (*args, limit),
            ).fetchall()
        return [_summary(r) for r in rows]

    def usage(self, owner: str) -> tuple[int, int]:
        """(count, bytes) of what ``owner`` has saved."""
        with self._db.read() as conn:
            count, used = conn.execute(
                "SELECT COUNT(*), COALESCE(SUM(bytes), 0) FROM results WHERE owner = ?", (owner,)
            ).fetchone()
        return int(count), int(used)

    def delete(self, kind: ResultKind, result_id: str) -> bool:
        """Delete a saved result; ``False`` if it did not exist."""
        with self._db.write() as conn:
            n = conn.execute("DELETE FROM results WHERE id = ? AND kind = ?",
                             (result_id, kind)).rowcount
        return n > 0


def _summary(row: Any) -> ResultSummary:
    return ResultSummary(id=row["id"], kind=row["kind"], owner=row["owner"],
                         plant=loads(row["plant"]), created_at=row["created_at"])
