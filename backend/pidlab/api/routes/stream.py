"""``/api/sessions/{id}/stream``: episode frames over a WebSocket, then one ``end`` frame."""

from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import APIRouter, WebSocket
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers
from starlette.websockets import WebSocketDisconnect

from pidlab.api.middleware import IDENTITY_SCOPE_KEY
from pidlab.service.hub import Hub, Subscriber, SubscriberDropped
from pidlab.service.identity import Identity
from pidlab.service.sessions import SessionManager, end_frame
from pidlab.service.settings import Settings

log = logging.getLogger("pidlab.stream")
router = APIRouter(prefix="/api/sessions", tags=["stream"])

CLOSE_UNAUTHORIZED = 4401
CLOSE_FORBIDDEN_ORIGIN = 4403
CLOSE_NOT_FOUND = 4404
CLOSE_TOO_SLOW = 1013  # "try again later": reconnecting replays the episodes so far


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


async def _send(websocket: WebSocket, text: str) -> None:
    """Send one frame, then let other tasks run.

    A send into a socket with room returns without yielding; compressing and
    writing a backlog of frames back to back (uvicorn compresses on the event
    loop when the client offers permessage-deflate) would hold everyone else up.
    """
    await websocket.send_text(text)
    await asyncio.sleep(0)


class _ClientGone(Exception):
    pass


async def _next(sub: Subscriber, gone: asyncio.Task[None]) -> tuple[str, bool]:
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
    gone = asyncio.ensure_future(_wait_disconnect(websocket))
    try:
        active = manager.active(session_id)
        if active is not None:
            await _stream_live(websocket, manager, session_id, active.hub, gone, settings)
        else:
            await _stream_stored(websocket, manager, session_id)
    except (_ClientGone, WebSocketDisconnect):
        pass
    except RuntimeError as exc:  # sending on a socket the client already closed
        log.debug("stream %s ended: %s", session_id[:8], exc)
    finally:
        gone.cancel()
        with contextlib.suppress(BaseException):
            await gone


async def _stream_live(websocket: WebSocket, manager: SessionManager, session_id: str,
                       hub: Hub, gone: asyncio.Task[None], settings: Settings) -> None:
    n_stored, backlog, sub = hub.subscribe(settings.stream_queue_frames)
    try:
        stored = await run_in_threadpool(manager.store.sessions.frames, session_id, n_stored) \
            if n_stored else []
        for text in (*stored, *backlog):
            if gone.done():
                return
            await _send(websocket, text)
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
            await _send(websocket, text)
            if is_end:
                await websocket.close()
                return
    finally:
        hub.unsubscribe(sub)


async def _stream_stored(websocket: WebSocket, manager: SessionManager, session_id: str) -> None:
    row = await run_in_threadpool(manager.store.sessions.get, session_id)
    if row is None:
        await websocket.close(code=CLOSE_NOT_FOUND, reason="no session with this id")
        return
    frames = await run_in_threadpool(manager.store.sessions.frames, session_id)
    for text in frames:
        await _send(websocket, text)
    await websocket.send_text(end_frame(row.status, row.reason))
    await websocket.close()
