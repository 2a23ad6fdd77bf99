"""SQLite persistence: the connection and its migrations, and one repository per aggregate.

``Store(path)`` opens (and migrates) the database and offers ``sessions`` (sessions and
their episodes), ``results`` (saved probes and simulations, with quotas) and ``names``
(display names and the server secret).
"""

from __future__ import annotations

import secrets
from pathlib import Path

from pidlab.service.store.db import Database
from pidlab.service.store.grid import GridRepository
from pidlab.service.store.names import NameRepository
from pidlab.service.store.results import QuotaExceeded, ResultKind, ResultRepository, ResultSummary
from pidlab.service.store.sessions import (
    EpisodeRow,
    SessionRepository,
    SessionRow,
    SessionSummary,
)

__all__ = [
    "Database", "EpisodeRow", "QuotaExceeded", "ResultKind", "ResultSummary", "SessionRow",
    "SessionSummary", "Store", "new_id",
]

#: Default quotas on saved probes and simulations, per owner.
MAX_RESULTS_PER_OWNER = 200
MAX_RESULT_BYTES_PER_OWNER = 64_000_000


def new_id() -> str:
    """An unguessable id: 24 random bytes (192 bits), URL-safe."""
    return secrets.token_urlsafe(24)


class Store:
    """The database and its repositories."""

    def __init__(self, path: Path, *, max_results_per_owner: int = MAX_RESULTS_PER_OWNER,
                 max_result_bytes_per_owner: int = MAX_RESULT_BYTES_PER_OWNER) -> None:
        self.db = Database(path)
        self.path = self.db.path
        self.sessions = SessionRepository(self.db)
        self.results = ResultRepository(self.db, max_per_owner=max_results_per_owner,
                                        max_bytes_per_owner=max_result_bytes_per_owner)
        self.names = NameRepository(self.db)
        self.grid = GridRepository(self.db)  # finished sweeps and robustness studies

    def close(self) -> None:
        """Close every connection (idempotent)."""
        self.db.close()

    def integrity_check(self) -> str:
        return self.db.integrity_check()

    def secret(self) -> bytes:
        """The server's signing key (see :meth:`NameRepository.secret`)."""
        return self.names.secret()
