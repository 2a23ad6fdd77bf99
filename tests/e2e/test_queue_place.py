"""A queued session's place in line in a real Chromium against a real ``pidlab serve`` with one
compute place: it arrives over the session's one paced WebSocket (``queue`` frames), so the page
makes one POST and one WebSocket and asks nothing else about the session while it waits."""

from __future__ import annotations

import json
import re
import time
from typing import Any

import httpx
import pytest
from playwright.sync_api import expect

from api.test_stream_queue import BLOCKER  # tests/api (pytest puts tests/ on the path)

from .conftest import Recorder, new_page, open_lab

pytestmark = pytest.mark.e2e


#: Waits ahead of the page's session: heavy enough not to take the express place (4 states ×
#: 30 001 samples × 200 episodes), lighter than the page's (90 001 samples), so it goes first.
AHEAD = {"plant": "catamaran", "max_episodes": 200, "eta": 1e-9, "tolerance": 1e-300,
         "patience": 1000, "jacobian": [[8.3e-5, 6.3e-5], [-2.9e-4, 3.69e-4]],
         "scenario": {"duration": 300.0}}


def _post(client: httpx.Client, body: dict[str, Any]) -> dict[str, Any]:
    r = client.post("/api/sessions", json=body)
    assert r.status_code == 201, r.text
    return dict(r.json())


def _status(client: httpx.Client, sid: str) -> dict[str, Any]:
    return dict(client.get(f"/api/sessions/{sid}").json())


def _queue_frames(rec: Recorder) -> list[dict[str, Any]]:
    frames = [json.loads(f) for f in rec.ws_frames]
    return [f for f in frames if f.get("type") == "queue"]


def test_the_place_in_line_comes_over_the_socket_without_polling(
        browser: object, start_server: object) -> None:
    srv = start_server({"PIDLAB_MAX_RUNNING": "1"})  # type: ignore[operator]
    with httpx.Client(base_url=srv.url, timeout=60) as alice, \
            httpx.Client(base_url=srv.url, timeout=60) as bob:
        busy = _post(alice, BLOCKER)["id"]  # holds the only place
        for _ in range(600):
            if _status(alice, busy)["status"] == "running":
                break
            time.sleep(0.05)
        ahead = _post(bob, AHEAD)["id"]
        assert _status(bob, ahead)["queue_position"] == 1

        ctx, page, rec = new_page(browser, srv.url)
        open_lab(page, rec)
        asked: list[tuple[str, str]] = []  # (method, url) of every request the page makes
        page.on("request", lambda r: asked.append((r.method, r.url)))  # type: ignore[attr-defined]
        page.get_by_label("Duration [s]").fill("900")  # the catamaran, 200 episodes
        page.get_by_label("Max episodes").fill("200")
        # at 900 s the default η = 1 diverges in episode 47 (`pidlab run`), which the session
        # reached before Stop on a fast machine; η = 0.05 runs all 200 episodes without diverging
        page.get_by_label("η (learning rate)").fill("0.05")
        asked.clear()
        page.get_by_role("button", name="Start learning").click()
        # the POST probes the plant first (seconds on a busy machine)
        expect(page.get_by_role("status")).to_have_text("queued", timeout=60_000)
        expect(page.locator("[data-queue]")).to_have_text("2nd in line")
        sid = page.locator("[data-session-id]").get_attribute("title") or ""
        assert sid
        assert _status(alice, sid)["queue_position"] == 2  # the server's own word, not the page's

        # the one ahead leaves: the page moves up, from a frame, not from a request
        assert bob.post(f"/api/sessions/{ahead}/stop").json()["status"] == "stopped"
        expect(page.locator("[data-queue]")).to_have_text("next in line")
        assert _status(alice, sid)["queue_position"] == 1
        page.wait_for_timeout(3000)  # the page used to ask once a second: three chances
        expect(page.get_by_role("status")).to_have_text("queued")
        assert [(f["status"], f["position"]) for f in _queue_frames(rec)] == [
            ("queued", 2), ("queued", 1)]

        # the place frees: it runs, and the page says so
        assert alice.post(f"/api/sessions/{busy}/stop").json()["status"] == "stopped"
        expect(page.get_by_role("status")).to_have_text("running", timeout=30_000)
        expect(page.locator("[data-queue]")).to_have_text("")
        assert _queue_frames(rec)[-1] == {"type": "queue", "status": "running", "position": None,
                                          "waiting": 0}

        # one POST and one WebSocket, no GET of the session while it waited (nor after)
        about = [(m, u) for m, u in asked if "/api/sessions" in u]
        assert about == [("POST", f"{srv.url}/api/sessions")], asked  # type: ignore[attr-defined]
        sockets = [u for u in rec.request_urls if u.startswith("ws") and "/stream" in u]
        assert len(sockets) == 1 and f"/api/sessions/{sid}/stream?pace=" in sockets[0], sockets
        assert not rec.page_errors and not rec.console_errors, (rec.page_errors, rec.console_errors)

        page.get_by_role("button", name="Stop", exact=True).click()
        expect(page.get_by_role("status")).to_have_text(
            re.compile(r"^(stopped|converged|max_episodes)$"), timeout=60_000)
        ctx.close()  # type: ignore[attr-defined]
