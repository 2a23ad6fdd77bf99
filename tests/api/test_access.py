"""Teaching-lab features: access code, instructor credential, display names, rate limits."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from pidlab.api.security import ProxyTrust, parse_networks
from pidlab.service.identity import Credentials

from .support import LiveServer, wait_until_done

CODE = "otter-42"
TEACHER = "heron-7"


def test_without_codes_everything_is_open_and_nobody_is_instructor(server: LiveServer) -> None:
    alice, bob = server.client(), server.client()
    me = alice.get("/api/me").json()
    assert me["access_required"] is False and me["authorized"] is True
    assert me["instructor"] is False and me["name"] is None
    assert me["label"].startswith("guest-")
    assert alice.post("/api/access", json={"code": "anything"}).status_code == 204
    assert alice.post("/api/access", json={"code": "x", "role": "instructor"}).status_code == 401
    sid = alice.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 1}).json()["id"]
    wait_until_done(alice, sid)
    assert bob.delete(f"/api/sessions/{sid}").status_code == 403  # docs/api.md: owner only


def test_access_code_gates_the_api(serve: Callable[..., LiveServer]) -> None:
    server = serve(access_code=CODE)
    visitor = server.client()
    assert visitor.get("/api/health").status_code == 200
    assert visitor.get("/").status_code == 200  # the page itself loads, to ask for the code
    me = visitor.get("/api/me").json()
    assert me["access_required"] is True and me["authorized"] is False
    assert "pidlab_id" not in visitor.cookies  # no identity before the code
    for method, path, body in (("GET", "/api/plants", None),
                               ("POST", "/api/probes", {"plant": "catamaran"}),
                               ("GET", "/api/sessions", None), ("GET", "/api/sessions/x", None),
                               ("PUT", "/api/me", {"name": "x"})):
        r = visitor.request(method, path, json=body)
        assert r.status_code == 401, path
        assert "access code" in r.json()["detail"]
    wrong = visitor.post("/api/access", json={"code": "otter-41"})
    assert wrong.status_code == 401 and CODE not in wrong.text
    right = visitor.post("/api/access", json={"code": CODE})
    assert right.status_code == 204
    cookies = right.headers.get_list("set-cookie")
    assert sorted(c.split("=")[0] for c in cookies) == ["pidlab_access", "pidlab_id"]
    assert all("HttpOnly" in c and CODE not in c for c in cookies)
    assert visitor.get("/api/plants").status_code == 200
    assert visitor.get("/api/me").json()["authorized"] is True
    script = server.client(headers={"X-Access-Code": CODE})  # scripts may send a header
    assert script.get("/api/plants").status_code == 200
    assert server.client(headers={"X-Access-Code": "nope"}).get("/api/plants").status_code == 401
    forged = server.client(cookies={"pidlab_access": "0" * 64})
    assert forged.get("/api/plants").status_code == 401


def test_access_code_gates_the_stream(serve: Callable[..., LiveServer]) -> None:
    server = serve(access_code=CODE)
    owner = server.client(headers={"X-Access-Code": CODE})
    sid = owner.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 2}).json()["id"]
    wait_until_done(owner, sid)
    url = f"{server.ws}/api/sessions/{sid}/stream"
    with pytest.raises(ConnectionClosed) as closed, connect(url) as ws:
        ws.recv()
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4401
    with connect(url, additional_headers={"X-Access-Code": CODE}) as ws:
        frames = list(ws)
    assert len(frames) == 3


def test_wrong_codes_are_rate_limited(serve: Callable[..., LiveServer]) -> None:
    # an hour per wrong code, so that no guess comes back while a slow machine runs the test
    server = serve(access_code=CODE, instructor_code=TEACHER, guess_interval=3600.0)
    student = server.client(headers={"X-Access-Code": CODE})  # has an identity
    statuses = [student.post("/api/access", json={"code": f"guess-{i}", "role": "instructor"}
                             ).status_code for i in range(12)]
    assert statuses[:10] == [401] * 10 and statuses[-1] == 429  # 10 per identity
    r = student.post("/api/access", json={"code": TEACHER, "role": "instructor"})
    assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1  # even the right one
    guesser = server.client()  # no identity before the code: the address pays
    statuses = [guesser.post("/api/access", json={"code": f"guess-{i}"}).status_code
                for i in range(22)]
    assert statuses[:20] == [401] * 20 and statuses[-1] == 429  # 30 per address in all


def test_instructor_deletes_anyones_session(serve: Callable[..., LiveServer]) -> None:
    server = serve(access_code=CODE, instructor_code=TEACHER)
    student, other, teacher = (server.client(headers={"X-Access-Code": CODE}) for _ in range(3))
    sid = student.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 1}).json()["id"]
    wait_until_done(student, sid)
    assert other.delete(f"/api/sessions/{sid}").status_code == 403
    assert teacher.post("/api/access", json={"code": CODE, "role": "instructor"}
                        ).status_code == 401  # the student code is not the instructor's
    r = teacher.post("/api/access", json={"code": TEACHER, "role": "instructor"})
    assert r.status_code == 204 and r.headers["set-cookie"].startswith("pidlab_instructor=")
    assert teacher.get("/api/me").json()["instructor"] is True
    assert teacher.post(f"/api/sessions/{sid}/stop").status_code == 403  # stop: owner only
    assert teacher.delete(f"/api/sessions/{sid}").status_code == 204
    assert student.get(f"/api/sessions/{sid}").status_code == 404
    # the instructor code alone also opens the API
    only_teacher = server.client(headers={"X-Access-Code": TEACHER})
    assert only_teacher.get("/api/plants").status_code == 200
    assert only_teacher.get("/api/me").json()["instructor"] is True


def test_no_instructor_without_an_instructor_code(serve: Callable[..., LiveServer]) -> None:
    server = serve(access_code=CODE)
    student = server.client(headers={"X-Access-Code": CODE})
    r = student.post("/api/access", json={"code": CODE, "role": "instructor"})
    assert r.status_code == 401 and "no instructor code" in r.json()["detail"]
    assert student.get("/api/me").json()["instructor"] is False


def test_display_names(server: LiveServer) -> None:
    alice, bob = server.client(), server.client()
    r = alice.put("/api/me", json={"name": "  Alice \t\n  Liddell\u0000 "})
    assert r.status_code == 200 and r.json()["name"] == "Alice Liddell"
    assert alice.get("/api/me").json()["name"] == "Alice Liddell"
    sid = alice.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 1}).json()["id"]
    wait_until_done(alice, sid)
    listed = bob.get("/api/sessions", params={"all": "1"}).json()
    assert [(s["id"], s["owner"], s["mine"]) for s in listed] == [(sid, "Alice Liddell", False)]
    assert bob.get(f"/api/sessions/{sid}").json()["owner"] == "Alice Liddell"
    assert alice.put("/api/me", json={"name": "   "}).json()["name"] is None  # cleared
    label = alice.get("/api/me").json()["label"]
    assert bob.get("/api/sessions", params={"all": 1}).json()[0]["owner"] == label


def test_request_rate_limit(serve: Callable[..., LiveServer]) -> None:
    server = serve(rate=0.001, burst=3)  # three requests, then one every 1000 s
    client = server.client()
    client.get("/api/me")  # sets the identity cookie: its first request, from its own bucket
    assert [client.get("/api/plants").status_code for _ in range(2)] == [200, 200]
    r = client.get("/api/plants")
    assert r.status_code == 429
    assert int(r.headers["retry-after"]) >= 1 and "Too many requests" in r.json()["detail"]
    assert all(client.get("/api/health").status_code == 200 for _ in range(10))  # exempt
    assert client.get("/").status_code == 200
    other = server.client()  # another identity has its own bucket
    other.get("/api/me")
    assert other.get("/api/plants").status_code == 200


def test_access_tokens_expire_and_revoke_on_the_server() -> None:
    now = [1_000_000.0]
    creds = Credentials(b"k" * 32, CODE, TEACHER, access_max_age=60, instructor_max_age=10,
                        clock=lambda: now[0])
    token = creds.check_code(CODE, "student")
    teacher = creds.check_code(TEACHER, "instructor")
    assert token and teacher
    assert creds.is_authorized({"pidlab_access": token}, None)
    now[0] += 11  # past the instructor's 10 s, within the student's 60 s
    assert not creds.is_instructor({"pidlab_instructor": teacher}, None)
    assert creds.is_authorized({"pidlab_access": token}, None)
    now[0] += 50
    assert not creds.is_authorized({"pidlab_access": token}, None)
    fresh = creds.check_code(TEACHER, "instructor")
    assert creds.is_instructor({"pidlab_instructor": fresh}, None)
    assert creds.revoke(fresh, "instructor")
    assert not creds.is_instructor({"pidlab_instructor": fresh}, None)
    other = creds.check_code(TEACHER, "instructor")  # signing in again works at once
    assert creds.is_instructor({"pidlab_instructor": other}, None)
    changed = Credentials(b"k" * 32, "new-code", TEACHER, clock=lambda: now[0])
    assert not changed.is_authorized({"pidlab_access": creds.check_code(CODE, "student") or ""},
                                     None)  # a new code invalidates the old cookies


@pytest.mark.parametrize(("peer", "forwarded", "proto", "expected"), [
    ("10.0.0.5", "1.2.3.4", "https", ("10.0.0.5", "http")),  # not a trusted proxy
    ("127.0.0.1", "1.2.3.4", "https", ("1.2.3.4", "https")),
    ("127.0.0.1", "6.6.6.6, 1.2.3.4", "http", ("1.2.3.4", "http")),  # right-most untrusted
    ("127.0.0.1", "1.2.3.4, 172.16.0.9", "https", ("1.2.3.4", "https")),  # two proxies
    ("127.0.0.1", "junk", None, ("127.0.0.1", "http")),
])
def test_forwarded_headers_only_from_trusted_proxies(
        peer: str, forwarded: str, proto: str | None, expected: tuple[str, str]) -> None:
    trust = ProxyTrust(parse_networks(["127.0.0.1", "172.16.0.0/12"], "X"))
    headers = [(b"x-forwarded-for", forwarded.encode())]
    if proto:
        headers.append((b"x-forwarded-proto", proto.encode()))
    scope = {"type": "http", "client": (peer, 5000), "scheme": "http", "headers": headers}
    assert trust.client(scope) == expected
    with pytest.raises(ValueError, match="PIDLAB_TRUSTED_PROXIES"):
        parse_networks(["10.0.0.0/8", "proxy.example"], "PIDLAB_TRUSTED_PROXIES")
