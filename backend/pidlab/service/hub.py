"""Per-session fan-out of stream frames from a worker thread to WebSocket subscribers."""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections import deque
from typing import Protocol


class Frame(Protocol):
    """A stream frame whose JSON texts may be made only when first read
    (:class:`pidlab.service.store.frames.PackedFrame`): ``text`` as stored, for paced
    readers; ``live`` as the live stream sends it (an episode frame without its per-sample
    gains, which only the paced stream's step frames show)."""

    @property
    def text(self) -> str: ...

    @property
    def live(self) -> str: ...


class _Text:
    """A frame that is text already (an end frame, a sweep's row), sent as it is."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text

    @property
    def live(self) -> str:
        return self.text


class SubscriberDropped(Exception):
    """The subscriber fell too far behind and was cut off."""


class Subscriber:
    """One WebSocket's bounded queue of frames, fed on its own event loop.

    Only the event loop that created it touches the queue: the hub schedules
    :meth:`_offer` and :meth:`_finish` with ``loop.call_soon_threadsafe``. When
    the queue is full the subscriber is dropped instead of waiting, so a slow
    reader never holds up the session or the other readers.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, limit: int) -> None:
        self.loop = loop
        self.limit = limit
        self._frames: deque[Frame] = deque()
        self._wakeup = asyncio.Event()
        self._end: str | None = None
        self.dropped = False

    def _offer(self, frames: list[Frame]) -> None:
        if self.dropped or self._end is not None:
            return
        for frame in frames:
            if len(self._frames) >= self.limit:
                self.dropped = True
                self._frames.clear()
                break
            self._frames.append(frame)
        self._wakeup.set()

    def _finish(self, end_text: str) -> None:
        self._end = end_text
        self._wakeup.set()

    def ready(self) -> tuple[str, bool] | None:
        """What :meth:`next` would return now, or ``None`` if it would have to wait.

        Raises
        ------
        SubscriberDropped
            When the queue overflowed.
        """
        if self.dropped:
            raise SubscriberDropped
        if self._frames:
            return self._frames.popleft().live, False
        if self._end is not None:
            return self._end, True
        return None

    async def next(self) -> tuple[str, bool]:
        """The next frame's text and whether it is the final ``end`` frame.

        Raises
        ------
        SubscriberDropped
            When the queue overflowed.
        """
        while (got := self.ready()) is None:
            self._wakeup.clear()
            await self._wakeup.wait()
        return got


class Watcher:
    """A paced reader's wake-up call: told that a frame or the end arrived, holding nothing.

    A paced reader lags the session by design (it may be minutes behind a session that
    ended long ago), so it keeps no queue that could overflow; it reads what it needs by
    position with :meth:`Hub.snapshot` (and from the store what was let go).
    """

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.wakeup = asyncio.Event()

    def _offer(self, frames: list[Frame]) -> None:
        self.wakeup.set()

    def _finish(self, end_text: str) -> None:
        self.wakeup.set()


class Hub:
    """Frames of one session so far, plus the subscribers waiting for more.

    ``publish`` and ``close`` are called from the session's worker thread;
    ``subscribe`` and ``unsubscribe`` from an event loop. A subscriber gets the
    backlog and every later frame exactly once, in order.

    Frames already committed to the store are let go (:meth:`persisted`): a
    late subscriber reads those ``n_stored`` first frames from the store, then
    the in-memory rest, so a long session does not hold all its frames twice.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frames: list[Frame] = []
        self._n_stored = 0
        self._subscribers: set[Subscriber] = set()
        self._end_watchers: set[Watcher] = set()  # woken by the end only
        self._end: str | None = None

    @property
    def n_frames(self) -> int:
        """How many episode frames were published."""
        return self._n_stored + len(self._frames)

    def subscribe(self, limit: int) -> tuple[int, list[Frame], Subscriber]:
        """Register a subscriber on the running loop.

        Returns
        -------
        n_stored : int
            How many first frames to read from the store.
        backlog : list of Frame
            The frames after those, still in memory. Make each one's ``live`` text as it
            is sent: made all at once, a long backlog's texts would hold up the event loop
            (up to 200 frames, at 69–237 µs each).
        subscriber : Subscriber
            Gets every later frame, then the end frame.
        """
        sub = Subscriber(asyncio.get_running_loop(), limit)
        with self._lock:
            n_stored, backlog = self._n_stored, list(self._frames)
            if self._end is not None:
                sub._finish(self._end)
            else:
                self._subscribers.add(sub)
        return n_stored, backlog, sub

    def watch(self) -> Watcher:
        """Register a :class:`Watcher` on the running loop (forget it with ``unsubscribe``)."""
        watcher = Watcher(asyncio.get_running_loop())
        with self._lock:
            if self._end is None:
                self._subscribers.add(watcher)  # type: ignore[arg-type]  # same two callbacks
        return watcher

    def watch_end(self) -> Watcher:
        """A :class:`Watcher` on the running loop woken once, by the end, not by each frame
        (already set if the session has ended; forget it with ``unsubscribe``)."""
        watcher = Watcher(asyncio.get_running_loop())
        with self._lock:
            if self._end is None:
                self._end_watchers.add(watcher)
            else:
                watcher.wakeup.set()
        return watcher

    def snapshot(self, after: int, limit: int | None = None) -> tuple[int, list[str], str | None]:
        """(n_stored, the texts of the in-memory frames after position ``after`` (at most
        ``limit``), the end frame or None).

        Positions count published frames from 1 (a session's episode indices). Frames up
        to ``n_stored`` are in the store only; the list starts at ``max(after, n_stored) + 1``.
        """
        with self._lock:
            skip = max(0, after - self._n_stored)
            frames = self._frames[skip:] if limit is None else self._frames[skip:skip + limit]
            n_stored, end = self._n_stored, self._end
        return n_stored, [frame.text for frame in frames], end

    def persisted(self, n: int) -> None:
        """The first ``n`` frames are committed to the store: stop holding them."""
        with self._lock:
            drop = min(n - self._n_stored, len(self._frames))
            if drop > 0:
                del self._frames[:drop]
                self._n_stored += drop

    def unsubscribe(self, sub: Subscriber | Watcher) -> None:
        """Forget a subscriber (idempotent)."""
        with self._lock:
            self._subscribers.discard(sub)
            if isinstance(sub, Watcher):
                self._end_watchers.discard(sub)

    def publish(self, *frames: Frame | str) -> None:
        """Hand frames to every subscriber, in order (thread-safe, never blocks on a reader).

        Frames published together wake each subscriber's loop once. A frame that has live
        subscribers gets its ``live`` text made here, on the publishing thread, rather than
        on their event loop; one nobody reads yet stays unmade.
        """
        items: list[Frame] = [_Text(f) if isinstance(f, str) else f for f in frames]
        with self._lock:
            if self._end is not None or not items:
                return
            read = any(isinstance(sub, Subscriber) for sub in self._subscribers)
        if read:
            for item in items:
                item.live  # noqa: B018  (made now, once, for every subscriber)
        with self._lock:
            if self._end is not None:
                return
            self._frames.extend(items)
            self._schedule("_offer", items)

    def close(self, end_text: str) -> None:
        """Send the final frame to everyone; later subscribers get it straight away."""
        with self._lock:
            if self._end is not None:
                return
            self._end = end_text
            self._schedule("_finish", end_text)
            self._subscribers.clear()
            for watcher in self._end_watchers:
                with contextlib.suppress(RuntimeError):  # that watcher's loop is closed
                    watcher.loop.call_soon_threadsafe(watcher.wakeup.set)
            self._end_watchers.clear()

    def _schedule(self, method: str, text: list[Frame] | str) -> None:
        dead = []
        for sub in self._subscribers:
            try:
                sub.loop.call_soon_threadsafe(getattr(sub, method), text)
            except RuntimeError:  # that subscriber's loop is closed
                dead.append(sub)
        for sub in dead:
            self._subscribers.discard(sub)


class Draining:
    """The server is shutting down: every wake-up registered here is set, so the requests
    waiting on them (``?wait=`` of a session's ``GET`` or ``POST``) answer now instead of
    holding up the shutdown, which waits for every request in flight. Used on the event
    loop only.
    """

    def __init__(self) -> None:
        self.started = False
        self._wakeups: set[asyncio.Event] = set()

    def add(self, wakeup: asyncio.Event) -> None:
        """Set ``wakeup`` when the shutdown starts (at once if it has)."""
        if self.started:
            wakeup.set()
        else:
            self._wakeups.add(wakeup)

    def discard(self, wakeup: asyncio.Event) -> None:
        self._wakeups.discard(wakeup)

    def start(self) -> None:
        """The shutdown starts: wake everyone registered, and everyone added later."""
        self.started = True
        for wakeup in self._wakeups:
            wakeup.set()
        self._wakeups.clear()


class StreamLimit:
    """Open streams per identity, at most ``limit`` each (a replay storm is refused).

    Used from the event loop; the lock makes it safe from threads as well.
    """

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self._open: dict[str, int] = {}
        self._lock = threading.Lock()

    def open(self, key: str) -> bool:
        """Count one more stream for ``key``; ``False`` (and nothing counted) past the limit."""
        with self._lock:
            n = self._open.get(key, 0)
            if n >= self.limit:
                return False
            self._open[key] = n + 1
            return True

    def close(self, key: str) -> None:
        with self._lock:
            n = self._open.get(key, 0) - 1
            if n > 0:
                self._open[key] = n
            else:
                self._open.pop(key, None)

    def count(self, key: str) -> int:
        with self._lock:
            return self._open.get(key, 0)
