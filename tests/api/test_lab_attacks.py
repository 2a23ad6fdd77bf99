"""Issue 13's attacks on the session service, each against a real ``pidlab serve``.

Each test fails on the code before the fix: a second server on the same data directory,
a database write that froze ``/api/health`` and the streams, saved results without a
quota and a file that never shrank, replay storms without caps or send timeouts, cheap
reads queued behind heavy simulations, and a first-come-first-served queue.
"""

from __future__ import annotations

import socket
import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import httpx
import orjson
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from .support import LONG_SESSION, ServerProcess, deadline_loop, free_port, wait_until_done

pytestmark = pytest.mark.slow

#: A heavy session: 200 episodes of 90001 samples (seconds of one core).
HEAVY = {**LONG_SESSION, "max_episodes": 200, "scenario": {"duration": 900.0}}
#: A long simulation: 99 901 samples, about 9 MB of result.
BIG_SIMULATION = {"plant": "catamaran", "scenario": {"duration": 999.0}}


def _chain(n: int) -> dict[str, Any]:
    """A stable n-state chain x_i' = -x_i + x_{i+1}/2 driven at its end, output x_1."""
    a = [[-1.0 if i == j else (0.5 if j == i + 1 else 0.0) for j in range(n)] for i in range(n)]
    b = [[1.0 if i == n - 1 else 0.0] for i in range(n)]
    c = [[1.0 if j == 0 else 0.0 for j in range(n)]]
    return {"type": "state-space", "A": a, "B": b, "C": c, "dt": 0.01}


#: A simulation that computes for a while (50 states, 99 901 samples) but answers little.
HEAVY_SIMULATION = {"plant": _chain(50), "scenario": {"duration": 999.0}}


def stream_all(url: str, **kwargs: Any) -> list[dict[str, Any]]:
    with connect(url, open_timeout=30, **kwargs) as ws:
        return [orjson.loads(m) for m in ws]


def test_a_second_server_refuses_the_data_dir(
        pidlab_process: Callable[..., ServerProcess], tmp_path: Path) -> None:
    first = pidlab_process().start()
    second = subprocess.Popen(
        [sys.executable, "-m", "pidlab", "serve", "--port", str(free_port())],
        env=first.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
    )
    try:
        _, err = second.communicate(timeout=60)
    finally:
        if second.poll() is None:
            second.kill()
            second.wait(30)
    assert second.returncode != 0
    lines = [ln for ln in err.decode().splitlines() if ln.strip()]
    assert len(lines) == 1 and "in use by another pidlab server" in lines[0]
    assert str(first.proc.pid) in lines[0]  # type: ignore[union-attr]
    assert httpx.get(f"{first.url}/api/health", timeout=10).json()["status"] == "ok"
    first.terminate()
    again = pidlab_process().start()  # a clean stop lets the folder go
    again.terminate()


def test_health_and_streams_do_not_wait_for_a_blocked_write(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process().start()
    db = server.data_dir / "pidlab.sqlite3"
    with httpx.Client(base_url=server.url, timeout=60) as client:
        done = client.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 5}
                           ).json()["id"]
        wait_until_done(client, done)
        blocker = sqlite3.connect(db, isolation_level=None, timeout=30)
        blocker.execute("BEGIN IMMEDIATE")  # a long write holds the database
        answer: list[httpx.Response] = []
        poster = threading.Thread(target=lambda: answer.append(
            client.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 2})))
        poster.start()
        try:
            # the new session's row cannot be written now; everything else still answers
            with httpx.Client(base_url=server.url, timeout=5) as other:
                for _ in deadline_loop(3.0, 0.05):
                    assert other.get("/api/health").json()["status"] == "ok"
                frames = stream_all(f"{server.ws}/api/sessions/{done}/stream")
                assert frames[-1]["type"] == "end" and len(frames) == 6
                assert other.get(f"/api/sessions/{done}").status_code == 200
            assert poster.is_alive()  # the write really was blocked all along
        finally:
            blocker.execute("ROLLBACK")
            blocker.close()
            poster.join(60)
        assert answer and answer[0].status_code == 201
        wait_until_done(client, answer[0].json()["id"])
    server.terminate()


def _db_pages(db: Path) -> tuple[int, int]:
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30)
    try:
        pages = conn.execute("PRAGMA page_count").fetchone()[0]
        free = conn.execute("PRAGMA freelist_count").fetchone()[0]
        return int(pages), int(free)
    finally:
        conn.close()


def test_saved_results_have_a_quota_and_deletes_give_space_back(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_MAX_SAVED="4", PIDLAB_MAX_SAVED_BYTES="30000000").start()
    db = server.data_dir / "pidlab.sqlite3"
    with httpx.Client(base_url=server.url, timeout=120) as alice, \
            httpx.Client(base_url=server.url, timeout=120) as bob:
        ids = []
        for _ in range(3):  # 3 × ~9 MB
            r = alice.post("/api/simulations", params={"save": 1}, json=BIG_SIMULATION)
            assert r.status_code == 200, r.text
            ids.append(r.json()["id"])
        r = alice.post("/api/simulations", params={"save": 1}, json=BIG_SIMULATION)
        assert r.status_code == 413 and "MB" in r.json()["detail"]  # 4 × 9 MB > 30 MB
        small = {"plant": "catamaran"}
        assert alice.post("/api/simulations", params={"save": 1}, json=small).status_code == 200
        r = alice.post("/api/simulations", params={"save": 1}, json=small)
        assert r.status_code == 429 and "(4)" in r.json()["detail"]
        assert alice.post("/api/simulations", json=small).status_code == 200  # unsaved: fine
        assert bob.post("/api/simulations", params={"save": 1}, json=small).status_code == 200
        pages_full, _ = _db_pages(db)
        for rid in ids:
            assert alice.delete(f"/api/simulations/{rid}").status_code == 204
        pages_after, free_after = _db_pages(db)
        assert free_after < 100  # the freed pages were given back, not kept on a free list
        assert pages_after < pages_full / 2
        assert alice.post("/api/simulations", params={"save": 1}, json=small).status_code == 200
    server.terminate()


def _cookie(cookies: dict[str, str]) -> dict[str, str]:
    return {"Cookie": "; ".join(f"{k}={v}" for k, v in cookies.items())}


def _silent_stream(stack: ExitStack, server: ServerProcess, url: str,
                   cookies: dict[str, str]) -> Any:
    """A stream whose reader takes one frame and then reads nothing more."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16384)
    sock.connect(("127.0.0.1", server.port))
    ws = stack.enter_context(connect(url, sock=sock, max_queue=1, ping_interval=None,
                                     additional_headers=_cookie(cookies), open_timeout=30))
    ws.recv(timeout=30)
    return ws


def test_replay_storm_is_capped_and_silent_readers_are_dropped(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_MAX_STREAMS="2", PIDLAB_STREAM_SEND_TIMEOUT="2").start()
    with httpx.Client(base_url=server.url, timeout=60) as client:
        body = {**LONG_SESSION, "max_episodes": 300, "scenario": {"duration": 199.0}}
        sid = client.post("/api/sessions", json=body).json()["id"]
        doc = wait_until_done(client, sid, seconds=120)
        assert len(doc["episodes"]) == 300
        cookies = dict(client.cookies)
    url = f"{server.ws}/api/sessions/{sid}/stream"
    # two silent readers of ~5 MB of frames each, with one identity: its cap
    with ExitStack() as stack:
        silent = [_silent_stream(stack, server, url, cookies) for _ in range(2)]
        with pytest.raises(ConnectionClosed) as refused, \
                connect(url, additional_headers=_cookie(cookies), open_timeout=30) as third:
            third.recv(timeout=30)
        assert refused.value.rcvd is not None and refused.value.rcvd.code == 4429
        assert "too many open streams" in refused.value.rcvd.reason
        # another student is not affected by that cap
        assert stream_all(url)[-1]["type"] == "end"
        # the silent readers' sends time out and the server lets them go: the cap frees up
        for _ in deadline_loop(60, 0.2):
            try:
                with connect(url, additional_headers=_cookie(cookies), open_timeout=30) as probe:
                    probe.recv(timeout=30)
                break
            except ConnectionClosed:
                continue
        else:
            raise AssertionError("the silent streams were never dropped")
        for ws in silent:  # reading now: they were cut off before the end
            got = 1
            with pytest.raises(ConnectionClosed):
                for _ in ws:
                    got += 1
            assert got < 301
    assert httpx.get(f"{server.url}/api/health", timeout=10).json()["status"] == "ok"
    server.terminate()


def test_rotated_identities_cannot_open_streams_without_bound(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    """A replay storm from one machine rotating identities (a connection without cookies is
    a new identity each time) meets the per-address cap, and the cap frees when they close."""
    server = pidlab_process(PIDLAB_MAX_STREAMS="2", PIDLAB_MAX_ADDRESS_STREAMS="3").start()
    with httpx.Client(base_url=server.url, timeout=60) as client:
        body = {**LONG_SESSION, "max_episodes": 300, "scenario": {"duration": 199.0}}
        sid = client.post("/api/sessions", json=body).json()["id"]  # ~5 MB of frames
        wait_until_done(client, sid, seconds=120)
    url = f"{server.ws}/api/sessions/{sid}/stream"
    with ExitStack() as stack:
        for _ in range(3):  # three identities, one stream each
            _silent_stream(stack, server, url, {})
        with pytest.raises(ConnectionClosed) as refused, \
                connect(url, open_timeout=30) as fourth:
            fourth.recv(timeout=30)
        assert refused.value.rcvd is not None and refused.value.rcvd.code == 4429
        assert "network address" in refused.value.rcvd.reason
    # the silent ones closed: the address may stream again
    for _ in deadline_loop(30, 0.2):
        try:
            assert stream_all(url)[-1]["type"] == "end"
            break
        except ConnectionClosed:
            continue
    else:
        raise AssertionError("the address's streams were never released")
    server.terminate()


def test_plant_list_is_not_queued_behind_simulations(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process().start()
    finished: list[float] = []
    lock = threading.Lock()

    def simulate() -> None:
        # the answer's headers come once the computation is done (the body is ready);
        # uncompressed, so that what is counted is the computing, not gzip on the loop
        with httpx.Client(base_url=server.url, timeout=300) as c, \
                c.stream("POST", "/api/simulations", json=HEAVY_SIMULATION,
                         headers={"Accept-Encoding": "identity"}) as r:
            with lock:
                finished.append(time.monotonic())
            assert r.status_code == 200
            r.read()

    with httpx.Client(base_url=server.url, timeout=300) as c:
        assert c.post("/api/simulations", json=HEAVY_SIMULATION).status_code == 200  # warm
    threads = [threading.Thread(target=simulate) for _ in range(16)]
    for t in threads:
        t.start()
    time.sleep(3.0)  # let the sixteen reach the server and queue for the compute places
    with httpx.Client(base_url=server.url, timeout=300) as c:
        with lock:
            done_at_request = len(finished)
        r = c.get("/api/plants", headers={"Accept-Encoding": "identity"})
        with lock:
            done_before = len(finished)
    for t in threads:
        t.join(300)
    assert r.status_code == 200 and len(finished) == 16
    # FIFO behind the two compute places, the list would have come after all those queued
    # (about ten); on its own limiter, at most the two computing meanwhile finish first
    assert done_before - done_at_request <= 3, (done_at_request, done_before)
    server.terminate()


def test_fair_queue_against_a_real_server(pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_MAX_RUNNING="2", PIDLAB_MAX_OWNER_COST="1.5e8").start()
    with httpx.Client(base_url=server.url, timeout=60) as alice, \
            httpx.Client(base_url=server.url, timeout=60) as bob, \
            httpx.Client(base_url=server.url, timeout=60) as carol:
        a1 = alice.post("/api/sessions", json=HEAVY).json()["id"]
        for _ in deadline_loop(60):
            if alice.get(f"/api/sessions/{a1}").json()["status"] == "running":
                break
        a2 = alice.post("/api/sessions", json=HEAVY).json()["id"]
        # alice may not hold both places, although one is free: her second one waits
        doc = alice.get(f"/api/sessions/{a2}").json()
        assert doc["status"] == "queued" and doc["queue_position"] == 1
        r = alice.post("/api/sessions", json=HEAVY)  # a third would pass her work cap
        assert r.status_code == 429 and "states × samples" in r.json()["detail"]
        b1 = bob.post("/api/sessions", json=HEAVY).json()["id"]
        for _ in deadline_loop(60):
            if bob.get(f"/api/sessions/{b1}").json()["status"] == "running":
                break
        # both places are busy with heavy sessions; carol's light one does not wait
        c1 = carol.post("/api/sessions", json={"plant": "catamaran"}).json()["id"]
        assert wait_until_done(carol, c1)["status"] == "max_episodes"
        states = {s: alice.get(f"/api/sessions/{s}").json()["status"] for s in (a1, a2, b1)}
        assert states == {a1: "running", a2: "queued", b1: "running"}
        assert alice.get(f"/api/sessions/{a1}").json()["queue_position"] is None
        for c, s in ((alice, a2), (alice, a1), (bob, b1)):
            assert c.post(f"/api/sessions/{s}/stop").json()["status"] == "stopped"
    server.terminate()
