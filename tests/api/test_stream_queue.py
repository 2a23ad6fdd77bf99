"""A queued session's place in line over its paced stream (``queue`` frames), against a real
``pidlab serve`` with one compute place: the positions are the ones ``GET /api/sessions/{id}``
reports, they come when the queue changes (not again and again), and the unpaced stream
stays as it was (episode and end frames only)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import httpx
import orjson
import pytest
from websockets.sync.client import ClientConnection, connect

from pidlab.api.paced_stream import QUEUE_RECHECK_SECONDS

from .support import LONG_SESSION, ServerProcess, deadline_loop

#: Waits in the queue: heavy enough not to take the express place.
HEAVY = {**LONG_SESSION, "max_episodes": 200, "scenario": {"duration": 900.0}}


def _chain(n: int) -> dict[str, Any]:
    """A stable n-state chain x_i' = -x_i + x_{i+1} driven at its end, output x_1 (gain 1)."""
    a = [[-1.0 if i == j else (1.0 if j == i + 1 else 0.0) for j in range(n)] for i in range(n)]
    b = [[1.0 if i == n - 1 else 0.0] for i in range(n)]
    c = [[1.0 if j == 0 else 0.0 for j in range(n)]]
    return {"type": "state-space", "A": a, "B": b, "C": c, "dt": 0.01}


#: Holds the only compute place for minutes unless stopped (50 states, 200 × 99 901 samples:
#: about half a second an episode on one core), so the queue changes only when a test says.
BLOCKER = {"plant": _chain(50), "max_episodes": 200, "tolerance": 1e-300, "patience": 1000,
           "eta": 1e-9, "jacobian": [[1.0]], "scenario": {"duration": 999.0}}


def start(client: httpx.Client, body: dict[str, Any]) -> str:
    r = client.post("/api/sessions", json=body)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def doc(client: httpx.Client, sid: str) -> dict[str, Any]:
    r = client.get(f"/api/sessions/{sid}")
    assert r.status_code == 200, r.text
    return dict(r.json())


def wait_status(client: httpx.Client, sid: str, status: str) -> None:
    for _ in deadline_loop(60, 0.05):
        if doc(client, sid)["status"] == status:
            return
    raise AssertionError(f"session {sid[:8]} never {status}")


def recv(ws: ClientConnection, seconds: float = 30) -> dict[str, Any]:
    return dict(orjson.loads(ws.recv(timeout=seconds)))


def test_the_place_in_line_arrives_over_the_paced_stream(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_MAX_RUNNING="1").start()
    with httpx.Client(base_url=server.url, timeout=60) as alice, \
            httpx.Client(base_url=server.url, timeout=60) as bob, \
            httpx.Client(base_url=server.url, timeout=60) as carol:
        a = start(alice, BLOCKER)  # holds the only place
        wait_status(alice, a, "running")
        b = start(bob, HEAVY)  # heavy (no express place): they wait, b first
        c = start(carol, HEAVY)
        assert doc(bob, b)["queue_position"] == 1
        assert doc(carol, c)["queue_position"] == 2

        # the unpaced stream of the same queued session, read to its end meanwhile
        plain: list[dict[str, Any]] = []

        def read_plain() -> None:
            with connect(f"{server.ws}/api/sessions/{c}/stream", open_timeout=30) as ws:
                for message in ws:
                    plain.append(orjson.loads(message))
                    if plain[-1]["type"] == "end":
                        return

        reader = threading.Thread(target=read_plain)
        reader.start()

        with connect(f"{server.ws}/api/sessions/{c}/stream?pace=lab", open_timeout=30) as ws:
            first = recv(ws)
            assert first["type"] == "start" and first["status"] == "queued"
            place = recv(ws)
            assert place == {"type": "queue", "status": "queued", "position": 2, "waiting": 2}
            assert doc(carol, c)["queue_position"] == place["position"]
            # nothing changes in the queue: nothing more is sent, even past the re-check
            with pytest.raises(TimeoutError):
                ws.recv(timeout=QUEUE_RECHECK_SECONDS + 1.5)

            assert bob.post(f"/api/sessions/{b}/stop").json()["status"] == "stopped"
            place = recv(ws)
            assert place == {"type": "queue", "status": "queued", "position": 1, "waiting": 1}
            assert doc(carol, c)["queue_position"] == place["position"]

            assert alice.post(f"/api/sessions/{a}/stop").json()["status"] == "stopped"
            left = recv(ws)  # the only place freed: c starts, and the stream says so at once
            assert left == {"type": "queue", "status": "running", "position": None, "waiting": 0}
            now = doc(carol, c)
            assert now["status"] == "running" and now["queue_position"] is None

            frame = recv(ws)  # then the session as usual: its first episode's steps
            assert frame["type"] == "step" and frame["episode"] == 1
            assert carol.post(f"/api/sessions/{c}/stop").json()["status"] == "stopped"
            ws.send(orjson.dumps({"skip": True}).decode())
            rest = [frame]
            while rest[-1]["type"] != "end":
                rest.append(recv(ws))
        assert rest[-1]["status"] == "stopped"
        assert {f["type"] for f in rest} <= {"step", "episode", "end"}
        assert rest[-1]["n_episodes"] >= 1

        reader.join(60)
        assert not reader.is_alive()
        assert plain[-1]["type"] == "end" and plain[-1]["status"] == "stopped"
        assert {f["type"] for f in plain} <= {"episode", "end"}  # no queue frame there


def test_a_session_stopped_while_queued_gets_no_running_frame(
        pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_MAX_RUNNING="1").start()
    with httpx.Client(base_url=server.url, timeout=60) as alice, \
            httpx.Client(base_url=server.url, timeout=60) as bob:
        a = start(alice, BLOCKER)
        wait_status(alice, a, "running")
        b = start(bob, HEAVY)
        with connect(f"{server.ws}/api/sessions/{b}/stream?pace=instant", open_timeout=30) as ws:
            assert recv(ws)["type"] == "start"
            assert recv(ws) == {"type": "queue", "status": "queued", "position": 1, "waiting": 1}
            assert bob.post(f"/api/sessions/{b}/stop").json()["status"] == "stopped"
            end = recv(ws)
        assert end["type"] == "end" and end["status"] == "stopped" and end["n_episodes"] == 0
        assert doc(bob, b)["queue_position"] is None
        # a reader of the running session gets no queue frame at all
        with connect(f"{server.ws}/api/sessions/{a}/stream?pace=instant", open_timeout=30) as ws:
            assert recv(ws)["type"] == "start"
            assert recv(ws)["type"] == "episode"
        assert alice.post(f"/api/sessions/{a}/stop").json()["status"] == "stopped"
