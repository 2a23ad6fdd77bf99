"""The learned gains in the paced stream's step frames, against real servers.

A ``pidlab serve`` process runs the sessions; what the step frames carry is checked by its
shapes, by what it must equal (the gains before control start are the ones the episode
entered with, the last ones the episode frame's), by a replay from SQLite giving the same
frames, and by strict JSON. A database written before the gains were recorded still replays.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from numpy.testing import assert_allclose
from websockets.sync.client import connect

from .support import LiveServer, ServerProcess, wait_until_done

FIXTURES = Path(__file__).resolve().parents[1] / "service" / "fixtures"
EPISODE_KEYS = {"type", "index", "cost", "gains", "t", "y", "u"}
NAMES = ("Kp", "Ki", "Kd")


def _refuse(constant: str) -> None:
    raise ValueError(f"{constant} in a frame")


def strict(text: str | bytes) -> Any:
    """json.loads refusing NaN, Infinity and -Infinity (Python's json accepts them)."""
    return json.loads(text, parse_constant=_refuse)


def read(ws_url: str, sid: str, query: str, **headers: str) -> list[dict[str, Any]]:
    frames = []
    with connect(f"{ws_url}/api/sessions/{sid}/stream?{query}" if query else
                 f"{ws_url}/api/sessions/{sid}/stream", open_timeout=30,
                 additional_headers=headers or None) as ws:
        for message in ws:
            frames.append(strict(message))
            if frames[-1]["type"] == "end":
                break
    return frames


@pytest.fixture
def served(pidlab_process: Callable[..., ServerProcess]
           ) -> Iterator[tuple[ServerProcess, httpx.Client]]:
    """A ``pidlab serve`` process and one caller of it."""
    proc = pidlab_process().start()
    with httpx.Client(base_url=proc.url, timeout=60) as client:
        yield proc, client


def steps_of(frames: list[dict[str, Any]], index: int) -> list[dict[str, Any]]:
    return [f for f in frames if f["type"] == "step" and f["episode"] == index]


def test_step_frames_carry_the_gains_and_a_replay_sends_the_same(
        served: tuple[ServerProcess, httpx.Client]) -> None:
    proc, client = served
    body = {"plant": "catamaran", "max_episodes": 4,
            "weights": {"W_P": [100.0, 5000.0], "W_I": [50.0, 2000.0], "W_D": [100.0, 1.0]}}
    r = client.post("/api/sessions", json=body)
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    live = read(proc.ws, sid, "pace=60x")  # opened at once: the session is queued or running
    doc = wait_until_done(client, sid)
    replay = read(proc.ws, sid, "pace=60x")  # from SQLite now
    assert {**live[0], "status": None} == {**replay[0], "status": None}
    # the same frames (a live reader of a queued session also gets its place in line)
    assert [f for f in live[1:] if f["type"] != "queue"] == replay[1:]

    episodes = [f for f in live if f["type"] == "episode"]
    assert [e["index"] for e in episodes] == [e["index"] for e in doc["episodes"]] == [1, 2, 3, 4]
    p, q = len(live[0]["plant"]["inputs"]), len(live[0]["plant"]["outputs"])
    control_start = doc["request"]["scenario"]["control_start"]
    entering = doc["request"]["initial_gains"]
    for ep in episodes:
        assert set(ep) == EPISODE_KEYS  # the episode frame is the documented one
        chunks = steps_of(live, ep["index"])
        assert len(chunks) >= 2
        gains = {k: [m for c in chunks for m in c["gains"][k]] for k in NAMES}
        for c in chunks:
            assert set(c["gains"]) == set(NAMES)
            for k in NAMES:  # one p × q matrix per sample of the chunk
                assert np.asarray(c["gains"][k]).shape == (len(c["t"]), p, q)
        t = np.array([x for c in chunks for x in c["t"]])
        assert t.tolist() == ep["t"]
        before = t < control_start - 1e-9
        assert before.any() and not before.all()
        for k in NAMES:
            g = np.array(gains[k])
            # before control start nothing learns: the gains the episode entered with
            assert_allclose(g[before], np.broadcast_to(entering[k], (int(before.sum()), p, q)),
                            rtol=1e-6, atol=0)
            # the last sample is kept: its gains are the ones the episode ended with
            assert_allclose(g[-1], ep["gains"][k], rtol=1e-6, atol=1e-30)
        assert np.abs(np.array(gains["Kp"])[-1] - np.array(gains["Kp"])[0]).max() > 0.1
        assert np.abs(np.array(gains["Ki"])[-1]).max() > 0  # W_I > 0: K_I learns too
        entering = ep["gains"]

    # the stream without a pace: the documented episode frames, no per-sample gains
    legacy = read(proc.ws, sid, "")
    assert [set(f) for f in legacy if f["type"] == "episode"] == [EPISODE_KEYS] * 4
    assert [f for f in legacy if f["type"] == "episode"] == episodes
    # instant: no steps, the same episode frames
    instant = read(proc.ws, sid, "pace=instant")
    assert [f for f in instant if f["type"] == "episode"] == episodes


def test_the_diverging_episode_steps_without_gains(
        served: tuple[ServerProcess, httpx.Client]) -> None:
    proc, client = served
    body = json.loads((Path(__file__).resolve().parents[2] / "examples" /
                       "paper-wave-10deg-diverges.json").read_text())
    body.pop("kind", None)
    r = client.post("/api/sessions", json=body)
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    doc = wait_until_done(client, sid)
    assert doc["status"] == "diverged"
    frames = read(proc.ws, sid, "pace=400x")
    div = doc["diverged_episode"]["index"]
    assert div > 1
    # the first ten episodes step with their gains (learning.SAMPLE_GAIN_EPISODES), later
    # ones bring them in their episode frame
    assert all(("gains" in f) == (f["episode"] <= 10)
               for f in frames if f["type"] == "step" and f["episode"] < div)
    diverging = steps_of(frames, div)
    assert diverging and all("gains" not in f for f in diverging)


def test_a_database_from_before_the_gains_replays(serve: Callable[..., LiveServer],
                                                  tmp_path: Path) -> None:
    """The committed version-1 database: its episodes step without gains, as they were."""
    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(FIXTURES / "v1.sqlite", data / "pidlab.sqlite3")
    expected = json.loads((FIXTURES / "v1.expected.json").read_text())
    sid = expected["finished"]
    server = serve()
    frames = read(server.ws, sid, "pace=100x")
    episodes = [f for f in frames if f["type"] == "episode"]
    assert [e["index"] for e in episodes] == [e["index"] for e in
                                              expected["sessions"][sid]["episodes"]]
    steps = [f for f in frames if f["type"] == "step"]
    assert steps and all("gains" not in f for f in steps)
    for ep in episodes:
        assert [x for c in steps_of(frames, ep["index"]) for x in c["t"]] == ep["t"]
    assert frames[-1]["type"] == "end"
