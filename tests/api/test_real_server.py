"""The whole flow against real ``python -m pidlab serve`` processes: restart, SIGTERM, kill -9."""

from __future__ import annotations

import csv
import io
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import orjson
import pytest
from websockets.sync.client import connect

from pidlab.service.sessions import REASON_DIED_RUNNING

from .support import LONG_SESSION, ServerProcess, deadline_loop, wait_until_done

pytestmark = pytest.mark.slow

#: Sessions that run for seconds: 200 episodes of 90001 samples.
VERY_LONG = {**LONG_SESSION, "max_episodes": 200, "scenario": {"duration": 900.0}}


def stream(ws_base: str, session_id: str) -> list[dict[str, Any]]:
    with connect(f"{ws_base}/api/sessions/{session_id}/stream", open_timeout=30) as ws:
        return [orjson.loads(m) for m in ws]


def stored_episodes(db: Path, session_id: str) -> int:
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30)
    try:
        return int(conn.execute("SELECT COUNT(*) FROM episodes WHERE session_id = ?",
                                (session_id,)).fetchone()[0])
    finally:
        conn.close()


def test_flow_and_restart(pidlab_process: Callable[..., ServerProcess], tmp_path: Path) -> None:
    server = pidlab_process().start()
    with httpx.Client(base_url=server.url, timeout=60) as client:
        health = client.get("/api/health").json()
        assert health["status"] == "ok"
        # create, stream, finish, export
        sid = client.post("/api/sessions", json={"plant": "catamaran"}).json()["id"]
        frames = stream(server.ws, sid)
        doc = wait_until_done(client, sid)
        assert doc["status"] == "max_episodes" and len(doc["episodes"]) == 52
        assert len(frames) == 53 and frames[-1]["type"] == "end"
        export = client.get(f"/api/sessions/{sid}/export", params={"format": "csv"})
        rows = list(csv.reader(io.StringIO(export.text)))
        assert [float(r[1]) for r in rows[1:]] == [e["cost"] for e in doc["episodes"]]
        # stop a long one, delete another, leave one running for the shutdown
        stopped = client.post("/api/sessions", json=LONG_SESSION).json()["id"]
        with connect(f"{server.ws}/api/sessions/{stopped}/stream") as ws:
            ws.recv()
            assert client.post(f"/api/sessions/{stopped}/stop").json()["status"] == "stopped"
        gone = client.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 2}
                           ).json()["id"]
        wait_until_done(client, gone)
        assert client.delete(f"/api/sessions/{gone}").status_code == 204
        running = client.post("/api/sessions", json=VERY_LONG).json()["id"]
        for _ in deadline_loop(60):
            if client.get(f"/api/sessions/{running}").json()["episodes"]:
                break
        cookies = dict(client.cookies)
    # SIGTERM: a clean shutdown (uvicorn re-raises the signal once it is done, hence -15)
    assert server.terminate() in (0, -15)
    assert "Application shutdown complete" in server.log_path.read_text()

    conn = sqlite3.connect(server.data_dir / "pidlab.sqlite3")
    statuses = dict(conn.execute("SELECT id, status FROM sessions").fetchall())
    conn.close()
    assert "running" not in statuses.values() and "queued" not in statuses.values()

    again = pidlab_process().start()  # same data dir
    with httpx.Client(base_url=again.url, cookies=cookies, timeout=60) as client:
        listed = client.get("/api/sessions").json()
        assert [s["id"] for s in listed] == [running, stopped, sid]  # newest first; `gone` gone
        assert all(s["mine"] for s in listed)
        after = client.get(f"/api/sessions/{sid}").json()
        assert after == doc
        assert stream(again.ws, sid) == frames  # the stream replays from the store
        shut = client.get(f"/api/sessions/{running}").json()
        assert shut["status"] == "stopped" and "shut down" in shut["reason"]
        assert shut["episodes"] and shut["comparison"] is not None
        assert client.get(f"/api/sessions/{gone}").status_code == 404
    again.terminate()


def test_kill_during_writes(pidlab_process: Callable[..., ServerProcess]) -> None:
    server = pidlab_process(PIDLAB_MAX_RUNNING="2").start()
    db = server.data_dir / "pidlab.sqlite3"
    with httpx.Client(base_url=server.url, timeout=60) as client:
        done = client.post("/api/sessions", json={"plant": "catamaran"}).json()["id"]
        finished = wait_until_done(client, done)
        finished_frames = stream(server.ws, done)
        # two students (one running session per owner): both places busy
        with httpx.Client(base_url=server.url, timeout=60) as other:
            busy = [c.post("/api/sessions", json=VERY_LONG).json()["id"] for c in (client, other)]
        for _ in deadline_loop(120):  # episodes are being committed
            if all(stored_episodes(db, s) > 0 for s in busy):
                break
        assert all(client.get(f"/api/sessions/{s}").json()["status"] == "running" for s in busy)
        cookies = dict(client.cookies)
    server.kill()  # kill -9, mid-write

    conn = sqlite3.connect(db)
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    kept = {s: stored_episodes(db, s) for s in busy}

    again = pidlab_process().start()
    with httpx.Client(base_url=again.url, cookies=cookies, timeout=60) as client:
        assert client.get(f"/api/sessions/{done}").json() == finished
        assert stream(again.ws, done) == finished_frames
        for s in busy:
            doc = client.get(f"/api/sessions/{s}").json()
            assert doc["status"] == "failed" and doc["reason"] == REASON_DIED_RUNNING
            indices = [e["index"] for e in doc["episodes"]]
            assert indices == list(range(1, len(indices) + 1)) and len(indices) == kept[s] > 0
            end = stream(again.ws, s)[-1]
            assert end == {"type": "end", "status": "failed", "reason": REASON_DIED_RUNNING}
        assert client.get("/api/health").json()["running"] == 0
    again.terminate()
