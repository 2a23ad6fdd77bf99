"""Sending one WebSocket frame within a deadline, without a task per frame."""

from __future__ import annotations

import asyncio
import sys

from starlette.websockets import WebSocket


async def send_within(websocket: WebSocket, text: str, timeout: float) -> bool:
    """Send ``text``; ``False`` when it has not gone after ``timeout`` seconds.

    A client that stops reading fills its socket, then the server's send buffer, and the
    send waits. ``asyncio.wait_for`` would run each send as a task of its own, scheduled
    and awaited through the event loop: for a stream's 52 frames a session, most of what
    the loop did besides writing them. ``asyncio.timeout`` (Python 3.11) only arms a timer
    around the send, which returns at once into a socket with room.
    """
    try:
        if sys.version_info >= (3, 11):
            async with asyncio.timeout(timeout):
                await websocket.send_text(text)
        else:  # pragma: no cover - Python 3.10
            await asyncio.wait_for(websocket.send_text(text), timeout)
    except asyncio.TimeoutError:  # TimeoutError itself from 3.11 on
        return False
    return True
