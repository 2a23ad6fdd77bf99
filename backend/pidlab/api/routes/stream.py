"""``/api/sessions/{id}/stream``: episode frames over a WebSocket, then one ``end`` frame.

Episode frames are stored with the gains at their samples for the paced stream's step
frames (``pacing.episode_text``); this stream sends them without.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import APIRouter, WebSocket
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers
from starlette.websockets import WebSocketDisconnect

from pidlab.api import paced_stream
from pidlab.api.middleware import IDENTITY_SCOPE_KEY
from pidlab.api.sending import send_within
from pidlab.core.errors import ParameterError
from pidlab.service.hub import Hub, StreamLimit, Subscriber, SubscriberDropped
from pidlab.service.identity import Identity
from pidlab.service.pacing import episode_text
from pidlab.service.sessions import SessionManager, end_frame
from pidlab.service.settings import Settings

log = logging.getLogger("pidlab.stream")
router = APIRouter(prefix="/api/sessions", tags=["stream"])

CLOSE_BAD_QUERY = 4400  # like HTTP 400: a query parameter (pace, episode) is malformed
CLOSE_UNAUTHORIZED = 4401
CLOSE_FORBIDDEN_ORIGIN = 4403
CLOSE_NOT_FOUND = 4404
CLOSE_TOO_SLOW = 1013  # "try again later": reconnecting replays the episodes so far
CLOSE_TOO_MANY = 4429  # like HTTP 429: this identity has too many streams open


def origin_allowed(headers: Headers, settings: Settings) -> bool:
    """Same-origin (the Host the client used, http or https) or a configured origin.

    A client that sends no Origin (a script, not a browser) is let in: the check
    exists to stop other web sites from reading a session through a visitor's browser.
    """
    origin = headers.get("origin")
    if origin is None:
        return True
    origin = origin.strip().rstrip("/").lower()
    host = headers.get("host", "").strip().lower()
    if host and origin in (f"http://{host}", f"https://{host}"):
        return True
    return origin in settings.allowed_origins


async def _wait_disconnect(websocket: WebSocket) -> None:
    """Return when the client goes away (whatever it sends is ignored)."""
    while True:
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return


class _ClientGone(Exception):
    pass


class _TooSlow(Exception):
    pass


async def _send(websocket: WebSocket, text: str, timeout: float) -> None:
    """Send one frame within ``timeout`` seconds, then let other tasks run.

    A client that stops reading fills its socket and then the server's send
    buffer; the send then waits, and after ``timeout`` the stream is given up
    (:class:`_TooSlow`) instead of holding the connection and its memory forever.
    A send into a socket with room returns without yielding; writing a backlog
    of frames back to back would hold everyone else up, hence the ``sleep(0)``.
    """
    if not await send_within(websocket, text, timeout):
        raise _TooSlow
    await asyncio.sleep(0)


async def _replay(websocket: WebSocket, manager: SessionManager, session_id: str, count: int,
                  gone: asyncio.Task[None], timeout: float) -> None:
    """Send the first ``count`` stored frames (all if negative), one page in memory at a time."""
    pages = manager.store.sessions.frame_pages(session_id, count=count)
    while True:
        page = await run_in_threadpool(next, pages, None)
        if page is None:
            return
        for _, text in page:
            if gone.done():
                raise _ClientGone
            await _send(websocket, episode_text(text), timeout)


async def _next(sub: Subscriber, gone: asyncio.Task[None]) -> tuple[str, bool]:
    """The subscriber's next frame, or :class:`_ClientGone` once the client has left."""
    if gone.done():
        raise _ClientGone
    ready = sub.ready()  # a frame waiting already: no task to wait for it
    if ready is not None:
        return ready
    getter = asyncio.ensure_future(sub.next())
    done, _ = await asyncio.wait({getter, gone}, return_when=asyncio.FIRST_COMPLETED)
    if getter in done:
        return getter.result()
    getter.cancel()
    raise _ClientGone


@router.websocket("/{session_id}/stream")
async def stream(websocket: WebSocket, session_id: str) -> None:
    """Episodes so far, then each new one as it finishes, then ``end``; then close."""
    app = websocket.app
    settings: Settings = app.state.settings
    manager: SessionManager = app.state.manager
    if not origin_allowed(websocket.headers, settings):
        await websocket.close(code=CLOSE_FORBIDDEN_ORIGIN, reason="cross-site origin refused")
        return
    identity: Identity = websocket.scope[IDENTITY_SCOPE_KEY]
    await websocket.accept()
    if not identity.authorized:
        await websocket.close(code=CLOSE_UNAUTHORIZED, reason="this server needs the access code")
        return
    if settings.private_sessions and not identity.instructor:  # only one's own (issue 12)
        owner = await run_in_threadpool(manager.store.sessions.owner, session_id)
        if owner is not None and owner != identity.id:
            await websocket.close(code=CLOSE_NOT_FOUND, reason="no session with this id")
            return
    query = websocket.query_params
    paced: paced_stream.Options | None = None
    if "pace" in query or "episode" in query:
        try:
            paced = paced_stream.options(query.get("pace"), query.get("episode"))
        except ParameterError as err:
            await websocket.close(code=CLOSE_BAD_QUERY,
                                  reason=err.msg.encode()[:120].decode(errors="ignore"))
            return
    limit: StreamLimit = app.state.streams
    if not limit.open(identity.id):
        await websocket.close(code=CLOSE_TOO_MANY, reason=f"too many open streams (at most "
                              f"{limit.limit} per person); close another one first")
        return
    per_address: StreamLimit = app.state.address_streams
    if not per_address.open(identity.address):
        limit.close(identity.id)
        await websocket.close(code=CLOSE_TOO_MANY, reason=f"too many open streams from your "
                              f"network address (at most {per_address.limit}); try again soon")
        return
    control = paced_stream.Control(paced.pace) if paced is not None else None
    gone = asyncio.ensure_future(_wait_disconnect(websocket) if control is None
                                 else paced_stream.read_controls(websocket, control))
    try:
        active = manager.active(session_id)
        if paced is not None and control is not None:
            await paced_stream.stream_paced(websocket, manager, session_id, active, paced,
                                            control, gone, settings.stream_send_timeout)
        elif active is not None:
            await _stream_live(websocket, manager, session_id, active.hub, gone, settings)
        else:
            await _stream_stored(websocket, manager, session_id, gone, settings)
    except (_ClientGone, paced_stream.ClientGone, WebSocketDisconnect):
        pass
    except (_TooSlow, paced_stream.TooSlow):
        log.info("stream %s: a send took over %g s; closing", session_id[:8],
                 settings.stream_send_timeout)
        with contextlib.suppress(OSError, RuntimeError, WebSocketDisconnect):  # gone or stuck
            await asyncio.wait_for(websocket.close(code=CLOSE_TOO_SLOW, reason="too slow"), 1.0)
    except RuntimeError as exc:  # sending on a socket the client already closed
        log.debug("stream %s ended: %s", session_id[:8], exc)
    finally:
        limit.close(identity.id)
        per_address.close(identity.address)
        gone.cancel()
        with contextlib.suppress(BaseException):  # deliberate: how the cancelled helper ended
            await gone


async def _stream_live(websocket: WebSocket, manager: SessionManager, session_id: str,
                       hub: Hub, gone: asyncio.Task[None], settings: Settings) -> None:
    timeout = settings.stream_send_timeout
    n_stored, backlog, sub = hub.subscribe(settings.stream_queue_frames)
    try:
        if n_stored:
            await _replay(websocket, manager, session_id, n_stored, gone, timeout)
        for frame in backlog:
            if gone.done():
                return
            await _send(websocket, episode_text(frame.live), timeout)
        while True:
            try:
                text, is_end = await _next(sub, gone)
            except SubscriberDropped:
                await websocket.close(
                    code=CLOSE_TOO_SLOW,
                    reason=f"too slow: more than {settings.stream_queue_frames} episodes behind; "
                           "reconnect to catch up",
                )
                return
            await _send(websocket, text if is_end else episode_text(text), timeout)
            if is_end:
                await websocket.close()
                return
    finally:
        hub.unsubscribe(sub)


async def _stream_stored(websocket: WebSocket, manager: SessionManager, session_id: str,
                         gone: asyncio.Task[None], settings: Settings) -> None:
    row = await run_in_threadpool(manager.store.sessions.get, session_id)
    if row is None:
        await websocket.close(code=CLOSE_NOT_FOUND, reason="no session with this id")
        return
    timeout = settings.stream_send_timeout
    await _replay(websocket, manager, session_id, -1, gone, timeout)
    await _send(websocket, end_frame(row.status, row.reason), timeout)
    await websocket.close()
