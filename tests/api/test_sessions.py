"""Learning sessions over HTTP and WebSocket: the paper's session, owners, stop, delete, export."""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import socket
from collections.abc import Callable
from datetime import datetime
from types import ModuleType
from typing import Any

import httpx
import numpy as np
import orjson
import pytest
from numpy.testing import assert_allclose
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from .support import (
    LONG_SESSION,
    REPO,
    LiveServer,
    deadline_loop,
    wait_until_done,
)


def _bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("pidlab_bench_learning_api",
                                                  REPO / "bench" / "learning.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def read_stream(server: LiveServer, session_id: str, **kwargs: Any) -> list[dict[str, Any]]:
    """Every frame of a session's stream, up to and including ``end``."""
    frames = []
    with connect(f"{server.ws}/api/sessions/{session_id}/stream", open_timeout=30,
                 **kwargs) as ws:
        for message in ws:
            frames.append(orjson.loads(message))
            if frames[-1]["type"] == "end":
                break
    return frames


def start(client: httpx.Client, body: dict[str, Any]) -> str:
    r = client.post("/api/sessions", json=body)
    assert r.status_code == 201, r.text
    created = r.json()
    assert created["status"] == "queued"
    return str(created["id"])


def test_paper_session_end_to_end(server: LiveServer) -> None:
    client = server.client()
    bench = _bench()
    sid = start(client, bench.PAPER_BODY)
    assert len(sid) >= 22  # ≥ 128 random bits in URL-safe base64
    frames = read_stream(server, sid)
    doc = wait_until_done(client, sid)

    # the same learning written as a plain numpy loop (bench/learning.py, docs/paper.md §2-3);
    # ten episodes of it (the loop is slow), gains carried over from episode to episode
    costs, kp, ki, kd = bench.numpy_reference_session(episodes=10)
    assert doc["status"] == "max_episodes" and isinstance(doc["reason"], str)
    assert [e["index"] for e in doc["episodes"]] == list(range(1, 53))
    assert_allclose([e["cost"] for e in doc["episodes"][:10]], costs, rtol=1e-7)
    tenth = doc["episodes"][9]["gains"]
    assert_allclose(tenth["Kp"], kp, rtol=1e-7)
    assert_allclose(tenth["Kd"], kd, rtol=1e-7)
    assert_allclose(tenth["Ki"], ki, atol=1e-12)
    all_costs = [e["cost"] for e in doc["episodes"]]
    assert all_costs[-1] < all_costs[0] / 10  # docs/paper.md §7: more than tenfold

    best = min(doc["episodes"], key=lambda e: e["cost"])
    assert doc["best_episode"] == best["index"]
    assert doc["comparison"] is not None
    pid, lqr = doc["comparison"]["pid"], doc["comparison"]["baseline"]
    assert all(p < b for p, b in zip(pid["iae"], lqr["iae"], strict=True))  # docs/paper.md §7
    assert doc["convergence"]["spectral_radius"] < 1
    assert doc["request"]["eta"] == 1.0 and doc["request"]["max_episodes"] == 52
    assert doc["mine"] is True
    created = datetime.fromisoformat(doc["created_at"].replace("Z", "+00:00"))
    assert created <= datetime.fromisoformat(doc["updated_at"].replace("Z", "+00:00"))

    # the stream: one frame per episode, same costs and gains, decimated finite trajectories
    episodes = [f for f in frames if f["type"] == "episode"]
    assert frames[-1] == {"type": "end", "status": doc["status"], "reason": doc["reason"]}
    assert [f["index"] for f in episodes] == list(range(1, 53))
    assert [f["cost"] for f in episodes] == [e["cost"] for e in doc["episodes"]]
    assert [f["gains"] for f in episodes] == [e["gains"] for e in doc["episodes"]]
    for f in episodes:
        assert 2 <= len(f["t"]) <= 1501 and len(f["y"]) == len(f["t"]) == len(f["u"])
        assert f["t"][0] == 0.0 and f["t"][-1] == pytest.approx(15.0)

    # a late subscriber gets the same frames (now from the store), then the end
    assert read_stream(server, sid) == frames


def test_request_document_round_trips(client: httpx.Client) -> None:
    first = wait_until_done(client, start(client, {"plant": "catamaran", "max_episodes": 3}))
    again = wait_until_done(client, start(client, first["request"]))
    assert again["request"] == first["request"]
    assert [e["cost"] for e in again["episodes"]] == [e["cost"] for e in first["episodes"]]
    plant = client.get("/api/plants/catamaran").json()
    scenario_doc = start(client, {"plant": "catamaran", "max_episodes": 1,
                                  "scenario": plant["default_scenario"]})
    assert wait_until_done(client, scenario_doc)["status"] == "max_episodes"


def test_owners_listing_and_permissions(server: LiveServer) -> None:
    alice, bob = server.client(), server.client()
    a1 = start(alice, {"plant": "catamaran", "max_episodes": 2})
    b1 = start(bob, {"plant": "quadruple-tank", "max_episodes": 2})
    a2 = start(alice, {"plant": "catamaran", "max_episodes": 2})
    for sid, c in ((a1, alice), (b1, bob), (a2, alice)):
        wait_until_done(c, sid)
    mine = alice.get("/api/sessions").json()
    assert [s["id"] for s in mine] == [a2, a1]  # newest first, own only
    assert all(s["mine"] and s["n_episodes"] == 2 for s in mine)
    assert mine[0]["plant"] == "catamaran" and mine[0]["best_cost"] is not None
    everyone = bob.get("/api/sessions", params={"all": 1}).json()
    assert [s["id"] for s in everyone] == [a2, b1, a1]
    assert [s["mine"] for s in everyone] == [False, True, False]
    assert everyone[0]["owner"] == mine[0]["owner"]
    # anyone holding the id may read, stream and export; only the owner stops or deletes
    assert bob.get(f"/api/sessions/{a1}").json()["mine"] is False
    assert bob.get(f"/api/sessions/{a1}/export").status_code == 200
    assert bob.post(f"/api/sessions/{a1}/stop").status_code == 403
    assert bob.delete(f"/api/sessions/{a1}").status_code == 403
    assert alice.delete(f"/api/sessions/{a1}").status_code == 204
    assert alice.get(f"/api/sessions/{a1}").status_code == 404
    assert [s["id"] for s in alice.get("/api/sessions").json()] == [a2]
    with pytest.raises(ConnectionClosed) as closed, \
            connect(f"{server.ws}/api/sessions/{a1}/stream") as ws:
        ws.recv()
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4404


def test_an_ended_sessions_document_is_kept_encoded_and_stays_true(server: LiveServer) -> None:
    """The second read of an ended session comes from the manager's cache of encoded
    documents: byte for byte the first, equal to the export (built afresh from the store),
    and still per reader (``mine``), renamed, owner-renamed and deleted as it happens."""
    alice, bob = server.client(), server.client()
    sid = start(alice, {"plant": "catamaran", "max_episodes": 3})
    wait_until_done(alice, sid)
    first, second = (alice.get(f"/api/sessions/{sid}") for _ in range(2))
    assert first.content == second.content
    doc = orjson.loads(first.content)
    assert doc["status"] == "max_episodes" and len(doc["episodes"]) == 3 and doc["mine"] is True
    exported = orjson.loads(alice.get(f"/api/sessions/{sid}/export").content)
    assert exported == doc
    assert list(exported) == list(doc)  # the same keys in the same order
    theirs = orjson.loads(bob.get(f"/api/sessions/{sid}").content)
    assert theirs["mine"] is False and {**theirs, "mine": True} == doc
    assert alice.patch(f"/api/sessions/{sid}", json={"name": "run A"}).status_code == 200
    assert alice.get(f"/api/sessions/{sid}").json()["name"] == "run A"
    assert alice.put("/api/me", json={"name": "Alice"}).status_code == 200
    assert bob.get(f"/api/sessions/{sid}").json()["owner"] == "Alice"
    assert alice.delete(f"/api/sessions/{sid}").status_code == 204
    assert bob.get(f"/api/sessions/{sid}").status_code == 404


def test_export_json_and_csv(client: httpx.Client) -> None:
    sid = start(client, {"plant": "catamaran", "max_episodes": 5})
    doc = wait_until_done(client, sid)

    r = client.get(f"/api/sessions/{sid}/export", params={"format": "json"})
    assert r.status_code == 200 and r.headers["content-disposition"].startswith("attachment")
    assert ".json" in r.headers["content-disposition"]
    assert orjson.loads(r.content) == doc

    r = client.get(f"/api/sessions/{sid}/export", params={"format": "csv"})
    assert r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(r.text)))
    header = rows[0]
    assert header[:2] == ["index", "cost"]
    assert header[2:6] == ["Kp[0][0]", "Kp[0][1]", "Kp[1][0]", "Kp[1][1]"]
    assert len(header) == 2 + 3 * 4 and header[-1] == "Kd[1][1]"
    assert len(rows) == 1 + len(doc["episodes"])
    for row, ep in zip(rows[1:], doc["episodes"], strict=True):
        assert int(row[0]) == ep["index"] and float(row[1]) == ep["cost"]
        values = dict(zip(header[2:], map(float, row[2:]), strict=True))
        for name in ("Kp", "Ki", "Kd"):
            for i in range(2):
                for j in range(2):
                    assert values[f"{name}[{i}][{j}]"] == ep["gains"][name][i][j]

    r = client.get(f"/api/sessions/{sid}/export", params={"format": "csv", "what": "trajectory"})
    assert r.status_code == 200
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0] == ["t", "y_heave", "y_pitch", "u_bow foil", "u_stern foil"]
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (1501, 5)
    assert_allclose(table[:, 0], np.arange(1501) * 0.01, atol=1e-9)
    # the comparison's fixed-gain run of the best gains, at full resolution: the same run
    # as POST /api/simulations with those gains (the learning episode adapted its gains)
    req = doc["request"]
    sim = client.post("/api/simulations", json={
        "plant": req["plant"], "scenario": req["scenario"],
        "controller": {"type": "pid", **doc["gains"]}}).json()
    assert_allclose(table[:, 1:3], sim["y"], rtol=1e-9, atol=1e-12)
    assert_allclose(table[:, 3:5], sim["u"], rtol=1e-9, atol=1e-9)


def read_stream_from(client: httpx.Client, sid: str) -> list[dict[str, Any]]:
    base = str(client.base_url).replace("http", "ws", 1).rstrip("/")
    frames = []
    with connect(f"{base}/api/sessions/{sid}/stream") as ws:
        for message in ws:
            frames.append(json.loads(message))
            if frames[-1]["type"] == "end":
                return frames
    return frames


def test_stop_a_running_session(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, LONG_SESSION)
    with connect(f"{server.ws}/api/sessions/{sid}/stream") as ws:
        first = orjson.loads(ws.recv())  # it is running
        assert first["type"] == "episode"
        r = client.post(f"/api/sessions/{sid}/stop")
        assert r.status_code == 200
        doc = r.json()
        assert doc["status"] == "stopped" and "stopped" in doc["reason"]
        assert 1 <= len(doc["episodes"]) < 1000
        frames = [orjson.loads(m) for m in ws]
    assert frames[-1] == {"type": "end", "status": "stopped", "reason": doc["reason"]}
    assert len([f for f in frames if f["type"] == "episode"]) + 1 == len(doc["episodes"])
    assert client.get(f"/api/sessions/{sid}").json()["status"] == "stopped"
    # stopping an ended session changes nothing
    assert client.post(f"/api/sessions/{sid}/stop").json()["status"] == "stopped"
    # the trajectory export of a stopped session is the fixed-gain run of its best gains so far
    assert client.get(f"/api/sessions/{sid}/export",
                      params={"format": "csv", "what": "trajectory"}).status_code == 200


def test_queue_stop_and_limits(serve: Callable[..., LiveServer]) -> None:
    server = serve(max_running=1, max_queued=1, max_per_user=2)
    alice, bob, carol = server.client(), server.client(), server.client()
    a = start(alice, LONG_SESSION)
    b = start(bob, LONG_SESSION)
    assert bob.get(f"/api/sessions/{b}").json()["status"] == "queued"
    health = alice.get("/api/health").json()
    assert (health["running"], health["queued"]) == (1, 1)
    r = carol.post("/api/sessions", json=LONG_SESSION)  # the queue is full
    assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
    assert "waiting" in r.json()["detail"]
    stopped = bob.post(f"/api/sessions/{b}/stop").json()  # a queued session stops at once
    assert stopped["status"] == "stopped" and stopped["episodes"] == []
    assert read_stream(server, b)[-1]["status"] == "stopped"
    c = start(alice, LONG_SESSION)  # alice: 2 running or queued, her limit
    r = alice.post("/api/sessions", json=LONG_SESSION)
    assert r.status_code == 429 and "at most 2" in r.json()["detail"]
    assert int(r.headers["retry-after"]) >= 1
    assert alice.delete(f"/api/sessions/{c}").status_code == 204  # deleting a queued one
    assert alice.get(f"/api/sessions/{c}").status_code == 404
    assert alice.post(f"/api/sessions/{a}/stop").json()["status"] == "stopped"
    assert alice.get("/api/health").json()["running"] == 0


def test_delete_a_running_session(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, LONG_SESSION)
    with connect(f"{server.ws}/api/sessions/{sid}/stream") as ws:
        ws.recv()
        assert client.delete(f"/api/sessions/{sid}").status_code == 204
        frames = [orjson.loads(m) for m in ws]
    assert frames[-1]["type"] == "end" and "deleted" in frames[-1]["reason"]
    assert client.get(f"/api/sessions/{sid}").status_code == 404
    for _ in deadline_loop(30):
        if client.get("/api/health").json()["running"] == 0:
            break
    assert client.get("/api/health").json()["running"] == 0
    assert server.app.state.store.sessions.episodes(sid) == []  # nothing written after the delete


def test_several_sessions_and_streams_at_once(serve: Callable[..., LiveServer]) -> None:
    server = serve(max_running=2)
    clients = [server.client() for _ in range(5)]
    ids = [start(c, {"plant": "catamaran", "max_episodes": 20}) for c in clients]
    streams = {sid: read_stream(server, sid) for sid in ids}
    for c, sid in zip(clients, ids, strict=True):
        doc = wait_until_done(c, sid)
        assert doc["status"] == "max_episodes"
        frames = streams[sid]
        assert [f["index"] for f in frames[:-1]] == list(range(1, 21))
        assert frames[-1]["status"] == "max_episodes"
    costs = {tuple(e["cost"] for e in wait_until_done(c, s)["episodes"])
             for c, s in zip(clients, ids, strict=True)}
    assert len(costs) == 1  # the same request gives the same session, whatever ran beside it


def test_slow_reader_is_dropped_without_slowing_others(serve: Callable[..., LiveServer]) -> None:
    server = serve(stream_queue_frames=64)
    # long episodes (19901 samples each): producing a frame costs far more than reading one,
    # and 64 frames of slack let the live reader ride out a busy machine; 1000 frames of
    # ~16 kB are several times what the slow reader's socket buffers can hold
    body = {**LONG_SESSION, "max_episodes": 1000, "scenario": {"duration": 199.0}}
    client = server.client()
    sid = start(client, body)
    url = f"{server.ws}/api/sessions/{sid}/stream"
    # the slow client reads one frame, then nothing: its small socket buffer fills, then
    # the server's send buffer (a few MB), then its queue of 64 frames on the server.
    # (No keep-alive pings from this client: it would give up on a pong stuck behind
    # the frames it does not read.)
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16384)
    sock.connect(("127.0.0.1", int(server.url.rsplit(":", 1)[1])))
    with connect(url, sock=sock, max_queue=1, ping_interval=None) as slow:
        slow.recv()
        fast = read_stream(server, sid)  # meanwhile another reader gets every frame, live
        assert len(fast) == 1001 and fast[-1]["status"] == "max_episodes"
        doc = wait_until_done(client, sid)  # and the session ran to its end unhindered
        assert len(doc["episodes"]) == 1000
        received = 1
        with pytest.raises(ConnectionClosed) as closed:
            for _ in slow:
                received += 1
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1013
    assert "too slow" in closed.value.rcvd.reason
    assert received < 1000
    assert read_stream(server, sid) == fast  # reconnecting catches up from the store


def test_client_leaving_mid_stream_does_not_stop_the_session(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, {**LONG_SESSION, "max_episodes": 300})
    with connect(f"{server.ws}/api/sessions/{sid}/stream") as ws:
        for _ in range(3):
            ws.recv()
    doc = wait_until_done(client, sid)
    assert doc["status"] == "max_episodes" and len(doc["episodes"]) == 300
    assert client.get("/api/health").json()["status"] == "ok"


def test_websocket_origin_check(serve: Callable[..., LiveServer]) -> None:
    server = serve(allowed_origins=("https://lab.example.org",))
    client = server.client()
    sid = start(client, {"plant": "catamaran", "max_episodes": 2})
    wait_until_done(client, sid)
    url = f"{server.ws}/api/sessions/{sid}/stream"
    host = server.url.split("//")[1]
    for origin in (f"http://{host}", "https://lab.example.org", None):
        frames = read_stream(server, sid, origin=origin) if origin else read_stream(server, sid)
        assert frames[-1]["type"] == "end"
    for hostile in ("http://evil.example", "null", f"http://{host}.evil.example"):
        with pytest.raises(Exception) as refused, connect(url, origin=hostile) as ws:
            ws.recv()
        assert "403" in str(refused.value)


def test_finished_sessions_survive_a_restart(serve: Callable[..., LiveServer]) -> None:
    first = serve()
    client = first.client()
    sid = start(client, {"plant": "catamaran", "max_episodes": 4})
    doc = wait_until_done(client, sid)
    cookies = dict(client.cookies)
    first.stop()  # one server per data dir: the next one takes over the folder
    second = serve()  # a new server on the same data dir
    again = second.client(cookies=cookies)
    assert again.get(f"/api/sessions/{sid}").json() == doc
    assert [s["id"] for s in again.get("/api/sessions").json()] == [sid]  # still the owner
