"""Learning sessions off the event loop: a fair queue, a thread pool, stop, delete, shutdown.

A session is prepared by the core (``jobs.prepare_session``), submitted here, written to
the store as ``queued`` and handed to the :class:`~pidlab.service.scheduler.FairScheduler`;
whenever a place frees, the scheduler picks what starts next and the manager gives it to
a :class:`concurrent.futures.ThreadPoolExecutor`. Numba kernels release the GIL, so the
workers run in parallel and the event loop stays responsive.

Each episode's frame is packed and kept by the session's worker as the episode ends, so a
reader sees it at once; the worker hands the frames to one writer thread in batches (at
most every :data:`WRITER_BATCH_SECONDS`), which publishes them to the live stream and
commits the buffered episodes when a flush is due. The worker waits for its writes before
it commits the session's end together with the episodes still buffered, so the end is
still committed after every episode.

Locks: the manager's lock guards only in-memory structures and is never held across a
database write (the event loop takes it, for ``/api/health`` and the stream). Each live
session's own lock is held while that session is written, so a delete cannot race a
write; only worker and writer threads take it.
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
from collections import OrderedDict, deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol

from pidlab.core import jobs
from pidlab.core.errors import ParameterError
from pidlab.core.status import SessionStatus
from pidlab.encoding import dumps
from pidlab.service.buffer import EpisodeBuffer
from pidlab.service.clock import SYSTEM_CLOCK, Clock
from pidlab.service.hub import Hub, Watcher
from pidlab.service.limits import LimitExceeded
from pidlab.service.scheduler import LIGHT_COST, FairScheduler, Ticket
from pidlab.service.settings import Settings
from pidlab.service.store import SessionRow, Store, new_id
from pidlab.service.store.frames import PackedFrame, pack_episode
from pidlab.service.store.sessions import SessionSummary, progress_text, split_summary

log = logging.getLogger("pidlab.sessions")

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

#: Bytes of ended sessions' encoded documents kept in memory (a 52-episode catamaran
#: one: 55 kB). A document over an eighth of this is not kept: anyone may read any
#: session, and large ones must not crowd out the rest or grow the server.
ENDED_DOCUMENT_BYTES = 16 * 2**20

#: A read of a session that has just ended waits at most this long for its document to be
#: kept (about a millisecond) before it reads the store itself.
ENDED_WAIT_SECONDS = 1.0

#: A read of a session whose episodes are over (its comparison is being made and its end
#: committed: about 3 ms for a catamaran session) waits at most this long for that end,
#: rather than answer with a document that is replaced a moment later: a polling client
#: then sees the end with this read instead of its next one.
FINISH_WAIT_SECONDS = 0.1

#: A worker hands its episodes' frames to the writer thread at most this often: the first
#: at once, later ones in batches, and those still held when the episodes end together
#: with the end. Woken for every episode, the writer and the worker took turns at the
#: interpreter lock and the CPU 52 times in a 30 ms catamaran session. In batches,
#: in-process sessions timed alternately with and without took 27 against 34 ms, and 35
#: against 40 ms, in two runs (through a server, where the event loop takes its own turns,
#: 3–8 % less). An episode that takes longer than this is handed over at once; a short one
#: waits for at most the next episode. A flush that falls due is handed over at once.
WRITER_BATCH_SECONDS = 0.005


class SessionRunLike(Protocol):
    """What the manager needs of :func:`pidlab.core.jobs.prepare_session`'s result."""

    request: dict[str, Any]
    measure_boundary: bool  # its end measures the η boundary (seconds of work)

    def __iter__(self) -> Any: ...
    def stop(self) -> None: ...
    @property
    def status(self) -> str: ...
    @property
    def reason(self) -> str | None: ...
    def summary(self) -> dict[str, Any]: ...
    def outcome(self) -> dict[str, Any]: ...
    def best_trajectory(self) -> dict[str, Any] | None: ...


def session_cost(run: Any) -> float:
    """``states × samples per episode × episodes × taps``: the kernel's work, up to a constant.

    ``taps`` is the number of delayed regressors the learning law sums over (1 for the paper's
    one-step law and a single horizon, L for the impulse-response gradient): each costs about
    one plant step per sample, so an L = 200 session is priced, queued and capped as 200 times
    the one-step session it would otherwise look like.
    """
    states = int(getattr(getattr(run, "plant", None), "n_states", 1) or 1)
    samples = int(getattr(getattr(run, "scenario", None), "n_samples", 1) or 1)
    episodes = int(run.request.get("max_episodes", 1) or 1)
    plan = getattr(run, "gradient", None)
    taps = plan.taps() if plan is not None else None
    n_taps = max(1, len(taps[0])) if taps is not None else 1
    return float(states * samples * episodes * n_taps)


def plant_label(run: Any) -> dict[str, Any]:
    """``{"id", "name", "inputs", "outputs"}`` of a session's plant, for listings and CSV."""
    plant = getattr(run, "plant", None)
    return {
        "id": str(getattr(plant, "id", "unknown")),
        "name": str(getattr(plant, "name", "")),
        "inputs": [str(s.name) for s in getattr(plant, "inputs", ())],
        "outputs": [str(s.name) for s in getattr(plant, "outputs", ())],
    }


@dataclass(frozen=True)
class SessionInfo:
    """What never changes about a session."""

    id: str
    owner: str
    plant: dict[str, Any]
    created_at: float
    cost: float


@dataclass
class SessionState:
    """Where a session is: its status, why, and when that last changed."""

    status: SessionStatus
    reason: str | None
    updated_at: float


@dataclass(eq=False)
class LiveSession:
    """A session this server is queueing or running.

    ``lock`` guards ``state``, ``buffer`` and ``closed``. ``closed`` means its end is
    recorded or it was deleted: nothing more is written for it; ``ended`` is set once its
    end is announced and its finished document kept. ``finishing`` is set by its worker
    when its episodes are over (its comparison and end come next). ``stop_reason`` says
    why it is being stopped when it is not its owner stopping it (a shutdown). ``setup``
    is the summary's part the store wrote at creation
    (:func:`~pidlab.service.store.sessions.split_summary`), encoded (``None``: its keys
    would clash with the document's own, see :func:`finished_document`).
    """

    info: SessionInfo
    run: SessionRunLike
    state: SessionState
    buffer: EpisodeBuffer
    setup: bytes | None = None
    hub: Hub = field(default_factory=Hub)
    lock: threading.Lock = field(default_factory=threading.Lock)
    ended: threading.Event = field(default_factory=threading.Event)
    closed: bool = False
    finishing: bool = False
    stop_reason: str | None = None

    @property
    def id(self) -> str:
        return self.info.id

    @property
    def owner(self) -> str:
        return self.info.owner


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
    queue_position: int | None = None


@dataclass(frozen=True)
class QueuePlace:
    """Where a session is in the queue: its 1-based place while it waits (the
    ``queue_position`` of its document), how many wait in all, and whether it has left the
    queue to run (``started``; neither waiting nor started: it ended before it started)."""

    position: int | None
    waiting: int
    started: bool


class SessionManager:
    """Runs sessions on ``max_running`` places plus an express one; more wait, fairly.

    Thread-safe. Every status change is committed; episodes are committed in batches
    (see :class:`~pidlab.service.buffer.EpisodeBuffer`) and always before the session's
    end is announced.
    """

    def __init__(self, store: Store, settings: Settings, *, clock: Clock = SYSTEM_CLOCK,
                 light_cost: float = LIGHT_COST,
                 writer_batch: float = WRITER_BATCH_SECONDS) -> None:
        self.store = store
        self.settings = settings
        self._clock = clock
        self._writer_batch = writer_batch
        self._lock = threading.Lock()
        self._live: dict[str, LiveSession] = {}
        self._reserved: list[SessionInfo] = []  # admitted, row being written
        self._scheduler = FairScheduler(settings.max_running, light_cost, clock.monotonic)
        self._executor = ThreadPoolExecutor(max_workers=settings.max_running + 1,
                                            thread_name_prefix="pidlab-session")
        # frames are encoded and episodes written here, while the session's worker runs
        # its next episode (the kernel releases the GIL): one thread, so in order
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pidlab-writer")
        self._closing = False
        self._mean_seconds = 2.0
        # paced streams of waiting sessions, woken when the queue changes (queue frames)
        self._queue_watchers: set[Watcher] = set()
        # id → (updated_at, encoded document) of ended sessions, least recently read first
        self._ended: OrderedDict[str, tuple[float, bytes]] = OrderedDict()
        self._ended_bytes = 0
        #: Called with (id, updated_at, document) on a session's worker once its end is
        #: announced and its document kept: the API prepares what the first reader of
        #: that document will need (its gzip) while the reader is on its way.
        self.on_document_kept: Callable[[str, float, bytes], None] | None = None
        self.recovered = store.sessions.recover_interrupted(
            now=clock.time(), running_reason=REASON_DIED_RUNNING,
            queued_reason=REASON_DIED_QUEUED,
        )
        if self.recovered:
            log.warning("marked %d sessions of a previous server as failed", self.recovered)

    # -- queries -------------------------------------------------------------------
    def counts(self) -> tuple[int, int]:
        """(running, queued) right now (never waits for the database)."""
        with self._lock:
            return self._scheduler.n_running, self._scheduler.n_waiting

    def active(self, session_id: str) -> LiveSession | None:
        """The live session, if this server is running or queueing it."""
        with self._lock:
            return self._live.get(session_id)

    def queue_position(self, session_id: str) -> int | None:
        """1-based place among the waiting sessions, or ``None`` if it is not waiting."""
        with self._lock:
            return self._scheduler.position(session_id)

    def queue_place(self, session_id: str) -> QueuePlace:
        """The session's :class:`QueuePlace` now, from the scheduler (as :meth:`queue_position`)."""
        with self._lock:
            return QueuePlace(self._scheduler.position(session_id), self._scheduler.n_waiting,
                              self._scheduler.is_running(session_id))

    def watch_queue(self) -> Watcher:
        """A wake-up call on the running loop, set whenever a session joins, leaves or starts.

        A stream showing a waiting session's place waits on it instead of asking again and
        again; forget it with :meth:`unwatch_queue`.
        """
        watcher = Watcher(asyncio.get_running_loop())
        with self._lock:
            self._queue_watchers.add(watcher)
        return watcher

    def unwatch_queue(self, watcher: Watcher) -> None:
        with self._lock:
            self._queue_watchers.discard(watcher)

    def _queue_changed(self) -> None:
        """Wake every queue watcher (caller holds the lock; never waits on a loop)."""
        dead = []
        for watcher in self._queue_watchers:
            try:
                watcher.loop.call_soon_threadsafe(watcher.wakeup.set)
            except RuntimeError:  # that watcher's loop is closed
                dead.append(watcher)
        for watcher in dead:
            self._queue_watchers.discard(watcher)

    def view(self, session_id: str) -> SessionView | None:
        """The session document and listing fields, from memory or from the store."""
        s = self.active(session_id)
        if s is not None:
            position = self.queue_position(session_id)
            with s.lock:
                if not s.closed:
                    return _live_view(s, position)
        row = self.store.sessions.get(session_id)
        return None if row is None else stored_view(row, self.store)

    def ended_document(self, session_id: str) -> tuple[SessionSummary, bytes] | None:
        """(stored columns, encoded core document) of a session that has ended, else ``None``
        (no such session, or it is live: ask :meth:`view`).

        An ended session's document never changes (its name and its owner's name are not
        part of it), so it is read from the store and encoded once, then kept for the
        next readers; the small columns are read every time, so a deleted session is gone
        at once and a session that was stored again (``updated_at``) is read again.
        """
        s = self.active(session_id)
        if s is not None:
            with s.lock:
                closed = s.closed
            if closed:
                # ended a moment ago: its document is being kept (:meth:`_finish`); reading
                # and encoding it from the store meanwhile would do the same work twice
                s.ended.wait(ENDED_WAIT_SECONDS)
            elif not (s.finishing and s.ended.wait(self._finish_wait(s))):
                return None  # live: :meth:`view` has it
        head = self.store.sessions.head(session_id)
        if head is None or not SessionStatus(head.status).terminal:
            return None
        with self._lock:
            cached = self._ended.get(session_id)
            if cached is not None and cached[0] == head.updated_at:
                self._ended.move_to_end(session_id)
                return head, cached[1]
        row = self.store.sessions.get(session_id)
        if row is None or row.updated_at != head.updated_at:
            return None  # deleted or written meanwhile: the caller reads it afresh
        body = dumps(stored_view(row, self.store).document)
        with self._lock:
            self._keep(session_id, head.updated_at, body)
        return head, body

    @staticmethod
    def _finish_wait(s: LiveSession) -> float:
        """How long a read waits for the end of ``s``, whose episodes are over: not at all
        when its end measures the stability boundary (that takes seconds)."""
        return 0.0 if s.run.measure_boundary else FINISH_WAIT_SECONDS

    def _keep(self, session_id: str, updated_at: float, body: bytes) -> bool:
        """Keep an ended document, least recently read out first (caller holds the lock);
        return whether it was kept (not one over an eighth of the budget)."""
        if len(body) > ENDED_DOCUMENT_BYTES // 8:
            return False
        self._forget_ended(session_id)
        self._ended[session_id] = (updated_at, body)
        self._ended_bytes += len(body)
        while self._ended_bytes > ENDED_DOCUMENT_BYTES:
            self._forget_ended(next(iter(self._ended)))
        return True

    def _forget_ended(self, session_id: str) -> None:
        """Drop a kept ended document (caller holds the lock)."""
        kept = self._ended.pop(session_id, None)
        if kept is not None:
            self._ended_bytes -= len(kept[1])

    def overlay(self, session_id: str) -> tuple[str, int, float | None, float] | None:
        """Live (status, n_episodes, best_cost, updated_at) for a listing, if active."""
        s = self.active(session_id)
        if s is None:
            return None
        with s.lock:
            best = s.buffer.best()
            return (s.state.status.value, len(s.buffer.episodes), best[1] if best else None,
                    s.state.updated_at)

    # -- submitting ----------------------------------------------------------------
    def submit(self, run: SessionRunLike, *, owner: str) -> LiveSession:
        """Queue a prepared session; raise :class:`LimitExceeded` past a limit."""
        cost = session_cost(run)
        if cost > self.settings.max_session_cost:
            raise ParameterError(
                f"this session's work (states × samples × episodes = {cost:.3g}) is more than "
                f"this server allows for one session ({self.settings.max_session_cost:.3g}); "
                "use fewer episodes or a shorter duration", ("max_episodes",))
        now = self._clock.time()
        info = SessionInfo(new_id(), owner, plant_label(run), now, cost)
        summary = run.summary()
        with self._lock:
            self._admit(info)
            self._reserved.append(info)
        try:  # the row is written without the manager's lock: health and streams never wait
            self.store.sessions.create(info.id, owner=owner, plant=info.plant, created_at=now,
                                       summary=summary)
        finally:
            with self._lock:
                self._reserved.remove(info)
        s = LiveSession(info, run, SessionState(SessionStatus.QUEUED, None, now),
                        EpisodeBuffer(self._clock.monotonic, summary), setup=_setup_text(summary))
        with self._lock:
            closing = self._closing
            if not closing:
                self._live[info.id] = s
                self._scheduler.add(Ticket(info.id, owner, cost, self._clock.monotonic()))
                self._dispatch()
        if closing:
            self._finish(s, SessionStatus.STOPPED, REASON_SHUTDOWN_QUEUED, summary, None)
        return s

    def _admit(self, info: SessionInfo) -> None:
        """Raise :class:`LimitExceeded` if ``info`` may not join (caller holds the lock)."""
        if self._closing:
            raise LimitExceeded("The server is shutting down; try again in a moment.", 5)
        owner = info.owner
        reserved = [r for r in self._reserved if r.owner == owner]
        mine = self._scheduler.owner_count(owner) + len(reserved)
        limit = self.settings.max_per_user
        if mine >= limit:
            raise LimitExceeded(
                f"You already have {mine} sessions running or queued (at most {limit} at "
                "once); wait for one to finish or stop one.", self._retry_after(1),
            )
        held = self._scheduler.owner_cost(owner) + sum(r.cost for r in reserved)
        cap = self.settings.max_owner_cost
        if held + info.cost > cap:
            raise LimitExceeded(
                f"Your running and queued sessions already hold {held:.3g} of work "
                f"(states × samples × episodes); with this one ({info.cost:.3g}) that passes "
                f"the {cap:.3g} one person may have at once. Wait for one to finish.",
                self._retry_after(1),
            )
        waiting = self._scheduler.n_waiting + len(self._reserved)
        busy = self._scheduler.n_running >= self.settings.max_running
        if busy and waiting >= self.settings.max_queued:
            raise LimitExceeded(
                f"The server is busy: {waiting} sessions are already waiting. "
                "Try again shortly.", self._retry_after(waiting + 1),
            )

    def _retry_after(self, ahead: int) -> float:
        return max(1.0, self._mean_seconds * ahead / self.settings.max_running)

    def _dispatch(self) -> None:
        """Start whatever the scheduler picks (caller holds the lock)."""
        if self._closing:
            return
        for ticket in self._scheduler.pick():
            self._executor.submit(self._execute, self._live[ticket.id])
        self._queue_changed()  # a session joined, or a place freed (and maybe was taken)

    # -- stop and delete -----------------------------------------------------------
    def stop(self, session_id: str, *, wait: float = 10.0) -> bool:
        """Ask a session to stop (between episodes); a queued one stops at once.

        Waits up to ``wait`` seconds for it to end. Returns whether it was active.
        """
        with self._lock:
            s = self._live.get(session_id)
            if s is None:
                return False
            was_waiting = self._scheduler.discard(session_id)
            if was_waiting:
                self._queue_changed()
        if was_waiting:
            self._finish(s, SessionStatus.STOPPED, REASON_STOPPED_QUEUED, s.buffer.summary, None)
        else:
            s.run.stop()
            s.ended.wait(wait)
        return True

    def delete(self, session_id: str) -> bool:
        """Delete a session (stopping it first if active); ``False`` if there was none."""
        with self._lock:
            s = self._live.pop(session_id, None)
            if s is not None and self._scheduler.discard(session_id):
                self._queue_changed()
            self._forget_ended(session_id)
        if s is not None:
            with s.lock:
                s.closed = True
                s.run.stop()
                deleted = self.store.sessions.delete(session_id)
            s.hub.close(end_frame(SessionStatus.STOPPED, REASON_DELETED))
            s.ended.set()
        else:
            deleted = self.store.sessions.delete(session_id)
        self.store.db.reclaim()  # give the freed pages back to the file system
        return deleted

    # -- running -------------------------------------------------------------------
    def _execute(self, s: LiveSession) -> None:
        """A worker's job: run one session to its end, then free its place."""
        started = self._clock.monotonic()
        try:
            self._run(s)
        except Exception:  # keep the pool healthy whatever happens
            log.exception("session %s failed outside the core", s.id[:8])
            self._finish(s, SessionStatus.FAILED, "internal error in the session service",
                         s.buffer.summary, None)
        finally:
            elapsed = self._clock.monotonic() - started
            with self._lock:
                self._mean_seconds = 0.8 * self._mean_seconds + 0.2 * elapsed
                self._scheduler.done(s.id)
                self._dispatch()

    def _run(self, s: LiveSession) -> None:
        with s.lock:
            if s.closed:
                return
            s.state = SessionState(SessionStatus.RUNNING, None, self._clock.time())
        writes = _Writes(self._writer)
        frames: list[PackedFrame] = []
        handed = -math.inf
        try:
            writes.add(self._save_running, s)
            for record in s.run:
                kept = self._keep_episode(s, record, s.run.summary())
                if kept is None:  # deleted meanwhile: the run stops after this episode
                    continue
                frames.append(kept[0])
                now = self._clock.monotonic()
                if kept[1] or now - handed >= self._writer_batch:
                    writes.add(self._publish, s, frames, kept[1])
                    frames, handed = [], now
            if frames:
                writes.add(self._publish, s, frames, False)
                frames = []
            s.finishing = True
            status, reason = SessionStatus(s.run.status), s.run.reason
            summary = s.run.outcome()
            writes.wait()  # the end, committed next, follows every episode and frame
        except Exception as exc:
            if frames:  # the episodes run so far are kept, as with any failure
                try:
                    writes.add(self._publish, s, frames, False)
                except Exception:  # deliberate: the first error is the one reported
                    log.debug("session %s: its last frames were not published", s.id[:8],
                              exc_info=True)
            writes.wait_quietly()  # nothing of this session is written after its end
            log.exception("session %s failed", s.id[:8])
            status, reason, summary = SessionStatus.FAILED, f"internal error: {exc!r}", \
                s.buffer.summary
        if status is SessionStatus.STOPPED and s.stop_reason:
            reason = s.stop_reason
        try:
            trajectory = s.run.best_trajectory()
        except Exception:
            log.exception("session %s: no best trajectory", s.id[:8])
            trajectory = None
        self._finish(s, status, reason, summary, trajectory)

    def _keep_episode(self, s: LiveSession, record: Any, summary: dict[str, Any]
                      ) -> tuple[PackedFrame, bool] | None:
        """Pack an episode's frame and keep the episode (and the summary after it) in the
        session's buffer, on its worker: readers see it at once. Returns the frame and
        whether a flush is due; ``None`` if the session was deleted meanwhile (its run is
        told to stop).

        On the worker rather than the writer thread: packing holds the interpreter lock
        (13–20 µs an episode with :func:`~pidlab.service.store.frames.pack_episode`, 25–70
        µs before it), and the worker, taking the lock back after each episode, waited for
        it there (in-process catamaran sessions alternated both ways, with the end's
        commit folded in: 16.3 against 17.7 ms).
        """
        episode = record.to_dict()
        frame = pack_episode(record)
        with s.lock:
            if s.closed:
                s.run.stop()
                return None
            s.state.updated_at = self._clock.time()
            return frame, s.buffer.add(episode, frame.blob, summary)

    # -- on the writer thread --------------------------------------------------------
    def _save_running(self, s: LiveSession) -> None:
        with s.lock:
            if not s.closed:
                self.store.sessions.save(s.id, updated_at=s.state.updated_at,
                                         status=SessionStatus.RUNNING)

    def _publish(self, s: LiveSession, frames: list[PackedFrame], flush: bool) -> None:
        """Commit the buffered episodes if a flush was due (and still is), then publish
        ``frames`` to the live stream (one wake-up of each reader for all of them)."""
        committed = None
        try:
            if flush:
                with s.lock:
                    if not s.closed and s.buffer.due():
                        self._flush(s)
                    committed = s.buffer.n_committed
        finally:  # what was kept is published, even when the commit failed
            s.hub.publish(*frames)
            if committed is not None:
                s.hub.persisted(committed)

    def _flush(self, s: LiveSession) -> None:
        """Commit the buffered episodes and the progress (caller holds ``s.lock``)."""
        flush = s.buffer.take()
        self.store.sessions.save(s.id, updated_at=s.state.updated_at, episodes=flush.episodes,
                                 progress=flush.summary, best=flush.best)
        s.buffer.committed(flush)

    def _finish(self, s: LiveSession, status: SessionStatus, reason: str | None,
                summary: dict[str, Any], trajectory: dict[str, Any] | None) -> None:
        """Commit the end of a session, then announce it to subscribers."""
        with s.lock:
            if s.closed:
                return
            s.buffer.summary = summary
            now = self._clock.time()
            flush = s.buffer.take()
            episodes: list[dict[str, Any]] | None = None
            try:
                progress = progress_text(summary)  # encoded once: stored, and kept below
                self.store.sessions.save(
                    s.id, updated_at=now, status=status, reason=reason, episodes=flush.episodes,
                    progress=progress, best=flush.best, best_trajectory=trajectory,
                )
                s.buffer.committed(flush)
                episodes = list(s.buffer.episodes)
            except Exception:  # e.g. a non-finite number in the core's results
                log.exception("could not store the end of session %s", s.id[:8])
                status, reason = SessionStatus.FAILED, REASON_UNSTORABLE
                s.buffer.rollback()
                try:  # what was stored before is known to be storable
                    self.store.sessions.save(s.id, updated_at=now, status=status, reason=reason,
                                             best_trajectory=None)
                except Exception:
                    log.exception("could not mark session %s failed", s.id[:8])
            s.state = SessionState(status, reason, now)
            s.closed = True
        s.hub.close(end_frame(status, reason))
        kept = None
        if episodes is not None and not self._closing:
            kept = self._keep_finished(s, now, status, reason, episodes, progress)
        with self._lock:
            if self._live.get(s.id) is s:
                del self._live[s.id]
        s.ended.set()
        if kept is not None and self.on_document_kept is not None:
            try:
                self.on_document_kept(s.id, now, kept)
            except Exception:  # deliberate: a reader makes what was not prepared
                log.exception("session %s: preparing its document failed", s.id[:8])

    def _keep_finished(self, s: LiveSession, updated_at: float, status: SessionStatus,
                       reason: str | None, episodes: list[dict[str, Any]], progress: str
                       ) -> bytes | None:
        """Encode and keep the document a read of the just-committed end would give; return
        it (``None``: it could not be made, was too large to keep, or the session was
        deleted meanwhile).

        Its owner's page, or a polling client, reads it next. Made from what is in memory
        (the setup encoded at creation, the final progress as just stored, the episodes),
        it is the stored copy's bytes in a fraction of the time (:func:`finished_document`).
        """
        if s.setup is None:
            return None
        try:
            body = finished_document(s.id, status, reason, episodes, s.setup, progress.encode())
        except (TypeError, ValueError):  # deliberate: a read goes to the store, and says why
            log.debug("session %s: its document was not kept", s.id[:8], exc_info=True)
            return None
        with self._lock:
            if self._live.get(s.id) is not s:  # deleted meanwhile
                return None
            return body if self._keep(s.id, updated_at, body) else None

    # -- shutdown ------------------------------------------------------------------
    def shutdown(self, timeout: float | None = None) -> None:
        """Stop everything, commit every session as ended, and let the pool go."""
        timeout = self.settings.shutdown_timeout if timeout is None else timeout
        with self._lock:
            if self._closing and not self._live:
                return
            self._closing = True
            waiting = [self._live[t.id] for t in self._scheduler.order()]
            for s in waiting:
                self._scheduler.discard(s.id)
            self._queue_changed()
            running = [s for s in self._live.values() if s not in waiting]
        for s in waiting:
            self._finish(s, SessionStatus.STOPPED, REASON_SHUTDOWN_QUEUED, s.buffer.summary, None)
        for s in running:
            s.stop_reason = REASON_SHUTDOWN_RUNNING
            s.run.stop()
        deadline = self._clock.monotonic() + timeout
        for s in running:
            s.ended.wait(max(0.0, deadline - self._clock.monotonic()))
        for s in running:  # a worker stuck in a very long episode: end it as failed
            if not s.ended.is_set():
                self._finish(s, SessionStatus.FAILED, REASON_SHUTDOWN_RUNNING,
                             s.buffer.summary, None)
        # a worker still inside one long episode finishes it and writes nothing more
        self._executor.shutdown(wait=False, cancel_futures=True)
        self._writer.shutdown(wait=False)


class _Writes:
    """A session's jobs on the writer thread: at most ``depth`` outstanding, so a writer
    that falls far behind (a slow disk) holds the session back instead of its episodes
    piling up in memory. The depth is large enough that a worker does not wait on the
    writer's every wake-up (on a busy machine each one costs a scheduler slice)."""

    def __init__(self, writer: ThreadPoolExecutor, depth: int = 64) -> None:
        self._writer = writer
        self._depth = depth
        self._jobs: deque[Future[None]] = deque()

    def add(self, fn: Callable[..., None], *args: Any) -> None:
        while len(self._jobs) >= self._depth:
            self._jobs.popleft().result()
        self._jobs.append(self._writer.submit(fn, *args))

    def wait(self) -> None:
        """Wait for every job; raise what the first failing one raised."""
        while self._jobs:
            self._jobs.popleft().result()

    def wait_quietly(self) -> None:
        """Wait for every job, whatever they raise (the session is failing already)."""
        while self._jobs:
            job = self._jobs.popleft()
            try:
                job.result()
            except Exception:  # deliberate: the first error is the one reported
                log.debug("a later write of a failing session failed too", exc_info=True)


def _live_view(s: LiveSession, position: int | None) -> SessionView:
    """The document of a live session (caller holds ``s.lock``)."""
    doc = jobs.session_document(s.id, status=s.state.status.value, reason=s.state.reason,
                                episodes=list(s.buffer.episodes), summary=s.buffer.summary)
    best = s.buffer.best()
    return SessionView(s.id, s.owner, s.info.plant, s.state.status.value, s.state.reason,
                       s.info.created_at, s.state.updated_at, len(s.buffer.episodes),
                       best[1] if best else None, doc, position)


#: The keys :func:`~pidlab.core.jobs.session_document` puts before the summary's.
_DOCUMENT_HEAD = frozenset({"id", "status", "reason", "episodes"})


def _setup_text(summary: dict[str, Any]) -> bytes | None:
    """The encoded setup of ``summary`` for :func:`finished_document` (``None`` if its keys
    clash with the document's head: the summary's value would replace the head's)."""
    setup, _ = split_summary(summary)
    return None if _DOCUMENT_HEAD & setup.keys() else dumps(setup)


def finished_document(session_id: str, status: SessionStatus, reason: str | None,
                      episodes: list[dict[str, Any]], setup: bytes, progress: bytes) -> bytes:
    """``dumps(session_document(...))`` of an ended session, from its setup and progress as
    encoded for the store (each checked finite then): the JSON objects' members are
    joined, so the large progress (its comparison with the baseline) is not encoded, and
    searched for non-finite numbers, a second time: it is most of the document's cost (a
    catamaran session's: 346 of 454 µs).
    """
    head = dumps({"id": session_id, "status": status.value, "reason": reason,
                  "episodes": episodes})
    members = [head[1:-1], *(part[1:-1] for part in (setup, progress) if len(part) > 2)]
    return b"{" + b",".join(members) + b"}"


def end_frame(status: SessionStatus | str, reason: str | None) -> str:
    """The stream's last frame."""
    return dumps({"type": "end", "status": str(status), "reason": reason}).decode()


def stored_view(row: SessionRow, store: Store) -> SessionView:
    """A stored session's view: its document assembled from its summary and episodes."""
    doc = jobs.session_document(row.id, status=row.status, reason=row.reason,
                                episodes=store.sessions.episodes(row.id), summary=row.summary)
    plant = row.plant if isinstance(row.plant, dict) else {"id": str(row.plant), "name": ""}
    return SessionView(row.id, row.owner, plant, row.status, row.reason, row.created_at,
                       row.updated_at, row.n_episodes, row.best_cost, doc)
