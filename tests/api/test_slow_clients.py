"""Slow and half-open clients against a real ``pidlab serve`` (loopback only, bounded).

uvicorn on its own never times out a request that is still arriving: a client that
sends half a request line holds its connection forever. ``pidlab serve`` adds read
deadlines (PIDLAB_HEADER_TIMEOUT, PIDLAB_BODY_TIMEOUT) and a connection cap
(PIDLAB_MAX_CONNECTIONS).
"""

from __future__ import annotations

import selectors
import socket
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import httpx
import orjson
import pytest
from websockets.sync.client import connect

from .support import LONG_SESSION, ServerProcess

pytestmark = pytest.mark.slow

PARTIAL_REQUEST = b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nUser-Agent: slow"


@contextmanager
def half_open(port: int, count: int, payload: bytes = PARTIAL_REQUEST) -> Iterator[list[socket.socket]]:
    """``count`` loopback connections that each sent ``payload`` and then nothing."""
    socks: list[socket.socket] = []
    try:
        for _ in range(count):
            s = socket.create_connection(("127.0.0.1", port), timeout=30)
            s.sendall(payload)
            socks.append(s)
        yield socks
    finally:
        for s in socks:
            s.close()


def wait_closed_by_server(socks: list[socket.socket], seconds: float) -> tuple[int, list[bytes]]:
    """Read every socket until the server closes it; (how many closed, what was sent)."""
    sel = selectors.DefaultSelector()
    received: dict[socket.socket, bytes] = {}
    for s in socks:
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
        received[s] = b""
    closed = 0
    end = time.monotonic() + seconds
    while closed < len(socks) and time.monotonic() < end:
        for key, _ in sel.select(timeout=0.5):
            s = key.fileobj
            assert isinstance(s, socket.socket)
            try:
                chunk = s.recv(4096)
            except (ConnectionResetError, BrokenPipeError):
                chunk = b""
            if chunk:
                received[s] += chunk
            else:
                sel.unregister(s)
                closed += 1
    sel.close()
    return closed, list(received.values())


def test_half_open_connections_neither_block_nor_stay(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_HEADER_TIMEOUT="3").start()
    with half_open(server.port, 300) as socks:
        # An honest client is served while 300 requests hang half-sent.
        with httpx.Client(base_url=server.url, timeout=10) as honest:
            assert honest.get("/api/health").json()["status"] == "ok"
            assert honest.get("/api/plants").status_code == 200
        # The server closes every half-open connection itself (bounded wait), with a 408.
        closed, replies = wait_closed_by_server(socks, 60)
        assert closed == len(socks)
        assert all(r.startswith(b"HTTP/1.1 408 ") for r in replies)
    assert httpx.get(f"{server.url}/api/health", timeout=10).status_code == 200


def test_half_sent_body_is_cut(pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_BODY_TIMEOUT="1").start()
    head = (b"POST /api/simulations HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            b"Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{\"plant\": ")
    with half_open(server.port, 20, head) as socks:
        closed, _ = wait_closed_by_server(socks, 60)
        assert closed == len(socks)
    assert httpx.get(f"{server.url}/api/health", timeout=10).status_code == 200


def test_connection_cap_then_recovery(pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_MAX_CONNECTIONS="20", PIDLAB_HEADER_TIMEOUT="2").start()
    with half_open(server.port, 30) as socks:
        # Over the cap, a new request gets a quick 503 rather than waiting or crashing...
        assert httpx.get(f"{server.url}/api/health", timeout=10).status_code == 503
        closed, _ = wait_closed_by_server(socks, 60)
        assert closed == len(socks)
    # ...and once the deadline has closed the half-open ones, service is back.
    assert httpx.get(f"{server.url}/api/health", timeout=10).status_code == 200


def test_deadlines_do_not_cut_honest_connections(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_HEADER_TIMEOUT="1", PIDLAB_BODY_TIMEOUT="1").start()
    with httpx.Client(base_url=server.url, timeout=30) as client:
        # a kept-alive connection idle past the header deadline (within keep-alive) is fine
        assert client.get("/api/health").status_code == 200
        time.sleep(1.5)
        assert client.get("/api/health").status_code == 200
        # a WebSocket stream lives on past both deadlines and ends with its end frame
        long = {**LONG_SESSION, "max_episodes": 200, "scenario": {"duration": 900.0}}
        sid = client.post("/api/sessions", json=long).json()["id"]
        with connect(f"{server.ws}/api/sessions/{sid}/stream", open_timeout=30) as ws:
            first = orjson.loads(ws.recv(timeout=60))
            time.sleep(2.5)
            client.post(f"/api/sessions/{sid}/stop")
            frames = [first] + [orjson.loads(m) for m in ws]
        assert frames[-1]["type"] == "end"
