"""``GET /api/sessions/{id}?wait=``: a read that waits for the session's end, against real
servers (in a thread, and ``pidlab serve`` processes for the shutdown and the attacks)."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from typing import Any

import httpx
import pytest

from pidlab.client import AsyncClient, Client
from pidlab.contract.limits import MAX_READ_WAIT

from .support import ACTIVE, LONG_SESSION, LiveServer, ServerProcess, deadline_loop


def _plant(n: int) -> dict[str, Any]:
    """A stable n-state chain, two inputs and outputs on its first two states."""
    a = [[-1.0 if i == j else (0.3 if j == i + 1 else 0.0) for j in range(n)] for i in range(n)]
    b = [[1.0 if i == 0 else 0.0, 1.0 if i == 1 else 0.0] for i in range(n)]
    c = [[1.0 if j == i else 0.0 for j in range(n)] for i in range(2)]
    return {"type": "state-space", "A": a, "B": b, "C": c, "dt": 0.01}


#: A session that computes for tens of seconds (200 episodes of 90001 samples, 50 states):
#: it is still running whenever a test looks, until the test stops it.
HEAVY = {**LONG_SESSION, "plant": _plant(50), "jacobian": None, "max_episodes": 200,
         "scenario": {"duration": 900.0}}


def started(client: httpx.Client, body: dict[str, Any]) -> str:
    response = client.post("/api/sessions", json=body)
    assert response.status_code == 201, response.text
    return str(response.json()["id"])


def running(client: httpx.Client, session_id: str) -> None:
    """Until the session has run an episode (so it is surely running, not queued)."""
    for _ in deadline_loop(60):
        if client.get(f"/api/sessions/{session_id}").json()["episodes"]:
            return
    raise AssertionError("the session ran no episode within 60 s")


def timed_read(client: httpx.Client, session_id: str, wait: float) -> tuple[float, httpx.Response]:
    start = time.monotonic()
    response = client.get(f"/api/sessions/{session_id}", params={"wait": wait})
    return time.monotonic() - start, response


def test_a_read_that_waits_answers_with_the_ended_document(server: LiveServer) -> None:
    client = server.client()
    sid = started(client, {"plant": "catamaran"})
    first = client.get(f"/api/sessions/{sid}", params={"wait": MAX_READ_WAIT})
    assert first.status_code == 200
    doc = first.json()
    # the first read after the POST: without the wait it sees the session running
    assert doc["status"] == "max_episodes" and len(doc["episodes"]) == 52
    assert doc["comparison"] is not None
    assert client.get(f"/api/sessions/{sid}").json() == doc  # the same as a plain read after
    # an ended session: a wait answers at once, with the same document
    elapsed, again = timed_read(client, sid, MAX_READ_WAIT)
    assert again.json() == doc and elapsed < MAX_READ_WAIT / 3


def test_a_wait_that_runs_out_answers_with_the_session_as_it_is(server: LiveServer) -> None:
    client = server.client()
    sid = started(client, HEAVY)
    running(client, sid)
    elapsed, response = timed_read(client, sid, 0.5)
    assert response.status_code == 200 and response.json()["status"] == "running"
    assert elapsed >= 0.45  # it did wait (asyncio's timers may fire a hair early)
    # a read that waits while the session is stopped answers with the stopped session
    with ThreadPoolExecutor(max_workers=1) as pool:
        waiting = pool.submit(timed_read, server.client(cookies=client.cookies), sid,
                              MAX_READ_WAIT)
        time.sleep(0.3)
        assert client.post(f"/api/sessions/{sid}/stop").status_code == 200
        elapsed, response = waiting.result(60)
    assert response.json()["status"] == "stopped" and elapsed < MAX_READ_WAIT / 2


@pytest.mark.parametrize("wait", ["-1", str(MAX_READ_WAIT + 1), "soon", "nan", "inf"])
def test_a_bad_wait_is_refused_naming_the_query_field(client: httpx.Client, wait: str) -> None:
    sid = started(client, {"plant": "catamaran", "max_episodes": 2})
    response = client.get(f"/api/sessions/{sid}", params={"wait": wait})
    assert response.status_code == 422
    assert [e["loc"] for e in response.json()["detail"]] == [["query", "wait"]]
    response = client.post("/api/sessions", json={"plant": "catamaran"}, params={"wait": wait})
    assert response.status_code == 422
    assert [e["loc"] for e in response.json()["detail"]] == [["query", "wait"]]


def test_a_post_that_waits_answers_with_the_ended_document(server: LiveServer) -> None:
    """``POST ?wait=``: one request runs a session to its end; the answer is its document,
    the one a read gives, with the creation's 201."""
    client = server.client()
    response = client.post("/api/sessions", json={"plant": "catamaran"},
                           params={"wait": MAX_READ_WAIT})
    assert response.status_code == 201
    doc = response.json()
    assert doc["status"] == "max_episodes" and len(doc["episodes"]) == 52
    assert client.get(f"/api/sessions/{doc['id']}").json() == doc


def test_a_post_whose_wait_runs_out_answers_with_the_running_document(server: LiveServer
                                                                      ) -> None:
    client = server.client()
    start = time.monotonic()
    response = client.post("/api/sessions", json=HEAVY, params={"wait": 0.5})
    elapsed = time.monotonic() - start
    assert response.status_code == 201 and elapsed >= 0.45
    doc = response.json()
    assert doc["status"] in ("queued", "running") and "episodes" in doc and "request" in doc
    assert client.post(f"/api/sessions/{doc['id']}/stop").json()["status"] == "stopped"


def test_no_wait_for_a_session_one_may_not_see(serve: Callable[..., LiveServer]) -> None:
    """An unknown id, and (private sessions) someone else's running session: 404 at once,
    not after the wait (its length would tell the session exists and is running)."""
    server = serve(private_sessions=True)
    alice, bob = server.client(), server.client()
    sid = started(alice, HEAVY)
    running(alice, sid)
    elapsed, response = timed_read(bob, sid, MAX_READ_WAIT)
    assert response.status_code == 404 and elapsed < MAX_READ_WAIT / 3
    elapsed, response = timed_read(bob, "0" * 32, MAX_READ_WAIT)
    assert response.status_code == 404 and elapsed < MAX_READ_WAIT / 3
    assert alice.post(f"/api/sessions/{sid}/stop").status_code == 200


def test_the_python_client_waits_for_the_end_instead_of_polling(server: LiveServer) -> None:
    """``result()`` with a poll interval far longer than the session: it still returns as
    soon as the session ends, because each read waits for the end."""
    with Client(server.url) as client:
        handle = client.session({"plant": "catamaran"})
        with ThreadPoolExecutor(max_workers=1) as pool:
            doc = pool.submit(handle.result, timeout=60, poll=3600).result(60)
    assert doc["status"] not in ACTIVE and len(doc["episodes"]) == 52


def test_the_python_clients_run_gives_the_ended_document(server: LiveServer) -> None:
    """``Client.run`` and ``AsyncClient.run``: the session's ended document."""
    with Client(server.url) as client:
        doc = client.run({"plant": "catamaran", "max_episodes": 5})
    assert doc["status"] == "max_episodes" and len(doc["episodes"]) == 5

    async def main() -> dict[str, Any]:
        async with AsyncClient(server.url) as lab:
            return await lab.run({"plant": "catamaran", "max_episodes": 4}, timeout=60)

    with ThreadPoolExecutor(max_workers=1) as pool:  # a loop of its own (see tests/service)
        doc = pool.submit(lambda: asyncio.run(main())).result(60)
    assert doc["status"] == "max_episodes" and len(doc["episodes"]) == 4


# -- against real `pidlab serve` processes ------------------------------------------------
@pytest.mark.slow
def test_a_waiting_read_does_not_hold_up_the_shutdown(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    """uvicorn's shutdown waits for every request in flight; a read waiting 30 s for a
    heavy session's end answers at once instead, and the session is still stored as
    stopped by the shutdown."""
    server = pidlab_process().start()
    with httpx.Client(base_url=server.url, timeout=60) as client:
        sid = started(client, HEAVY)
        running(client, sid)
        with ThreadPoolExecutor(max_workers=1) as pool:
            waiting = pool.submit(timed_read, client, sid, MAX_READ_WAIT)
            time.sleep(1.0)  # the read is in, and waiting
            start = time.monotonic()
            assert server.terminate() in (0, -15)
            shutdown = time.monotonic() - start
            elapsed, response = waiting.result(60)
    assert response.status_code == 200 and response.json()["status"] == "running"
    assert elapsed < MAX_READ_WAIT / 2 and shutdown < MAX_READ_WAIT / 2
    again = pidlab_process().start()
    with httpx.Client(base_url=again.url, cookies=client.cookies, timeout=60) as client:
        doc = client.get(f"/api/sessions/{sid}").json()
        assert doc["status"] == "stopped" and "shut down" in doc["reason"]
    again.terminate()


@pytest.mark.slow
def test_waiting_reads_beyond_the_stream_limit_answer_at_once(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    """A hostile student opens waits by the dozen: each counts as one of their streams, so
    past ``PIDLAB_MAX_STREAMS`` a read answers at once (as without ``wait``), and a student
    rotating identities is held by ``PIDLAB_MAX_ADDRESS_STREAMS``."""
    server = pidlab_process(PIDLAB_MAX_STREAMS="2", PIDLAB_MAX_ADDRESS_STREAMS="3").start()
    with httpx.Client(base_url=server.url, timeout=60) as owner:
        sid = started(owner, HEAVY)
        running(owner, sid)
        cookies = owner.cookies
        with ThreadPoolExecutor(max_workers=3) as pool, ExitStack() as stack:
            clients = [stack.enter_context(httpx.Client(base_url=server.url, cookies=cookies,
                                                        timeout=60)) for _ in range(2)]
            held = [pool.submit(timed_read, c, sid, MAX_READ_WAIT) for c in clients]
            time.sleep(1.0)  # both reads are in, and waiting
            assert not any(f.done() for f in held)
            elapsed, response = timed_read(owner, sid, MAX_READ_WAIT)  # a third: at once
            assert elapsed < MAX_READ_WAIT / 3
            assert response.json()["status"] == "running"
            # another identity from the same address: one more place, then none
            other = stack.enter_context(httpx.Client(base_url=server.url, timeout=60))
            extra = pool.submit(timed_read, other, sid, MAX_READ_WAIT)
            rotated = stack.enter_context(httpx.Client(base_url=server.url, timeout=60))
            time.sleep(1.0)
            assert not extra.done()
            elapsed, response = timed_read(rotated, sid, MAX_READ_WAIT)  # the address is full
            assert elapsed < MAX_READ_WAIT / 3 and response.json()["status"] == "running"
            assert not any(f.done() for f in [*held, extra])  # the first three still wait
            assert owner.post(f"/api/sessions/{sid}/stop").status_code == 200
            for future in [*held, extra]:
                elapsed, response = future.result(60)
                assert response.json()["status"] == "stopped"
    # the places were given back: a new wait waits again
    with httpx.Client(base_url=server.url, cookies=cookies, timeout=60) as owner:
        sid = started(owner, HEAVY)
        running(owner, sid)
        elapsed, response = timed_read(owner, sid, 0.5)
        assert response.json()["status"] == "running" and elapsed >= 0.45
        owner.post(f"/api/sessions/{sid}/stop")
    server.terminate()


def test_many_waits_on_one_session_all_answer_at_its_end(server: LiveServer) -> None:
    """Reads waiting together, from several identities, each get the ended document."""
    owner = server.client()
    sid = started(owner, {**HEAVY, "max_episodes": 3})
    readers = [server.client() for _ in range(6)]
    got: list[dict[str, Any]] = []
    lock = threading.Lock()

    def read(c: httpx.Client) -> None:
        doc = c.get(f"/api/sessions/{sid}", params={"wait": MAX_READ_WAIT}).json()
        with lock:
            got.append(doc)

    threads = [threading.Thread(target=read, args=(c,)) for c in readers]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert len(got) == 6 and {d["status"] for d in got} == {"max_episodes"}
    assert all(d["episodes"] == got[0]["episodes"] for d in got)
