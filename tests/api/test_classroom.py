"""A class on one server: named sessions, the instructor's class view, bulk delete, reset, CSV,
and private sessions. Real uvicorn servers, real SQLite, one httpx client per person."""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from pidlab.service.settings import Settings

from .support import LiveServer, wait_until_done

CODE = "otter-42"
TEACHER = "heron-7"
J_EQ33 = [[0.000083, 0.000063], [-0.000290, 0.000369]]  # the paper's eq. 33


def _run(client: httpx.Client, **body: Any) -> dict[str, Any]:
    r = client.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 2, **body})
    assert r.status_code == 201, r.text
    return wait_until_done(client, r.json()["id"])


def _student(server: LiveServer, name: str | None = None) -> httpx.Client:
    c = server.client(headers={"X-Access-Code": CODE})
    if name is not None:
        assert c.put("/api/me", json={"name": name}).status_code == 200
    return c


def _teacher(server: LiveServer) -> httpx.Client:
    t = server.client(headers={"X-Access-Code": CODE})
    assert t.post("/api/access", json={"code": TEACHER, "role": "instructor"}).status_code == 204
    return t


def test_a_session_is_named_by_its_owner_and_listed_with_its_settings(server: LiveServer) -> None:
    alice, bob = server.client(), server.client()
    defaults = alice.get("/api/plants/catamaran").json()["defaults"]["session"]
    probed = _run(alice)
    given = _run(alice, jacobian=J_EQ33, eta=0.5)
    r = alice.patch(f"/api/sessions/{probed['id']}", json={"name": "  first \t try\u0000 "})
    assert r.status_code == 200, r.text
    assert r.json()["name"] == "first try" and r.json()["id"] == probed["id"]
    assert alice.get(f"/api/sessions/{probed['id']}").json()["name"] == "first try"
    assert alice.get(f"/api/sessions/{given['id']}").json()["name"] is None
    listed = {i["id"]: i for i in alice.get("/api/sessions").json()}
    assert listed[probed["id"]]["name"] == "first try"
    # the settings a student tells sessions apart by, as they were requested
    assert listed[probed["id"]]["eta"] == defaults["eta"]
    assert listed[given["id"]]["eta"] == 0.5
    assert listed[probed["id"]]["jacobian_source"] == "probe"
    assert listed[given["id"]]["jacobian_source"] == "given"
    assert listed[given["id"]]["weights"] == given["request"]["weights"]
    best = min(e["cost"] for e in given["episodes"])
    assert listed[given["id"]]["best_cost"] == pytest.approx(best)
    # owner only; no such session; bad bodies are 422 at the field
    assert bob.patch(f"/api/sessions/{probed['id']}", json={"name": "mine now"}).status_code == 403
    assert alice.patch("/api/sessions/nope", json={"name": "x"}).status_code == 404
    long = alice.patch(f"/api/sessions/{probed['id']}", json={"name": "x" * 81})
    assert long.status_code == 422 and long.json()["detail"][0]["loc"] == ["body", "name"]
    extra = alice.patch(f"/api/sessions/{probed['id']}", json={"name": "a", "eta": 2})
    assert extra.status_code == 422 and extra.json()["detail"][0]["loc"] == ["body", "eta"]
    assert alice.patch(f"/api/sessions/{probed['id']}", json={"name": "   "}).json()["name"] is None
    assert alice.get(f"/api/sessions/{probed['id']}").json()["name"] is None


def test_a_name_survives_a_restart(serve: Callable[..., LiveServer], tmp_path: Path) -> None:
    first = serve(data_dir=tmp_path / "kept")
    alice = first.client()
    sid = _run(alice)["id"]
    assert alice.patch(f"/api/sessions/{sid}", json={"name": "keep me"}).status_code == 200
    cookies = dict(alice.cookies)
    first.stop()
    again = serve(data_dir=tmp_path / "kept")
    same = again.client(cookies=cookies)
    assert same.get(f"/api/sessions/{sid}").json()["name"] == "keep me"
    assert [i["name"] for i in same.get("/api/sessions").json()] == ["keep me"]


def test_the_class_view_is_the_instructors(serve: Callable[..., LiveServer]) -> None:
    server = serve(access_code=CODE, instructor_code=TEACHER)
    ada, grace, lurker = _student(server, "Ada"), _student(server, "Grace"), _student(server, "Lin")
    ada_docs = [_run(ada), _run(ada, eta=0.5)]
    grace_docs = [_run(grace)]
    teacher = _teacher(server)
    # a student may use none of the instructor's routes
    for method, path, body in [("GET", "/api/class", None), ("GET", "/api/class/export", None),
                               ("DELETE", "/api/class", None),
                               ("POST", "/api/class/delete", {"ids": [grace_docs[0]["id"]]})]:
        r = ada.request(method, path, json=body)
        assert r.status_code == 403, (method, path, r.text)
        assert "instructor" in r.json()["detail"]
    assert grace.get(f"/api/sessions/{grace_docs[0]['id']}").status_code == 200  # nothing deleted

    rows = teacher.get("/api/class").json()
    by_name = {r["name"]: r for r in rows}
    assert set(by_name) == {"Ada", "Grace", "Lin"}
    assert by_name["Ada"]["student"] == ada.get("/api/me").json()["label"]
    assert by_name["Ada"]["sessions"] == 2 and by_name["Grace"]["sessions"] == 1
    assert by_name["Lin"]["sessions"] == 0 and by_name["Lin"]["best_cost"] is None
    # best cost: the smallest episode cost over the student's sessions (from their documents)
    costs = [(e["cost"], d["id"]) for d in ada_docs for e in d["episodes"]]
    assert by_name["Ada"]["best_cost"] == pytest.approx(min(costs)[0])
    assert by_name["Ada"]["best_session"] == min(costs)[1]
    assert {s["id"] for s in by_name["Ada"]["recent"]} == {d["id"] for d in ada_docs}
    assert by_name["Ada"]["active"] == 0
    newest_ada = max(datetime.fromisoformat(d["updated_at"]) for d in ada_docs)
    assert datetime.fromisoformat(by_name["Ada"]["last_activity"]) >= newest_ada
    # newest activity first
    times = [datetime.fromisoformat(r["last_activity"]) for r in rows]
    assert times == sorted(times, reverse=True)
    assert lurker.get("/api/me").json()["instructor"] is False

    export = teacher.get("/api/class/export")
    assert export.status_code == 200 and export.headers["content-type"].startswith("text/csv")
    assert "attachment" in export.headers["content-disposition"]
    table = list(csv.DictReader(io.StringIO(export.text)))
    assert [r["name"] for r in table] == [r["name"] for r in rows]
    ada_row = next(r for r in table if r["name"] == "Ada")
    assert float(ada_row["best_cost"]) == pytest.approx(by_name["Ada"]["best_cost"])
    assert int(ada_row["sessions"]) == 2 and ada_row["student"] == by_name["Ada"]["student"]

    # bulk delete: every session of Ada, and one by id; Grace's stays
    extra = _run(grace)
    r = teacher.post("/api/class/delete", json={"students": [by_name["Ada"]["student"]],
                                                "ids": [extra["id"]]})
    assert r.status_code == 200 and r.json() == {"sessions": 3, "names": 0}
    for d in ada_docs:
        assert ada.get(f"/api/sessions/{d['id']}").status_code == 404
    assert grace.get(f"/api/sessions/{grace_docs[0]['id']}").status_code == 200
    assert ada.get("/api/me").json()["name"] == "Ada"  # a bulk delete keeps names
    bad = teacher.post("/api/class/delete", json={"ids": "x"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "ids"]

    # reset: every session and every name
    r = teacher.delete("/api/class")
    assert r.status_code == 200 and r.json() == {"sessions": 1, "names": 3}
    assert grace.get("/api/sessions").json() == []
    assert grace.get("/api/me").json()["name"] is None
    assert teacher.get("/api/class").json() == []
    # signed out, the teacher is a student again
    assert teacher.delete("/api/access").status_code == 204
    assert teacher.get("/api/class").status_code == 403


def test_the_class_view_shows_a_running_session(serve: Callable[..., LiveServer]) -> None:
    server = serve(access_code=CODE, instructor_code=TEACHER)
    ada = _student(server, "Ada")
    sid = ada.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 1000,
                                          "patience": 1000}).json()["id"]
    teacher = _teacher(server)
    try:
        row = next(r for r in teacher.get("/api/class").json() if r["name"] == "Ada")
        assert row["sessions"] == 1
        assert row["recent"][0]["id"] == sid
        if row["recent"][0]["status"] in ("queued", "running"):
            assert row["active"] == 1
        # deleting a running session stops it first
        r = teacher.post("/api/class/delete", json={"ids": [sid]})
        assert r.status_code == 200 and r.json()["sessions"] == 1
        assert ada.get(f"/api/sessions/{sid}").status_code == 404
    finally:
        ada.delete(f"/api/sessions/{sid}")


def test_private_sessions_are_their_owners_and_the_instructors(
        serve: Callable[..., LiveServer], tmp_path: Path) -> None:
    # the setting is read from the environment like every other
    env = {"PIDLAB_PRIVATE_SESSIONS": "1", "PIDLAB_DATA_DIR": str(tmp_path / "env")}
    assert Settings.from_env(env).private_sessions is True
    assert Settings.from_env({"PIDLAB_DATA_DIR": str(tmp_path / "env")}).private_sessions is False

    server = serve(access_code=CODE, instructor_code=TEACHER, private_sessions=True)
    ada, bob = _student(server, "Ada"), _student(server, "Bob")
    sid = _run(ada)["id"]
    assert ada.get(f"/api/sessions/{sid}").status_code == 200
    assert [i["id"] for i in ada.get("/api/sessions").json()] == [sid]
    # another student: not listed, not readable, not exportable, not streamable, not nameable
    assert bob.get("/api/sessions").json() == []
    r = bob.get("/api/sessions", params={"all": 1})
    assert r.status_code == 403 and "private" in r.json()["detail"]
    assert bob.get(f"/api/sessions/{sid}").status_code == 404
    assert bob.get(f"/api/sessions/{sid}/export").status_code == 404
    assert bob.get(f"/api/sessions/{sid}/export", params={"format": "csv"}).status_code == 404
    assert bob.patch(f"/api/sessions/{sid}", json={"name": "x"}).status_code == 404
    bob_cookie = "; ".join(f"{k}={v}" for k, v in bob.cookies.items())
    with (connect(f"{server.ws}/api/sessions/{sid}/stream", open_timeout=30,
                  additional_headers={"X-Access-Code": CODE, "Cookie": bob_cookie}) as ws,
          pytest.raises(ConnectionClosed) as closed):
        ws.recv(timeout=30)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4404
    # the instructor sees everyone's
    teacher = _teacher(server)
    assert [i["id"] for i in teacher.get("/api/sessions", params={"all": 1}).json()] == [sid]
    assert teacher.get(f"/api/sessions/{sid}").json()["owner"] == "Ada"
    # the owner still streams it
    with connect(f"{server.ws}/api/sessions/{sid}/stream",
                 additional_headers={"X-Access-Code": CODE,
                                     "Cookie": "; ".join(f"{k}={v}" for k, v in ada.cookies.items())},
                 open_timeout=30) as ws:
        first = ws.recv(timeout=30)
    assert '"type"' in str(first)
