"""The paced session stream (``?pace=``) against a real server: frames, pacing, replay.

Timings are never asserted: a paced stream is checked by what it sends (monotone ``t``,
step chunks that add up to the episode frame), by what happens meanwhile (the session is
finished while the paced stream still delivers), and by bounded waits.
"""

from __future__ import annotations

import csv
import io
import json
import threading
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import orjson
import pytest
from numpy.testing import assert_allclose
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from .support import LONG_SESSION, LiveServer, deadline_loop, wait_until_done

REPO = Path(__file__).resolve().parents[2]
SHORT = {"plant": "catamaran", "max_episodes": 4}


def example(name: str) -> dict[str, Any]:
    body = json.loads((REPO / "examples" / name).read_text())
    body.pop("kind", None)
    return dict(body)


def start(client: httpx.Client, body: dict[str, Any]) -> str:
    r = client.post("/api/sessions", json=body)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def read(server: LiveServer, sid: str, query: str, *, on_frame: Any = None
         ) -> list[dict[str, Any]]:
    frames: list[dict[str, Any]] = []
    with connect(f"{server.ws}/api/sessions/{sid}/stream?{query}", open_timeout=30) as ws:
        for message in ws:
            frames.append(orjson.loads(message))
            if on_frame is not None:
                on_frame(ws, frames[-1])
            if frames[-1]["type"] == "end":
                break
    return frames


def by_episode(frames: list[dict[str, Any]]) -> dict[int, list[dict[str, Any]]]:
    out: dict[int, list[dict[str, Any]]] = {}
    for f in frames:
        if f["type"] == "step":
            out.setdefault(f["episode"], []).append(f)
    return out


def test_paced_frames_add_up_to_the_episodes(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, SHORT)
    frames = read(server, sid, "pace=60x")
    doc = wait_until_done(client, sid)
    kinds = [f["type"] for f in frames]
    assert kinds[0] == "start" and kinds[-1] == "end"
    assert set(kinds) == {"start", "step", "episode", "end"}
    episodes = [f for f in frames if f["type"] == "episode"]
    assert [f["index"] for f in episodes] == [e["index"] for e in doc["episodes"]]
    steps = by_episode(frames)
    reference = np.array(doc["request"]["scenario"]["reference"])
    for ep in episodes:
        chunks = steps[ep["index"]]
        # a 15 s episode at 60x takes 0.25 s: a few step frames (about 25 a second)
        assert 2 <= len(chunks) <= 10
        # the steps come before their episode frame and carry its samples, in order
        last_step = max(i for i, f in enumerate(frames) if f in chunks)
        assert last_step < frames.index(ep)
        t = [x for c in chunks for x in c["t"]]
        assert t == ep["t"] and all(b > a for a, b in zip(t, t[1:], strict=False))
        assert [r for c in chunks for r in c["y"]] == ep["y"]
        assert [r for c in chunks for r in c["u"]] == ep["u"]
        e = np.array([r for c in chunks for r in c["e"]])
        assert_allclose(e, reference - np.array(ep["y"]), rtol=1e-12, atol=1e-15)
        assert [c["start"] for c in chunks] == [0] + list(np.cumsum([len(c["t"]) for c in
                                                                     chunks])[:-1])
    end = frames[-1]
    assert end["status"] == doc["status"] and end["reason"] == doc["reason"]
    assert end["gains"] == doc["gains"] and end["best_episode"] == doc["best_episode"]
    assert end["comparison"]["pid"]["iae"] == doc["comparison"]["pid"]["iae"]


def test_start_frame_baseline_is_the_baseline_run(server: LiveServer) -> None:
    """The start frame's baseline is what ``POST /api/simulations`` gives for it."""
    client = server.client()
    sid = start(client, SHORT)
    frames = read(server, sid, "pace=instant")
    startf = frames[0]
    assert startf["type"] == "start" and startf["id"] == sid
    req = startf["request"]
    doc = wait_until_done(client, sid)
    assert req == doc["request"]
    assert startf["gradient"] == doc["gradient"] and startf["gradient"]["label"]
    sim = client.post("/api/simulations", json={"plant": req["plant"], "scenario": req["scenario"],
                                                "controller": req["baseline"]}).json()
    base = startf["baseline"]
    t_full = np.array(sim["t"])
    at = np.searchsorted(t_full, np.array(base["t"]) - 1e-9)
    assert_allclose(t_full[at], base["t"], atol=1e-9)
    assert_allclose(np.array(sim["y"])[at], base["y"], rtol=1e-6, atol=1e-9)
    assert_allclose(np.array(sim["u"])[at], base["u"], rtol=1e-6, atol=1e-6)
    # instant: no step frames
    assert "step" not in {f["type"] for f in frames}


def test_late_subscriber_and_replay_get_the_same_frames(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, LONG_SESSION)  # still running when the stream opens

    def stop_it(ws: Any, frame: dict[str, Any]) -> None:
        if frame["type"] == "start":
            assert client.post(f"/api/sessions/{sid}/stop").status_code == 200

    pace = "pace=80x:2,instant"  # two episodes at 80x, the rest at once
    live = read(server, sid, pace, on_frame=stop_it)
    assert wait_until_done(client, sid)["status"] == "stopped"
    replay = read(server, sid, pace)  # from SQLite now
    assert live[0]["status"] in ("queued", "running") and replay[0]["status"] == live[-1]["status"]
    assert {**live[0], "status": None} == {**replay[0], "status": None}
    assert live[1:] == replay[1:]
    assert {f["episode"] for f in live if f["type"] == "step"} == {1, 2}


def test_compute_slot_is_free_while_a_paced_stream_delivers(server: LiveServer) -> None:
    """The session finishes at full speed; the paced reader is still in its first episodes."""
    client = server.client()
    sid = start(client, {"plant": "catamaran", "max_episodes": 30})
    seen: dict[str, Any] = {}

    def check(ws: Any, frame: dict[str, Any]) -> None:
        if frame["type"] == "episode" and frame["index"] == 1 and not seen:
            seen["doc"] = wait_until_done(client, sid, 30)
            seen["health"] = client.get("/api/health").json()
            ws.send(json.dumps({"skip": True}))  # then the rest at once

    frames = read(server, sid, "pace=20x", on_frame=check)
    assert seen["doc"]["status"] in ("max_episodes", "converged")
    assert seen["health"]["running"] == 0 and seen["health"]["queued"] == 0
    episodes = [f["index"] for f in frames if f["type"] == "episode"]
    assert episodes == list(range(1, len(seen["doc"]["episodes"]) + 1))
    # after the skip (sent on episode 1's frame) no more step frames: at most the episode
    # being delivered when it arrived has some
    stepped = {f["episode"] for f in frames if f["type"] == "step"}
    assert 1 in stepped and max(stepped) <= 3 < len(episodes)


def test_a_paced_reader_does_not_hold_up_an_instant_one(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, {"plant": "catamaran", "max_episodes": 8})
    got: list[dict[str, Any]] = []
    with connect(f"{server.ws}/api/sessions/{sid}/stream?pace=1x", open_timeout=30) as slow:
        got.append(orjson.loads(slow.recv()))  # start
        got.append(orjson.loads(slow.recv()))  # the first step of episode 1
        fast = read(server, sid, "pace=instant")
        legacy = [orjson.loads(m) for m in _legacy(server, sid)]
        got.append(orjson.loads(slow.recv()))
    assert got[1]["type"] == "step" and got[1]["episode"] == 1
    assert got[2]["type"] == "step" and got[2]["episode"] == 1  # still at one second a second
    assert fast[-1]["type"] == "end" and len([f for f in fast if f["type"] == "episode"]) == 8
    # the stream without ?pace is today's: episode frames, then a short end frame
    assert {f["type"] for f in legacy} == {"episode", "end"}
    assert set(legacy[-1]) == {"type", "status", "reason"}


def _legacy(server: LiveServer, sid: str) -> list[str]:
    out = []
    with connect(f"{server.ws}/api/sessions/{sid}/stream", open_timeout=30) as ws:
        for message in ws:
            out.append(str(message))
    return out


def test_pause_and_resume(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, {"plant": "catamaran", "max_episodes": 2})
    wait_until_done(client, sid)
    with connect(f"{server.ws}/api/sessions/{sid}/stream?pace=5x", open_timeout=30) as ws:
        assert orjson.loads(ws.recv())["type"] == "start"
        assert orjson.loads(ws.recv())["type"] == "step"
        ws.send(json.dumps({"pause": True}))
        # at most one frame already on its way; then nothing while paused
        quiet = 0
        for _ in range(3):
            try:
                ws.recv(timeout=0.3)
            except TimeoutError:
                quiet += 1
        assert quiet >= 2
        ws.send(json.dumps({"pause": False, "pace": "instant"}))
        rest = [orjson.loads(m) for m in ws]
    assert rest[-1]["type"] == "end"
    assert [f["index"] for f in rest if f["type"] == "episode"] == [1, 2]


def test_diverging_episode_is_kept_and_streamed(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, example("paper-wave-10deg-diverges.json"))
    frames = read(server, sid, "pace=400x")
    doc = wait_until_done(client, sid)
    assert doc["status"] == "diverged"
    div = doc["diverged_episode"]
    assert div["index"] == len(doc["episodes"]) + 1
    assert f"episode {div['index']}" in doc["reason"] and div["reason"] in doc["reason"]
    # drawn up to where the guard tripped: the reason says when
    tripped = float(div["reason"].rsplit("t = ", 1)[1].split(" s")[0])
    assert div["t"][-1] <= tripped + 1e-9 and div["t"][-1] > tripped - 0.5
    kinds = [f["type"] for f in frames]
    assert kinds[-2:] == ["diverged", "end"]
    dframe = frames[-2]
    assert dframe["index"] == div["index"] and dframe["t"] == div["t"]
    steps = by_episode(frames)[div["index"]]
    assert [x for c in steps for x in c["t"]] == div["t"]
    assert frames[-1]["status"] == "diverged"


def test_replay_of_one_episode(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, SHORT)
    wait_until_done(client, sid)
    frames = read(server, sid, "pace=100x&episode=3")
    assert [f["index"] for f in frames if f["type"] == "episode"] == [3]
    assert {f["episode"] for f in frames if f["type"] == "step"} == {3}
    assert frames[0]["type"] == "start" and frames[-1]["type"] == "end"


@pytest.mark.parametrize(("query", "field"), [("pace=fast", "pace"), ("pace=0x", "pace"),
                                              ("pace=5x&episode=zero", "episode")])
def test_bad_query_is_refused_naming_the_field(server: LiveServer, query: str, field: str
                                               ) -> None:
    client = server.client()
    sid = start(client, {"plant": "catamaran", "max_episodes": 1})
    with pytest.raises(ConnectionClosed) as info, \
            connect(f"{server.ws}/api/sessions/{sid}/stream?{query}", open_timeout=30) as ws:
        ws.recv()
    assert info.value.rcvd is not None and info.value.rcvd.code == 4400
    assert info.value.rcvd.reason.startswith(field)


def test_trajectory_csv_is_the_comparisons_fixed_gain_run(server: LiveServer) -> None:
    client = server.client()
    sid = start(client, {"plant": "catamaran", "max_episodes": 5})
    doc = wait_until_done(client, sid)
    r = client.get(f"/api/sessions/{sid}/export", params={"format": "csv", "what": "trajectory"})
    table = np.array(list(csv.reader(io.StringIO(r.text)))[1:], dtype=float)
    req = doc["request"]
    sim = client.post("/api/simulations", json={
        "plant": req["plant"], "scenario": req["scenario"],
        "controller": {"type": "pid", **doc["gains"]}}).json()
    assert_allclose(table[:, 0], sim["t"], atol=1e-9)
    assert_allclose(table[:, 1:3], sim["y"], rtol=1e-9, atol=1e-12)
    assert_allclose(table[:, 3:5], sim["u"], rtol=1e-9, atol=1e-9)
    assert doc["comparison"]["pid"]["iae"] == pytest.approx(sim["metrics"]["iae"], rel=1e-9)


def test_thirty_paced_readers_at_once(server: LiveServer) -> None:
    """Many paced readers of finished sessions: every one gets every frame, none holds a slot."""
    client = server.client()
    sid = start(client, {"plant": "catamaran", "max_episodes": 3})
    wait_until_done(client, sid)
    results: list[int] = []

    def one() -> None:
        other = server.client()
        # a stream limit per identity applies: each reader its own identity
        other.get("/api/health")
        frames = []
        cookies = "; ".join(f"{k}={v}" for k, v in other.cookies.items())
        with connect(f"{server.ws}/api/sessions/{sid}/stream?pace=100x", open_timeout=30,
                     additional_headers={"Cookie": cookies}) as ws:
            for m in ws:
                frames.append(orjson.loads(m))
        results.append(len([f for f in frames if f["type"] == "episode"]))

    threads = [threading.Thread(target=one) for _ in range(30)]
    for t in threads:
        t.start()
    healths = []
    for _ in deadline_loop(60, 0.05):
        healths.append(client.get("/api/health").json())
        if not any(t.is_alive() for t in threads):
            break
    for t in threads:
        t.join(30)
    assert results == [3] * 30
    assert all(h["running"] == 0 for h in healths)
