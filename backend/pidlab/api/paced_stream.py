"""The paced form of ``/api/sessions/{id}/stream`` (``?pace=...``): start, step, episode, end.

What is sent (docs/api.md, "Paced stream"): one ``start`` frame (the setup and the
baseline's run), then, while the session waits for a compute place, ``queue`` frames with
its place in line (at once, at each change, and once when it leaves the queue), then per
episode its ``step`` frames and its ``episode`` frame, then the diverging episode if there
was one (its steps and a ``diverged`` frame), then one ``end`` frame carrying the final
gains, the comparison and the fixed-gain runs. Frames come from the live session's memory
while it runs and from the store afterwards, read by position, so a paced reader lagging a
finished session by minutes holds no queue and no compute slot. The reader may send
control messages (``{"pause": true}``, ``{"pace": "10x"}``, ``{"skip": true}``) on the
same socket.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

import orjson
from fastapi import WebSocket
from starlette.concurrency import run_in_threadpool

from pidlab.api.sending import send_within
from pidlab.core.errors import ParameterError
from pidlab.core.learning import FRAME_POINTS
from pidlab.encoding import dumps, loads
from pidlab.service import pacing
from pidlab.service.pacing import Pace, parse_pace
from pidlab.service.sessions import LiveSession, QueuePlace, SessionManager
from pidlab.service.store.sessions import FRAME_PAGE

#: A waiting session's place is looked at again after this long even if the queue did not
#: change: with aging (service/scheduler.py) a heavy session may overtake a lighter one.
QUEUE_RECHECK_SECONDS = 5.0


class ClientGone(Exception):
    pass


class TooSlow(Exception):
    pass


@dataclass(frozen=True)
class Options:
    """The query of a paced stream: the pace, and one episode only (a replay) or all."""

    pace: Pace
    episode: int | None


def options(pace: str | None, episode: str | None) -> Options:
    """Parse the query; :class:`ParameterError` naming ``pace`` or ``episode``."""
    one: int | None = None
    if episode is not None:
        if not episode.strip().isdigit() or int(episode) < 1:
            raise ParameterError(f"episode {episode!r} must be a whole number from 1",
                                 ("episode",))
        one = int(episode)
    return Options(parse_pace(pace), one)


class Control:
    """What the reader asked for so far: the pace now, paused or not; ``version`` bumps."""

    def __init__(self, pace: Pace) -> None:
        self.pace = pace
        self.paused = False
        self.version = 0
        self.changed = asyncio.Event()

    def apply(self, message: Any) -> None:
        """One control message (a JSON object); anything else is ignored."""
        if not isinstance(message, dict):
            return
        if message.get("skip") is True:
            self.pace = parse_pace("instant")
            self.paused = False
        if isinstance(message.get("pace"), str):
            with contextlib.suppress(ParameterError):
                self.pace = parse_pace(message["pace"])
        if isinstance(message.get("pause"), bool):
            self.paused = message["pause"]
        self.version += 1
        self.changed.set()


async def read_controls(websocket: WebSocket, control: Control) -> None:
    """Apply the reader's control messages; return when it goes away."""
    while True:
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return
        text = message.get("text")
        if text:
            with contextlib.suppress(ValueError):
                control.apply(orjson.loads(text[:1000]))


async def _send(websocket: WebSocket, text: str, timeout: float, gone: asyncio.Task[None]) -> None:
    if gone.done():
        raise ClientGone
    if not await send_within(websocket, text, timeout):
        raise TooSlow
    await asyncio.sleep(0)


async def _wait(control: Control, gone: asyncio.Task[None], seconds: float | None) -> None:
    """Sleep up to ``seconds`` (forever if None), waking early on a control message."""
    control.changed.clear()
    changed = asyncio.ensure_future(control.changed.wait())
    try:
        await asyncio.wait({gone, changed}, timeout=seconds, return_when=asyncio.FIRST_COMPLETED)
    finally:
        changed.cancel()
    if gone.done():
        raise ClientGone


class _Pacer:
    """Delivers episodes at the reader's pace over one socket."""

    def __init__(self, websocket: WebSocket, control: Control, gone: asyncio.Task[None],
                 timeout: float, *, reference: list[float], duration: float) -> None:
        self.ws, self.control, self.gone, self.timeout = websocket, control, gone, timeout
        self.reference, self.duration = reference, duration
        self.loop = asyncio.get_running_loop()

    async def send(self, text: str) -> None:
        await _send(self.ws, text, self.timeout, self.gone)

    async def _unpaused(self) -> None:
        while self.control.paused:
            await _wait(self.control, self.gone, None)

    def _instant(self, index: int) -> bool:
        return self.control.pace.part(index).unit == "instant"

    async def steps(self, index: int, traj: dict[str, Any]) -> None:
        """The step frames of one episode, spread over its wall time at the current pace."""
        await self._unpaused()
        if self._instant(index):
            return
        t = traj.get("t", [])
        e = pacing.errors(traj.get("y", []), self.reference)
        span = pacing.span_of(t)
        wall = self.control.pace.wall_seconds(index, span, self.duration)
        ranges = pacing.chunks(len(t), wall)
        n = len(ranges)
        base, seen = self.loop.time(), self.control.version
        for j, (a, b) in enumerate(ranges):
            while True:
                if self.control.version != seen:  # paused, resumed or a new pace
                    await self._unpaused()
                    if self._instant(index):
                        return
                    seen = self.control.version
                    wall = self.control.pace.wall_seconds(index, span, self.duration)
                    base = self.loop.time() - j * wall / n
                delay = base + j * wall / n - self.loop.time()
                if delay <= 0:
                    break
                await _wait(self.control, self.gone, delay)
                if self.control.version == seen:
                    break
            await self.send(pacing.step_frame(index, traj, e, a, b, len(t)))
        while True:  # the episode closes when its wall time is up
            delay = base + wall - self.loop.time()
            if delay <= 0 or self._instant(index):
                return
            await _wait(self.control, self.gone, delay)
            if self.control.version != seen:
                await self._unpaused()
                seen = self.control.version
                if self._instant(index):
                    return
                wall = self.control.pace.wall_seconds(index, span, self.duration)
                base = self.loop.time() - wall  # the last step is out: close now


def _scenario_facts(summary: dict[str, Any]) -> tuple[list[float], float]:
    scenario = (summary.get("request") or {}).get("scenario") or {}
    reference = [float(r) for r in scenario.get("reference") or []]
    return reference, float(scenario.get("duration") or 0.0)


def _baseline(comparison: dict[str, Any] | None, reference: list[float]) -> dict[str, Any] | None:
    """The start frame's baseline run (from the comparison's ``baseline`` entry)."""
    base = (comparison or {}).get("baseline") or {}
    traj = base.get("trajectory")
    if traj is None:
        return None
    return {**(pacing.with_errors(traj, reference) or {}), "cost": base.get("cost"),
            "blew_up": base.get("blew_up"), "blew_up_reason": base.get("blew_up_reason")}


def _start_frame(session_id: str, status: str, pace: Pace, plant: Any, summary: dict[str, Any],
                 baseline: dict[str, Any] | None, max_episodes: int | None) -> str:
    convergence = dict(summary.get("convergence") or {})
    convergence.pop("measured", None)  # measured at the end: in the end frame
    return dumps({
        "type": "start", "id": session_id, "status": status, "pace": pace.text,
        "frame_points": FRAME_POINTS, "plant": plant, "request": summary.get("request"),
        "jacobian": summary.get("jacobian"), "probe": summary.get("probe"),
        "gradient": summary.get("gradient"), "convergence": convergence,
        "max_episodes": max_episodes, "baseline": baseline,
    }).decode()


def _live_start(s: LiveSession) -> tuple[str, dict[str, Any], dict[str, Any] | None]:
    """(status, summary, baseline) of a live session; computes the baseline run once."""
    with s.lock:
        status, summary = s.state.status.value, dict(s.buffer.summary)
    reference, _ = _scenario_facts(summary)
    compute = getattr(s.run, "baseline_trajectory", None)
    baseline = None
    if compute is not None:
        traj = compute()
        cost = traj.cost
        baseline = {**(pacing.with_errors(loads(dumps(traj.to_dict(FRAME_POINTS))), reference)
                       or {}),
                    "cost": cost if cost == cost and abs(cost) != float("inf") else None,
                    "blew_up": bool(traj.diverged), "blew_up_reason": traj.reason or None}
    return status, summary, baseline


def _end_frame(status: str, reason: str | None, summary: dict[str, Any], n_episodes: int,
               reference: list[float]) -> str:
    comparison = summary.get("comparison")
    if comparison:
        comparison = {**comparison}
        for name in ("pid", "baseline"):
            entry = comparison.get(name)
            if isinstance(entry, dict) and entry.get("trajectory") is not None:
                comparison[name] = {**entry,
                                    "trajectory": pacing.with_errors(entry["trajectory"], reference)}
    return dumps({
        "type": "end", "status": status, "reason": reason, "n_episodes": n_episodes,
        "gains": summary.get("gains"), "best_episode": summary.get("best_episode"),
        "best_cost": summary.get("best_cost"), "convergence": summary.get("convergence"),
        "comparison": comparison,
    }).decode()


async def _episodes(manager: SessionManager, session_id: str, live: LiveSession | None,
                    n_stored_total: int, control: Control, gone: asyncio.Task[None]
                    ) -> AsyncIterator[tuple[int, str]]:
    """(index, episode frame) in order: from the store, then the live session's memory."""
    hub = live.hub if live is not None else None
    watcher = hub.watch() if hub is not None else None
    pos = 0
    try:
        while True:
            if watcher is not None:
                watcher.wakeup.clear()
            if hub is not None:
                n_stored, memory, end = hub.snapshot(pos, FRAME_PAGE)
            else:
                n_stored, memory, end = n_stored_total, [], "stored"
            if pos < n_stored:
                texts = await run_in_threadpool(manager.store.sessions.frames, session_id,
                                                min(FRAME_PAGE, n_stored - pos), after=pos)
                if not texts:  # deleted meanwhile
                    return
            elif memory:
                texts = memory[:FRAME_PAGE]
            elif end is not None:
                return
            else:
                assert watcher is not None
                waiter = asyncio.ensure_future(watcher.wakeup.wait())
                try:
                    await asyncio.wait({gone, waiter}, return_when=asyncio.FIRST_COMPLETED)
                finally:
                    waiter.cancel()
                if gone.done():
                    raise ClientGone
                continue
            for text in texts:
                pos += 1
                yield pos, text
    finally:
        if hub is not None and watcher is not None:
            hub.unsubscribe(watcher)


def _queue_frame(place: QueuePlace) -> str:
    status = "queued" if place.position is not None else "running"
    return dumps({"type": "queue", "status": status, "position": place.position,
                  "waiting": place.waiting}).decode()


async def _queue(manager: SessionManager, session_id: str, pacer: _Pacer,
                 gone: asyncio.Task[None]) -> None:
    """While the session waits: its place now and at each change; once more when it starts.

    Nothing is asked per socket in a loop: the manager wakes the stream when a session
    joins, leaves or starts (:meth:`SessionManager.watch_queue`), and aging is looked at
    every :data:`QUEUE_RECHECK_SECONDS`. Returns at once for a session that is not waiting,
    and without a last frame for one that ends before it starts (its end frame follows).
    """
    if manager.queue_place(session_id).position is None:
        return
    watcher = manager.watch_queue()
    sent: QueuePlace | None = None
    try:
        while True:
            watcher.wakeup.clear()
            place = manager.queue_place(session_id)
            if place.position is None:
                if place.started:
                    await pacer.send(_queue_frame(place))
                return
            if place != sent:
                await pacer.send(_queue_frame(place))
                sent = place
            waiter = asyncio.ensure_future(watcher.wakeup.wait())
            try:
                await asyncio.wait({gone, waiter}, timeout=QUEUE_RECHECK_SECONDS,
                                   return_when=asyncio.FIRST_COMPLETED)
            finally:
                waiter.cancel()
            if gone.done():
                raise ClientGone
    finally:
        manager.unwatch_queue(watcher)


async def stream_paced(websocket: WebSocket, manager: SessionManager, session_id: str,
                       live: LiveSession | None, opts: Options, control: Control,
                       gone: asyncio.Task[None], timeout: float) -> None:
    """Start, the place in line while queued, paced episodes, the diverging one, end; close."""
    store = manager.store.sessions
    row = None
    if live is None:
        row = await run_in_threadpool(store.get, session_id)
        if row is None:
            await websocket.close(code=4404, reason="no session with this id")
            return
        reference, duration = _scenario_facts(row.summary)
        status, summary, plant = row.status, row.summary, row.plant
        baseline = _baseline(row.summary.get("comparison"), reference)
        n_total = row.n_episodes
    else:
        status, summary, baseline = await run_in_threadpool(_live_start, live)
        reference, duration = _scenario_facts(summary)
        plant, n_total = live.info.plant, 0
    request = summary.get("request") or {}
    n_max = request.get("max_episodes")
    pacer = _Pacer(websocket, control, gone, timeout, reference=reference, duration=duration)
    await pacer.send(_start_frame(session_id, status, opts.pace, plant, summary, baseline,
                                  n_max))
    if live is not None:
        await _queue(manager, session_id, pacer, gone)
    n_sent = 0
    async for index, text in _episodes(manager, session_id, live, n_total, control, gone):
        n_sent = index
        if opts.episode is not None and index != opts.episode:
            continue
        if not control.pace.instant or control.paused:  # else no need to read the frame
            await pacer.steps(index, orjson.loads(text))
        await pacer.send(pacing.episode_text(text))
    # the end: what the store has now (the manager commits the end before announcing it)
    if live is not None:
        row = await run_in_threadpool(store.get, session_id)
    if row is None:  # deleted while streaming: the hub's own end frame says so
        _, _, end = live.hub.snapshot(0) if live is not None else (0, [], None)
        if end is not None:
            await pacer.send(end)
        await websocket.close()
        return
    diverged = row.summary.get("diverged_episode")
    if diverged and opts.episode in (None, diverged.get("index")):
        traj = {"t": diverged.get("t", []), "y": diverged.get("y", []), "u": diverged.get("u", [])}
        await pacer.steps(int(diverged["index"]), traj)
        await pacer.send(dumps({"type": "diverged", **diverged,
                                "e": pacing.errors(traj["y"], reference)}).decode())
    await pacer.send(_end_frame(row.status, row.reason, row.summary, max(n_sent, row.n_episodes),
                                reference))
    await websocket.close()

