"""Learning sessions off the event loop: a bounded worker pool, a queue, stop, delete, shutdown."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from pidlab.core import jobs
from pidlab.encoding import dumps
from pidlab.service.hub import Hub
from pidlab.service.limits import LimitExceeded
from pidlab.service.settings import Settings
from pidlab.service.store import EpisodeRow, SessionRow, Store, new_id

log = logging.getLogger("pidlab.sessions")

#: Buffered episodes are committed at least this often (and at every status change).
FLUSH_SECONDS = 0.5
FLUSH_EPISODES = 200

REASON_DIED_RUNNING = (
    "the server stopped while this session was running; its episodes so far are kept"
)
REASON_DIED_QUEUED = "the server stopped before this session started"
REASON_SHUTDOWN_RUNNING = "the server shut down while this session was running; its episodes so " \
    "far are kept"
REASON_SHUTDOWN_QUEUED = "the server shut down before this session started"
REASON_STOPPED_QUEUED = "stopped by the user before it started"
REASON_DELETED = "the session was deleted"
REASON_UNSTORABLE = "the session's results held a number that is not finite; its episodes are kept"


class SessionRunLike(Protocol):
    """What the manager needs of :func:`pidlab.core.jobs.prepare_session`'s result."""

    request: dict[str, Any]

    def __iter__(self) -> Any: ...
    def stop(self) -> None: ...
    @property
    def status(self) -> str: ...
    @property
    def reason(self) -> str | None: ...
    def summary(self) -> dict[str, Any]: ...
    def outcome(self) -> dict[str, Any]: ...
    def best_trajectory(self) -> dict[str, Any] | None: ...


@dataclass(eq=False)
class ActiveSession:
    """A queued or running session held in memory by this server.

    Everything below ``lock`` is guarded by it; the store is written for this
    session only while holding it, so a delete can never race with a write.
    """

    id: str
    owner: str
    plant: dict[str, Any]
    run: SessionRunLike
    created_at: float
    hub: Hub = field(default_factory=Hub)
    lock: threading.Lock = field(default_factory=threading.Lock)
    ended: threading.Event = field(default_factory=threading.Event)
    status: str = "queued"
    reason: str | None = None
    updated_at: float = 0.0
    summary: dict[str, Any] = field(default_factory=dict)
    stored_summary: dict[str, Any] = field(default_factory=dict)
    episodes: list[dict[str, Any]] = field(default_factory=list)
    pending: list[EpisodeRow] = field(default_factory=list)
    stored: int = 0
    last_flush: float = 0.0
    end_reason: str | None = None
    gone: bool = False

    def best(self) -> tuple[int, float] | None:
        best = self.summary.get("best_episode")
        cost = self.summary.get("best_cost")
        if best is None or cost is None or not math.isfinite(cost):
            return None
        return int(best), float(cost)


@dataclass(frozen=True)
class SessionView:
    """A session as the API shows it, whether live in memory or stored."""

    id: str
    owner: str
    plant: dict[str, Any]
    status: str
    reason: str | None
    created_at: float
    updated_at: float
    n_episodes: int
    best_cost: float | None
    document: dict[str, Any]


def plant_label(run: Any) -> dict[str, Any]:
    """``{"id", "name", "inputs", "outputs"}`` of a session's plant, for listings and CSV."""
    plant = getattr(run, "plant", None)
    return {
        "id": str(getattr(plant, "id", "unknown")),
        "name": str(getattr(plant, "name", "")),
        "inputs": [str(s.name) for s in getattr(plant, "inputs", ())],
        "outputs": [str(s.name) for s in getattr(plant, "outputs", ())],
    }


class SessionManager:
    """Runs sessions on ``max_running`` worker threads; more wait in a bounded queue.

    Thread-safe. Numba kernels release the GIL, so the workers really run in
    parallel and the event loop stays responsive. Every status change is
    committed; episodes are committed in batches (at most ``FLUSH_SECONDS``
    apart) and always before the session's end is announced.
    """

    def __init__(self, store: Store, settings: Settings, *,
                 clock: Callable[[], float] = time.time) -> None:
        self.store = store
        self.settings = settings
        self._clock = clock
        self._lock = threading.Lock()
        self._work = threading.Condition(self._lock)
        self._queue: deque[ActiveSession] = deque()
        self._active: dict[str, ActiveSession] = {}
        self._workers: list[threading.Thread] = []
        self._closing = False
        self._mean_seconds = 2.0
        self.recovered = store.sessions.recover_interrupted(
            now=clock(), running_reason=REASON_DIED_RUNNING, queued_reason=REASON_DIED_QUEUED
        )
        if self.recovered:
            log.warning("marked %d sessions of a previous server as failed", self.recovered)

    # -- queries -------------------------------------------------------------------
    def counts(self) -> tuple[int, int]:
        """(running, queued) right now."""
        with self._lock:
            queued = len(self._queue)
            return len(self._active) - queued, queued

    def active(self, session_id: str) -> ActiveSession | None:
        """The live session, if this server is running or queueing it."""
        with self._lock:
            return self._active.get(session_id)

    def view(self, session_id: str) -> SessionView | None:
        """The session document and listing fields, from memory or from the store."""
        a = self.active(session_id)
        if a is not None:
            with a.lock:
                if not a.gone:
                    return self._live_view(a)
        row = self.store.sessions.get(session_id)
        return None if row is None else stored_view(row, self.store)

    def overlay(self, session_id: str) -> tuple[str, int, float | None, float] | None:
        """Live (status, n_episodes, best_cost, updated_at) for a listing, if active."""
        a = self.active(session_id)
        if a is None:
            return None
        with a.lock:
            best = a.best()
            return a.status, len(a.episodes), best[1] if best else None, a.updated_at

    def _live_view(self, a: ActiveSession) -> SessionView:
        doc = jobs.session_document(
            a.id, status=a.status, reason=a.reason, episodes=list(a.episodes), summary=a.summary
        )
        best = a.best()
        return SessionView(a.id, a.owner, a.plant, a.status, a.reason, a.created_at,
                           a.updated_at, len(a.episodes), best[1] if best else None, doc)

    # -- submitting ----------------------------------------------------------------
    def submit(self, run: SessionRunLike, *, owner: str) -> ActiveSession:
        """Queue a prepared session; raise :class:`LimitExceeded` past a limit."""
        now = self._clock()
        a = ActiveSession(id=new_id(), owner=owner, plant=plant_label(run), run=run,
                          created_at=now, updated_at=now)
        a.summary = a.stored_summary = run.summary()
        with self._lock:
            if self._closing:
                raise LimitExceeded("The server is shutting down; try again in a moment.", 5)
            mine = sum(1 for s in self._active.values() if s.owner == owner)
            limit = self.settings.max_per_user
            if mine >= limit:
                raise LimitExceeded(
                    f"You already have {mine} sessions running or queued (at most {limit} at "
                    "once); wait for one to finish or stop one.", self._retry_after(1),
                )
            running = len(self._active) - len(self._queue)
            if running >= self.settings.max_running and len(self._queue) >= \
                    self.settings.max_queued:
                raise LimitExceeded(
                    f"The server is busy: {len(self._queue)} sessions are already waiting. "
                    "Try again shortly.", self._retry_after(len(self._queue) + 1),
                )
            self.store.sessions.create(a.id, owner=owner, plant=a.plant, created_at=now,
                                       summary=a.summary)
            self._active[a.id] = a
            self._queue.append(a)
            if len(self._workers) < self.settings.max_running:
                self._spawn_worker()
            self._work.notify()
        return a

    def _retry_after(self, ahead: int) -> float:
        return max(1.0, self._mean_seconds * ahead / self.settings.max_running)

    def _spawn_worker(self) -> None:
        t = threading.Thread(target=self._worker, name=f"pidlab-session-{len(self._workers)}",
                             daemon=True)
        self._workers.append(t)
        t.start()

    # -- stop and delete -----------------------------------------------------------
    def stop(self, session_id: str, *, wait: float = 10.0) -> bool:
        """Ask a session to stop (between episodes); a queued one stops at once.

        Waits up to ``wait`` seconds for it to end. Returns whether it was active.
        """
        with self._lock:
            a = self._active.get(session_id)
            if a is None:
                return False
            was_queued = a in self._queue
            if was_queued:
                self._queue.remove(a)
        if was_queued:
            self._finish(a, "stopped", REASON_STOPPED_QUEUED, a.summary, None)
        else:
            a.run.stop()
            a.ended.wait(wait)
        return True

    def delete(self, session_id: str) -> bool:
        """Delete a session (stopping it first if active); ``False`` if there was none."""
        with self._lock:
            a = self._active.pop(session_id, None)
            if a is not None and a in self._queue:
                self._queue.remove(a)
        if a is not None:
            with a.lock:
                a.gone = True
                a.run.stop()
                deleted = self.store.sessions.delete(session_id)
            a.hub.close(end_frame("stopped", REASON_DELETED))
            a.ended.set()
        else:
            deleted = self.store.sessions.delete(session_id)
        self.store.db.reclaim()  # give the freed pages back to the file system
        return deleted

    # -- running -------------------------------------------------------------------
    def _worker(self) -> None:
        while True:
            with self._lock:
                while not self._queue and not self._closing:
                    self._work.wait()
                if not self._queue:
                    return
                a = self._queue.popleft()
            try:
                self._execute(a)
            except Exception:  # keep the worker alive whatever happens
                log.exception("session %s failed outside the core", a.id[:8])
                self._finish(a, "failed", "internal error in the session service", a.summary,
                             None)

    def _execute(self, a: ActiveSession) -> None:
        started = time.monotonic()
        with a.lock:
            if a.gone:
                return
            a.status = "running"
            a.updated_at = self._clock()
            a.last_flush = started
            self.store.sessions.save(a.id, updated_at=a.updated_at, status="running")
        try:
            for record in a.run:
                episode = record.to_dict()
                frame = dumps(record.to_frame()).decode()
                summary = a.run.summary()
                with a.lock:
                    if a.gone:
                        a.run.stop()
                        continue
                    a.episodes.append(episode)
                    a.pending.append(EpisodeRow(int(episode["index"]), float(episode["cost"]),
                                                episode["gains"], frame))
                    a.summary = summary
                    a.updated_at = self._clock()
                    if (time.monotonic() - a.last_flush >= FLUSH_SECONDS
                            or len(a.pending) >= FLUSH_EPISODES):
                        self._flush(a)
                a.hub.publish(frame)
                if a.hub.n_frames - a.stored > 0:
                    a.hub.persisted(a.stored)
            status, reason = a.run.status, a.run.reason
            summary = a.run.outcome()
        except Exception as exc:
            log.exception("session %s failed", a.id[:8])
            status, reason, summary = "failed", f"internal error: {exc!r}", a.summary
        if status == "stopped" and a.end_reason:
            reason = a.end_reason
        try:
            trajectory = a.run.best_trajectory()
        except Exception:
            log.exception("session %s: no best trajectory", a.id[:8])
            trajectory = None
        self._finish(a, status, reason, summary, trajectory)
        elapsed = time.monotonic() - started
        with self._lock:
            self._mean_seconds = 0.8 * self._mean_seconds + 0.2 * elapsed

    def _flush(self, a: ActiveSession) -> None:
        """Commit buffered episodes (caller holds ``a.lock``)."""
        self.store.sessions.save(a.id, updated_at=a.updated_at, episodes=a.pending,
                                 progress=a.summary, best=a.best())
        a.stored_summary = a.summary
        a.stored += len(a.pending)
        a.pending = []
        a.last_flush = time.monotonic()

    def _finish(self, a: ActiveSession, status: str, reason: str | None,
                summary: dict[str, Any], trajectory: dict[str, Any] | None) -> None:
        """Commit the end of a session, then announce it to subscribers."""
        with a.lock:
            if a.gone:
                return
            a.status, a.reason, a.summary = status, reason, summary
            a.updated_at = self._clock()
            try:
                self.store.sessions.save(
                    a.id, status=status, reason=reason, updated_at=a.updated_at,
                    episodes=a.pending, best_trajectory=trajectory, progress=summary,
                    best=a.best(),
                )
            except Exception:  # e.g. a non-finite number in the core's results
                log.exception("could not store the end of session %s", a.id[:8])
                status, reason = "failed", REASON_UNSTORABLE
                a.status, a.reason, a.summary = status, reason, a.stored_summary
                a.episodes = a.episodes[: a.stored]
                a.pending = []
                try:  # what was stored before is known to be storable
                    self.store.sessions.save(
                        a.id, status=status, reason=reason, updated_at=a.updated_at,
                        best_trajectory=None, progress=a.stored_summary,
                    )
                except Exception:
                    log.exception("could not mark session %s failed", a.id[:8])
            a.stored += len(a.pending)
            a.pending = []
            a.gone = True  # nothing more is written for it
        a.hub.close(end_frame(status, reason))
        with self._lock:
            if self._active.get(a.id) is a:
                del self._active[a.id]
        a.ended.set()

    # -- shutdown ------------------------------------------------------------------
    def shutdown(self, timeout: float | None = None) -> None:
        """Stop everything, commit every session as ended, and let the workers go."""
        timeout = self.settings.shutdown_timeout if timeout is None else timeout
        with self._lock:
            if self._closing and not self._active:
                return
            self._closing = True
            queued = list(self._queue)
            self._queue.clear()
            running = [a for a in self._active.values() if a not in queued]
            self._work.notify_all()
        for a in queued:
            self._finish(a, "stopped", REASON_SHUTDOWN_QUEUED, a.summary, None)
        for a in running:
            a.end_reason = REASON_SHUTDOWN_RUNNING
            a.run.stop()
        deadline = time.monotonic() + timeout
        for a in running:
            a.ended.wait(max(0.0, deadline - time.monotonic()))
        for a in running:  # a worker stuck in a very long episode: end it as failed
            if not a.ended.is_set():
                self._finish(a, "failed", REASON_SHUTDOWN_RUNNING, a.summary, None)
        for t in self._workers:
            t.join(max(0.0, deadline - time.monotonic()))


def end_frame(status: str, reason: str | None) -> str:
    """The stream's last frame."""
    return dumps({"type": "end", "status": status, "reason": reason}).decode()


def stored_view(row: SessionRow, store: Store) -> SessionView:
    """A stored session's view: its final document, or one rebuilt from its summary."""
    doc = jobs.session_document(row.id, status=row.status, reason=row.reason,
                                episodes=store.sessions.episodes(row.id), summary=row.summary)
    plant = row.plant if isinstance(row.plant, dict) else {"id": str(row.plant), "name": ""}
    return SessionView(row.id, row.owner, plant, row.status, row.reason, row.created_at,
                       row.updated_at, row.n_episodes, row.best_cost, doc)
