"""The server's secret and the display names people chose (``meta`` and ``identities``)."""

from __future__ import annotations

import secrets
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pidlab.service.store.db import Database


class NameRepository:
    """Display names by identity, and the signing key kept across restarts."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def secret(self) -> bytes:
        """The server's signing key, created on first use and kept across restarts."""
        with self._db.read() as conn:
            row = conn.execute("SELECT value FROM meta WHERE key = 'secret'").fetchone()
        if row is not None:
            return bytes(row["value"])
        with self._db.write() as conn:
            conn.execute(
                "INSERT OR IGNORE INTO meta (key, value) VALUES ('secret', ?)",
                (secrets.token_bytes(32),),
            )
            row = conn.execute("SELECT value FROM meta WHERE key = 'secret'").fetchone()
        return bytes(row["value"])

    def get(self, identity: str) -> str | None:
        """The name an identity chose, or ``None``."""
        with self._db.read() as conn:
            row = conn.execute("SELECT name FROM identities WHERE id = ?", (identity,)).fetchone()
        return None if row is None else str(row["name"])

    def many(self, identities: Sequence[str]) -> dict[str, str]:
        """Names of several identities at once (those without a name are left out)."""
        unique = sorted(set(identities))
        names: dict[str, str] = {}
        with self._db.read() as conn:
            for start in range(0, len(unique), 500):
                chunk = unique[start : start + 500]
                marks = ",".join("?" * len(chunk))
                for r in conn.execute(
                    f"SELECT id, name FROM identities WHERE id IN ({marks})", chunk
                ):
                    names[str(r["id"])] = str(r["name"])
        return names

    def claim(self, identity: str, name: str, key: Callable[[str], str], *, now: float) -> bool:
        """Set ``identity``'s name unless another identity's has the same ``key``; ``False`` then.

        Checked and written in one transaction, so two people cannot take one name at once.
        """
        wanted = key(name)
        with self._db.write() as conn:
            for row in conn.execute("SELECT name FROM identities WHERE id != ?", (identity,)):
                if key(str(row["name"])) == wanted:
                    return False
            conn.execute(
                "INSERT INTO identities (id, name, updated_at) VALUES (?, ?, ?)"
                " ON CONFLICT (id) DO UPDATE SET name = excluded.name,"
                " updated_at = excluded.updated_at",
                (identity, name, now),
            )
        return True

    def set(self, identity: str, name: str | None, *, now: float) -> None:
        """Set (or with ``None`` clear) an identity's display name."""
        with self._db.write() as conn:
            if name is None:
                conn.execute("DELETE FROM identities WHERE id = ?", (identity,))
            else:
                conn.execute(
                    "INSERT INTO identities (id, name, updated_at) VALUES (?, ?, ?)"
                    " ON CONFLICT (id) DO UPDATE SET name = excluded.name,"
                    " updated_at = excluded.updated_at",
                    (identity, name, now),
                )

    def everyone(self) -> list[tuple[str, str, float]]:
        """Every named identity as (id, name, when the name was set)."""
        with self._db.read() as conn:
            return [(str(r["id"]), str(r["name"]), float(r["updated_at"]))
                    for r in conn.execute("SELECT id, name, updated_at FROM identities")]

    def clear(self, identities: Sequence[str] | None = None) -> int:
        """Forget the names of ``identities`` (``None``: everyone's); how many were set."""
        with self._db.write() as conn:
            if identities is None:
                return int(conn.execute("DELETE FROM identities").rowcount)
            n = 0
            unique = sorted(set(identities))
            for start in range(0, len(unique), 500):
                chunk = unique[start : start + 500]
                marks = ",".join("?" * len(chunk))
                n += conn.execute(f"DELETE FROM identities WHERE id IN ({marks})", chunk).rowcount
            return n
