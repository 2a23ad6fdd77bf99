"""Sessions and their episodes: one INSERT path for episodes, one UPDATE path for sessions."""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

from pidlab.core.status import SessionStatus
from pidlab.encoding import dumps, loads
from pidlab.service.store import frames as stored_frames

if TYPE_CHECKING:
    from pidlab.service.store.db import Database

#: The session-summary fields that change while a session runs (convergence: at its end,
#: when it measures its η boundary); the rest is its setup.
PROGRESS_KEYS = frozenset({"gains", "best_episode", "best_cost", "comparison", "convergence",
                           "diverged_episode"})

#: Frames read from the database per page when replaying a stream.
FRAME_PAGE = 64


def split_summary(summary: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(setup, progress) of a core session summary: written once, and per flush."""
    setup = {k: v for k, v in summary.items() if k not in PROGRESS_KEYS}
    progress = {k: v for k, v in summary.items() if k in PROGRESS_KEYS}
    return setup, progress


def progress_text(summary: dict[str, Any]) -> str:
    """The ``progress`` column's text for ``summary``: its :data:`PROGRESS_KEYS`, encoded
    (and checked finite). :meth:`SessionRepository.save` takes it as it is."""
    return _text({k: v for k, v in summary.items() if k in PROGRESS_KEYS})


def gradient_words(kind: Any, L: Any, horizon: Any) -> str | None:
    """The gradient a stored setup used, in a few words (the listing's ``gradient``)."""
    if kind == "impulse" and isinstance(L, int):
        return f"impulse, L = {L}"
    if kind != "jacobian" or not isinstance(horizon, str):
        return None
    hs = sorted({int(h) for row in loads(horizon) for h in row})
    if hs == [1]:
        return "one-step"
    return f"horizon h = {hs[0]}" if len(hs) == 1 else f"horizon h = {hs[0]}…{hs[-1]}"


#: Episode rows per ``INSERT`` statement (5 parameters each, under SQLite's oldest limit of
#: 999). ``executemany`` steps each row on its own, and Python's sqlite3 lets go of the GIL
#: around every step: with another thread running Python (the session's worker computing
#: its comparison), each step waited for the GIL again. A 52-row commit against a thread
#: busy in Python took 361 ms row by row and 22 ms as one statement (idle: 0.86 and 1.03 ms).
INSERT_ROWS = 150


@lru_cache(maxsize=INSERT_ROWS)
def _insert_episodes(n: int) -> str:
    """``INSERT`` of ``n`` episode rows in one statement."""
    return ("INSERT INTO episodes (session_id, idx, cost, gains, frame) VALUES "
            + ", ".join(["(?, ?, ?, ?, ?)"] * n))


def _text(obj: Any) -> str:
    return dumps(obj).decode()


def _plain(value: Any) -> Any:
    """Unpacked values as JSON would read them back: arrays as (nested) lists."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value.tolist() if hasattr(value, "tolist") else value


class _Unset:
    pass


UNSET: Any = _Unset()


@dataclass(frozen=True)
class EpisodeRow:
    """One finished episode as stored: cost, gains and the (decimated) stream frame,
    packed (:func:`pidlab.service.store.frames.pack`) or as JSON text."""

    index: int
    cost: float
    gains: dict[str, Any]
    frame: str | bytes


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
    as of the last write: the setup written at creation, updated by the last progress.
    """

    summary: dict[str, Any]


@dataclass(frozen=True)
class SessionListing(SessionSummary):
    """A listing row: the summary, the session's name and the settings that tell it apart."""

    name: str | None
    eta: float | None
    weights: dict[str, Any] | None
    jacobian_source: str | None  # "probe" (the server probed) or "given" (in the request)
    gradient: str | None  # "one-step", "horizon h = …" or "impulse, L = …" (gradient_words)


@dataclass(frozen=True)
class OwnerActivity:
    """One owner's sessions at a glance (the instructor's class view)."""

    owner: str
    sessions: int
    active: int
    best_cost: float | None
    last_activity: float
    newest: float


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


class SessionRepository:
    """The ``sessions`` and ``episodes`` tables."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def create(self, session_id: str, *, owner: str, plant: Any, created_at: float,
               summary: dict[str, Any]) -> None:
        """Insert a new ``queued`` session with its setup (written once, here)."""
        setup, progress = split_summary(summary)
        with self._db.write() as conn:
            conn.execute(
                "INSERT INTO sessions (id, owner, plant, status, reason, created_at, updated_at,"
                " setup, progress) VALUES (?, ?, ?, ?, NULL, ?, ?, ?, ?)",
                (session_id, owner, _text(plant), SessionStatus.QUEUED.value, created_at,
                 created_at, _text(setup), _text(progress)),
            )

    def save(
        self,
        session_id: str,
        *,
        updated_at: float,
        episodes: Sequence[EpisodeRow] = (),
        status: SessionStatus | str | None = None,
        reason: str | None = UNSET,
        progress: dict[str, Any] | str | None = None,
        best: tuple[int, float] | None = None,
        best_trajectory: Any | None = UNSET,
    ) -> None:
        """Append episodes and update whatever is given, in one transaction.

        The only write path of both tables after creation: flushes, status changes and
        the end of a session all come here. ``progress`` is the summary's changing part
        (:data:`PROGRESS_KEYS`); other summary keys are ignored (they are the setup). Given
        as text, it is :func:`progress_text`'s, written as it is.
        """
        sets = ["updated_at = ?"]
        args: list[Any] = [updated_at]
        if episodes:
            sets.append("n_episodes = n_episodes + ?")
            args.append(len(episodes))
        if status is not None:
            sets.append("status = ?")
            args.append(str(status))
        if reason is not UNSET:
            sets.append("reason = ?")
            args.append(reason)
        if progress is not None:
            sets.append("progress = ?")
            args.append(progress if isinstance(progress, str) else progress_text(progress))
        if best is not None:
            sets += ["best_episode = ?", "best_cost = ?"]
            args += [best[0], best[1]]
        if best_trajectory is not UNSET:
            sets.append("best_trajectory = ?")
            # packed like a frame: a catamaran session's full-resolution run is 60 kB in
            # 34 µs, against 137 kB of JSON in 0.45 ms on the way to the session's end
            args.append(None if best_trajectory is None else stored_frames.pack(best_trajectory))
        values = [v for e in episodes for v in (session_id, e.index, e.cost, _text(e.gains), e.frame)]
        with self._db.write() as conn:
            for start in range(0, len(episodes), INSERT_ROWS):
                chunk = values[5 * start:5 * (start + INSERT_ROWS)]
                conn.execute(_insert_episodes(len(chunk) // 5), chunk)
            conn.execute(f"UPDATE sessions SET {', '.join(sets)} WHERE id = ?",
                         (*args, session_id))

    def recover_interrupted(self, *, now: float, running_reason: str, queued_reason: str) -> int:
        """Mark sessions left ``running``/``queued`` by a dead server as ``failed``."""
        n = 0
        with self._db.write() as conn:
            for status, reason in ((SessionStatus.RUNNING, running_reason),
                                   (SessionStatus.QUEUED, queued_reason)):
                n += conn.execute(
                    "UPDATE sessions SET status = ?, reason = ?, updated_at = ? WHERE status = ?",
                    (SessionStatus.FAILED.value, reason, now, status.value),
                ).rowcount
        return n

    def get(self, session_id: str) -> SessionRow | None:
        """The stored session, or ``None``."""
        with self._db.read() as conn:
            row = conn.execute(
                f"SELECT {_SUMMARY_COLUMNS}, setup, progress FROM sessions WHERE id = ?",
                (session_id,),
            ).fetchone()
        if row is None:
            return None
        return SessionRow(**_summary(row).__dict__,
                          summary={**loads(row["setup"]), **loads(row["progress"])})

    def head(self, session_id: str) -> SessionSummary | None:
        """The session's small columns only (no summary, no episodes), or ``None``."""
        with self._db.read() as conn:
            row = conn.execute(f"SELECT {_SUMMARY_COLUMNS} FROM sessions WHERE id = ?",
                               (session_id,)).fetchone()
        return None if row is None else _summary(row)

    def owner(self, session_id: str) -> str | None:
        """Who owns the session, or ``None`` if there is no such session."""
        with self._db.read() as conn:
            row = conn.execute("SELECT owner FROM sessions WHERE id = ?", (session_id,)).fetchone()
        return None if row is None else str(row["owner"])

    def best_trajectory(self, session_id: str) -> Any | None:
        """The best episode's full trajectory, stored when the session ended."""
        with self._db.read() as conn:
            row = conn.execute(
                "SELECT best_trajectory FROM sessions WHERE id = ?", (session_id,)
            ).fetchone()
        if row is None or row["best_trajectory"] is None:
            return None
        stored = row["best_trajectory"]
        if isinstance(stored, str):  # stored as JSON text by earlier versions
            return loads(stored)
        return _plain(stored_frames.unpack(stored))

    def episodes(self, session_id: str) -> list[dict[str, Any]]:
        """The stored episodes as ``{"index", "cost", "gains"}``, in order."""
        with self._db.read() as conn:
            rows = conn.execute(
                "SELECT idx, cost, gains FROM episodes WHERE session_id = ? ORDER BY idx",
                (session_id,),
            ).fetchall()
        return [{"index": r["idx"], "cost": r["cost"], "gains": loads(r["gains"])} for r in rows]

    def frames(self, session_id: str, limit: int = -1, *, after: int = 0) -> list[str]:
        """Stored stream frames (JSON text) of episodes with index > ``after``, in order."""
        with self._db.read() as conn:
            rows = conn.execute(
                "SELECT frame FROM episodes WHERE session_id = ? AND idx > ? ORDER BY idx"
                " LIMIT ?", (session_id, after, limit),
            ).fetchall()
        return [stored_frames.text(r["frame"]) for r in rows]

    def frame_pages(self, session_id: str, *, count: int,
                    page: int = FRAME_PAGE) -> Iterator[list[tuple[int, str]]]:
        """The first ``count`` frames (all if negative) as pages of (index, frame).

        Each page is one short query (keyset pagination on the primary key), so a reader
        of a long session holds at most one page in memory and no read transaction stays
        open between pages.
        """
        after, left = 0, count
        while left != 0:
            size = page if left < 0 else min(page, left)
            with self._db.read() as conn:
                rows = conn.execute(
                    "SELECT idx, frame FROM episodes WHERE session_id = ? AND idx > ?"
                    " ORDER BY idx LIMIT ?", (session_id, after, size),
                ).fetchall()
            if not rows:
                return
            yield [(int(r["idx"]), stored_frames.text(r["frame"])) for r in rows]
            after = int(rows[-1]["idx"])
            left = left - len(rows) if left > 0 else left

    def recent(self, *, owner: str | None, limit: int) -> list[SessionSummary]:
        """Sessions newest first; only ``owner``'s unless ``owner`` is ``None``."""
        where, args = ("WHERE owner = ?", [owner]) if owner is not None else ("", [])
        with self._db.read() as conn:
            rows = conn.execute(
                f"SELECT {_SUMMARY_COLUMNS} FROM sessions {where}"
                " ORDER BY created_at DESC, rowid DESC LIMIT ?",
                (*args, limit),
            ).fetchall()
        return [_summary(r) for r in rows]

    # -- a class's view of its sessions: names, settings, one row per owner --------------

    def rename(self, session_id: str, name: str | None) -> bool:
        """Set (``None``: clear) a session's name; ``False`` if there is no such session."""
        with self._db.write() as conn:
            return conn.execute("UPDATE sessions SET name = ? WHERE id = ?",
                                (name, session_id)).rowcount > 0

    def name(self, session_id: str) -> str | None:
        """The session's name, or ``None`` (no name, or no session)."""
        with self._db.read() as conn:
            row = conn.execute("SELECT name FROM sessions WHERE id = ?", (session_id,)).fetchone()
        return None if row is None or row["name"] is None else str(row["name"])

    def listing(self, *, owner: str | None, limit: int) -> list[SessionListing]:
        """:meth:`recent` plus the name and the settings a student tells sessions apart by.

        The settings come out of the stored setup with SQLite's JSON functions, so no
        setup document is parsed in Python.
        """
        where, args = ("WHERE owner = ?", [owner]) if owner is not None else ("", [])
        with self._db.read() as conn:
            rows = conn.execute(
                f"SELECT {_SUMMARY_COLUMNS}, name,"
                " json_extract(setup, '$.request.eta') AS eta,"
                " json_extract(setup, '$.request.weights') AS weights,"
                " json_type(setup, '$.request.jacobian') AS jacobian_type,"
                " json_extract(setup, '$.gradient.type') AS gradient_type,"
                " json_extract(setup, '$.gradient.L') AS gradient_L,"
                " json_extract(setup, '$.gradient.horizon') AS gradient_horizon"
                f" FROM sessions {where} ORDER BY created_at DESC, rowid DESC LIMIT ?",
                (*args, limit),
            ).fetchall()
        out = []
        for r in rows:
            weights = r["weights"]
            out.append(SessionListing(
                **_summary(r).__dict__,
                name=r["name"],
                eta=r["eta"] if isinstance(r["eta"], (int, float)) else None,
                weights=loads(weights) if isinstance(weights, str) else None,
                jacobian_source=("given" if r["jacobian_type"] == "array"
                                 else "probe" if r["jacobian_type"] == "text" else None),
                gradient=gradient_words(r["gradient_type"], r["gradient_L"],
                                        r["gradient_horizon"]),
            ))
        return out

    def by_owner(self) -> list[OwnerActivity]:
        """One row per owner with sessions: how many, how many active, best cost, last activity."""
        with self._db.read() as conn:
            rows = conn.execute(
                "SELECT owner, COUNT(*) AS n, MIN(best_cost) AS best,"
                " MAX(updated_at) AS last, MAX(created_at) AS newest,"
                " SUM(status IN (?, ?)) AS active FROM sessions GROUP BY owner",
                (SessionStatus.QUEUED.value, SessionStatus.RUNNING.value),
            ).fetchall()
        return [OwnerActivity(owner=str(r["owner"]), sessions=int(r["n"]),
                              active=int(r["active"] or 0), best_cost=r["best"],
                              last_activity=float(r["last"]), newest=float(r["newest"]))
                for r in rows]

    def ids_of(self, owners: Sequence[str]) -> list[str]:
        """Every session id of these owners."""
        ids: list[str] = []
        unique = sorted(set(owners))
        with self._db.read() as conn:
            for start in range(0, len(unique), 500):
                chunk = unique[start : start + 500]
                marks = ",".join("?" * len(chunk))
                ids += [str(r["id"]) for r in conn.execute(
                    f"SELECT id FROM sessions WHERE owner IN ({marks})", chunk)]
        return ids

    def all_ids(self) -> list[str]:
        """Every session id."""
        with self._db.read() as conn:
            return [str(r["id"]) for r in conn.execute("SELECT id FROM sessions")]

    def delete(self, session_id: str) -> bool:
        """Delete a session and its episodes; ``False`` if it did not exist."""
        with self._db.write() as conn:
            conn.execute("DELETE FROM episodes WHERE session_id = ?", (session_id,))
            return conn.execute("DELETE FROM sessions WHERE id = ?", (session_id,)).rowcount > 0
