"""Attacks of issue 13 against a real ``pidlab serve``: each one is refused.

Each test plays a hostile student (or an outside site) the way the issue did, over
loopback against a server process, and checks what the server answered, never how fast.
"""

from __future__ import annotations

import re
import socket
from collections.abc import Callable
from html.parser import HTMLParser
from pathlib import Path

import httpx
import pytest

from .support import LONG_SESSION, ServerProcess, deadline_loop, wait_until_done

CODE = "otter-42"
TEACHER = "heron-7"
Serve = Callable[..., ServerProcess]


@pytest.fixture
def serve(pidlab_process: Callable[..., ServerProcess], tmp_path: Path) -> Serve:
    """Start a ``pidlab serve`` process with the given ``PIDLAB_*`` variables.

    Each gets its own data directory: one server per directory (a second is refused).
    """
    started = [0]

    def start(**env: str) -> ServerProcess:
        started[0] += 1
        env.setdefault("data_dir", str(tmp_path / f"data-{started[0]}"))
        return pidlab_process(**{f"PIDLAB_{k.upper()}": v for k, v in env.items()}).start()
    return start


def _client(server: ServerProcess, **kwargs: object) -> httpx.Client:
    return httpx.Client(base_url=server.url, timeout=30, **kwargs)  # type: ignore[arg-type]


#: The documented guess budget: 30 wrong codes per address, 10 per identity, then one
#: per PIDLAB_GUESS_INTERVAL (an hour here, so that no guess comes back during a test).
PER_ADDRESS, PER_IDENTITY = 30, 10
SLOW = {"guess_interval": "3600"}


def _cookie_names(response: httpx.Response) -> list[str]:
    return sorted(c.split("=", 1)[0] for c in response.headers.get_list("set-cookie"))


# -- 1. codes guessed through the header, /api/me as an oracle, fresh buckets ----------
def test_header_guesses_are_counted_and_me_is_no_oracle(serve: Serve) -> None:
    server = serve(access_code=CODE, instructor_code=TEACHER, **SLOW)
    answers = []
    for i in range(PER_ADDRESS + 5):  # a new client per guess: no cookie, no identity
        with _client(server, headers={"X-Access-Code": f"guess-{i}"}) as c:
            answers.append(c.get("/api/me"))
    statuses = [r.status_code for r in answers]
    assert statuses == [200] * PER_ADDRESS + [429] * 5, "header guesses are not limited"
    assert all(r.json()["authorized"] is False for r in answers if r.status_code == 200)
    with _client(server, headers={"X-Access-Code": CODE}) as c:  # now even the right code
        blocked = c.get("/api/me")  # is not checked: the answer tells the guesser nothing
    assert blocked.status_code == 429 and int(blocked.headers["retry-after"]) >= 1
    assert "authorized" not in blocked.text
    with _client(server, headers={"X-Access-Code": CODE}) as c:  # the same for any route
        assert c.get("/api/plants").status_code == 429
        assert c.post("/api/access", json={"code": CODE}).status_code == 429


def test_instructor_code_guessed_by_a_student_is_counted(serve: Serve) -> None:
    server = serve(access_code=CODE, instructor_code=TEACHER, **SLOW)
    with _client(server) as student:
        assert student.post("/api/access", json={"code": CODE}).status_code == 204
        seen = []
        for i in range(PER_IDENTITY + 2):  # header guesses on /api/me, with an access cookie
            r = student.get("/api/me", headers={"X-Access-Code": f"heron-{i + 100}"})
            seen.append(r.status_code)
            if r.status_code == 200:
                assert r.json()["instructor"] is False
        assert seen == [200] * PER_IDENTITY + [429] * 2
        # the header and POST /api/access share one limiter
        r = student.post("/api/access", json={"code": TEACHER, "role": "instructor"})
        assert r.status_code == 429
        assert student.get("/api/me").json()["instructor"] is False


def test_forwarded_for_is_believed_only_from_trusted_proxies(serve: Serve) -> None:
    server = serve(access_code=CODE, **SLOW)
    statuses = []
    for i in range(PER_ADDRESS + 3):  # an attacker rotating X-Forwarded-For: no new bucket
        with _client(server, headers={"X-Forwarded-For": f"10.0.{i}.1"}) as c:
            statuses.append(c.post("/api/access", json={"code": f"guess-{i}"}).status_code)
    assert statuses == [401] * PER_ADDRESS + [429] * 3


def test_behind_a_trusted_proxy_each_client_has_its_own_bucket(serve: Serve) -> None:
    server = serve(access_code=CODE, trusted_proxies="127.0.0.1", **SLOW)
    with _client(server, headers={"X-Forwarded-For": "10.0.0.66"}) as attacker:
        statuses = [attacker.post("/api/access", json={"code": f"g{i}"}).status_code
                    for i in range(PER_ADDRESS + 1)]
    assert statuses[-1] == 429
    with _client(server, headers={"X-Forwarded-For": "10.0.0.7"}) as classmate:
        assert classmate.post("/api/access", json={"code": "otter-24"}).status_code == 401
        assert classmate.post("/api/access", json={"code": CODE}).status_code == 204
        assert classmate.get("/api/plants").status_code == 200
    # a client claiming a forwarded address through the proxy is still the address the
    # proxy saw (the right-most entry), not the one it made up
    spoof = {"X-Forwarded-For": "10.0.0.99, 10.0.0.66"}
    with _client(server, headers=spoof) as c:
        assert c.post("/api/access", json={"code": "again"}).status_code == 429


# -- 2. identities only after the code, and at a bounded rate per address --------------
def test_no_identity_before_the_code(serve: Serve) -> None:
    server = serve(access_code=CODE)
    with _client(server) as visitor:
        for path in ("/", "/api/me", "/api/plants", "/vendor/README.md", "/api/health"):
            r = visitor.get(path)
            assert "pidlab_id" not in _cookie_names(r), path
        r = visitor.post("/api/access", json={"code": CODE})
        assert _cookie_names(r) == ["pidlab_access", "pidlab_id"]
        label = visitor.get("/api/me").json()["label"]
        assert label.startswith("guest-") and visitor.get("/api/me").json()["label"] == label


def test_vendor_script_is_never_cached_with_an_identity_cookie(serve: Serve) -> None:
    server = serve()  # no code: identities are handed out, but only by the API
    with _client(server) as visitor:
        page = visitor.get("/")
        assert "set-cookie" not in page.headers
        # <script src> or the <link rel=prefetch> the page runs once it is ready
        scripts = re.findall(r'(?:src|href)="(/vendor/[^"]+\.js)"', page.text)
        assert scripts, "the page loads no vendored script"
        for src in scripts:
            r = visitor.get(src)
            assert r.status_code == 200 and "public" in r.headers["cache-control"]
            assert "set-cookie" not in r.headers
        assert _cookie_names(visitor.get("/api/me")) == ["pidlab_id"]


def test_new_identities_per_address_are_rate_limited(serve: Serve) -> None:
    server = serve(identity_burst="5", identity_rate="0.001")
    with _client(server) as honest:
        assert honest.get("/api/me").status_code == 200  # an identity, kept in its jar
        statuses = []
        for _ in range(8):  # identity rotation: a new client (no cookie) each time
            with _client(server) as throwaway:
                statuses.append(throwaway.get("/api/plants").status_code)
        # 5 in all: the start-up health check took one (every API request hands one out)
        assert statuses[:3] == [200] * 3 and statuses[-1] == 429 and statuses.count(200) <= 4
        with _client(server) as late:
            refused = late.get("/api/plants")
        assert refused.status_code == 429 and int(refused.headers["retry-after"]) >= 1
        assert "new visitors" in refused.json()["detail"]
        # an identity that exists is not affected, and its sessions are not capped
        sid = honest.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 1}
                          ).json()["id"]
        assert wait_until_done(honest, sid)["status"] != "failed"


def test_classmates_behind_one_address_all_get_sessions(serve: Serve) -> None:
    server = serve(access_code=CODE)
    classmates = [_client(server) for _ in range(12)]
    try:
        ids = []
        for c in classmates:  # one address (loopback), twelve students
            assert c.post("/api/access", json={"code": CODE}).status_code == 204
            r = c.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 1})
            assert r.status_code == 201, r.text
            ids.append(r.json()["id"])
        for c, sid in zip(classmates, ids, strict=True):
            assert wait_until_done(c, sid)["status"] in ("converged", "max_episodes")
    finally:
        for c in classmates:
            c.close()


def test_a_class_arriving_at_once_is_not_refused_at_the_door(serve: Serve) -> None:
    """A class behind one address (here loopback) opens the page within a second: each
    browser asks ``/api/me`` and sends the code before it has an identity. Those requests
    are not counted against the address's request bucket (a tiny one here, 3 requests),
    while other code-less requests from the address still are."""
    server = serve(access_code=CODE, rate="0.01", burst="3")
    students = [_client(server) for _ in range(40)]
    try:
        for c in students:
            assert c.get("/api/me").status_code == 200
            assert c.post("/api/access", json={"code": CODE}).status_code == 204
            me = c.get("/api/me")
            assert me.status_code == 200 and me.json()["authorized"] is True
        with _client(server) as stranger:  # no code, a route that needs one: bucketed
            statuses = [stranger.get("/api/plants").status_code for _ in range(6)]
        assert statuses[0] == 401 and statuses[-1] == 429
    finally:
        for c in students:
            c.close()


# -- 3. no instructor fallback ---------------------------------------------------------
def test_only_an_access_code_makes_nobody_instructor(serve: Serve) -> None:
    server = serve(access_code=CODE)
    with _client(server) as owner, _client(server) as student:
        assert owner.post("/api/access", json={"code": CODE}).status_code == 204
        sid = owner.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 1}
                         ).json()["id"]
        wait_until_done(owner, sid)
        r = student.post("/api/access", json={"code": CODE, "role": "instructor"})
        assert r.status_code == 401
        assert student.post("/api/access", json={"code": CODE}).status_code == 204
        assert student.get("/api/me", headers={"X-Access-Code": CODE}).json()["instructor"] \
            is False
        assert student.delete(f"/api/sessions/{sid}").status_code == 403
    log = server.log_path.read_text()
    assert "PIDLAB_INSTRUCTOR_CODE" in log and CODE not in log


# -- 4. a foreign cookie on the same host ----------------------------------------------
@pytest.mark.parametrize("foreign", ['prefs={"theme": "dark"}', 'greeting=hello world',
                                     'q="a"b', "name=José"])
def test_a_foreign_cookie_does_not_lock_a_student_out(serve: Serve, foreign: str) -> None:
    server = serve(access_code=CODE)
    with _client(server) as student:
        assert student.post("/api/access", json={"code": CODE}).status_code == 204
        label = student.get("/api/me").json()["label"]
        ours = "; ".join(f"{k}={v}" for k, v in student.cookies.items())
    raw = f"{foreign}; {ours}".encode()  # another app on the host set its cookie first
    r = httpx.get(f"{server.url}/api/plants", headers=[(b"cookie", raw)], timeout=30)
    assert r.status_code == 200
    me = httpx.get(f"{server.url}/api/me", headers=[(b"cookie", raw)], timeout=30).json()
    assert me["label"] == label and me["authorized"] is True


# -- 5. issue item 11 ------------------------------------------------------------------
class _InlineFinder(HTMLParser):
    """Collects what a CSP without 'unsafe-inline' would block in a page."""

    def __init__(self) -> None:
        super().__init__()
        self.inline: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        names = dict(attrs)
        self.inline += [f"{tag}[{k}]" for k in names if k.startswith("on")]
        if tag == "script":
            self._in_script = "src" not in names
        if tag == "style":
            self.inline.append("style element")

    def handle_endtag(self, tag: str) -> None:
        if tag == "script":
            self._in_script = False

    def handle_data(self, data: str) -> None:
        if self._in_script and data.strip():
            self.inline.append("inline script")


def test_security_headers_on_every_response(serve: Serve) -> None:
    server = serve(access_code=CODE)
    with _client(server) as c:
        page = c.get("/")
        for r in (page, c.get("/api/health"), c.get("/api/plants"), c.get("/js/app.js"),
                  c.get("/vendor/README.md"), c.get("/no-such-file"),
                  c.post("/api/access", json={"code": "x"})):
            assert r.headers["x-content-type-options"] == "nosniff", r.url
            assert r.headers["referrer-policy"] in ("same-origin", "strict-origin",
                                                    "strict-origin-when-cross-origin")
            csp = {d.split()[0]: d.split()[1:] for d in
                   (p.strip() for p in r.headers["content-security-policy"].split(";")) if d}
            assert csp["frame-ancestors"] == ["'none'"], r.url
            assert "'unsafe-inline'" not in csp["script-src"]
            assert "'unsafe-eval'" not in csp["script-src"]
    finder = _InlineFinder()
    finder.feed(page.text)
    assert finder.inline == []  # so the page works under that CSP


def test_cross_site_state_changes_are_refused(serve: Serve) -> None:
    server = serve()
    other_app = f"http://127.0.0.1:{server.port + 1}"  # same site, another port
    with _client(server) as owner:
        sid = owner.post("/api/sessions", json=LONG_SESSION).json()["id"]
        stop = f"/api/sessions/{sid}/stop"
        r = owner.post(stop, headers={"Origin": other_app})  # body-less, as a form would
        assert r.status_code == 403
        r = owner.post(stop, headers={"Content-Type": "text/plain"}, content=b"x")
        assert r.status_code == 422  # an old browser's form, without Origin: not JSON
        r = owner.delete(f"/api/sessions/{sid}", headers={"Sec-Fetch-Site": "same-site"})
        assert r.status_code == 403
        r = owner.post("/api/sessions", headers={"Origin": "http://evil.example",
                                                 "Content-Type": "text/plain"},
                       content=b'{"plant": "catamaran"}')
        assert r.status_code == 403
        assert owner.get(f"/api/sessions/{sid}").json()["status"] in ("queued", "running")
        r = owner.post(stop, headers={"Origin": server.url})  # the page itself
        assert r.status_code == 200
        assert wait_until_done(owner, sid)["status"] == "stopped"
        # scripts: JSON bodies, and body-less calls without a browser's headers, still work
        sid2 = owner.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 1}
                          ).json()["id"]
        wait_until_done(owner, sid2)
        assert owner.delete(f"/api/sessions/{sid2}").status_code == 204


def test_secure_cookies_only_behind_a_trusted_tls_proxy(serve: Serve) -> None:
    direct = serve()
    r = httpx.get(f"{direct.url}/api/me", headers={"X-Forwarded-Proto": "https"}, timeout=30)
    assert "Secure" not in r.headers["set-cookie"]  # any client could claim that
    proxied = serve(trusted_proxies="127.0.0.1/32", access_code=CODE)
    with _client(proxied, headers={"X-Forwarded-Proto": "https",
                                   "X-Forwarded-For": "10.1.1.1"}) as c:
        r = c.post("/api/access", json={"code": CODE})
        cookies = r.headers.get_list("set-cookie")
        assert len(cookies) == 2 and all(c.endswith("; Secure") for c in cookies)


def test_host_header_is_checked(serve: Serve) -> None:
    server = serve()
    r = httpx.get(f"{server.url}/api/plants", headers={"Host": "rebind.attacker.example"},
                  timeout=30)
    assert r.status_code == 400 and "PIDLAB_ALLOWED_HOSTS" in r.json()["detail"]
    assert httpx.get(f"{server.url}/", headers={"Host": "evil.example"}, timeout=30
                     ).status_code == 400
    for host in (f"127.0.0.1:{server.port}", f"localhost:{server.port}"):
        assert httpx.get(f"{server.url}/api/plants", headers={"Host": host}, timeout=30
                         ).status_code == 200
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
        sock.sendall(b"GET /api/sessions/x/stream HTTP/1.1\r\nHost: rebind.attacker.example\r\n"
                     b"Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13"
                     b"\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n")
        status_line = sock.recv(200).split(b"\r\n")[0]
    assert b" 101 " not in status_line and b" 403 " in status_line  # no WebSocket
    named = serve(allowed_hosts="pidlab.example.edu")
    assert httpx.get(f"{named.url}/api/plants", headers={"Host": "pidlab.example.edu"},
                     timeout=30).status_code == 200


def test_display_names_are_unique_and_staff_names_reserved(serve: Serve) -> None:
    server = serve()
    with _client(server) as alice, _client(server) as mallory:
        assert alice.put("/api/me", json={"name": "Alice"}).status_code == 200
        r = mallory.put("/api/me", json={"name": " ALICE "})
        assert r.status_code == 409 and "taken" in r.json()["detail"]
        for name in ("Instructor", "Instructor (staff)", "instructor (STAFF)", "staff",
                     "Admin", "Ｉｎｓｔｒｕｃｔｏｒ", alice.get("/api/me").json()["label"]):
            r = mallory.put("/api/me", json={"name": name})
            assert r.status_code == 422, name
            assert r.json()["detail"][0]["loc"] == ["body", "name"]
        assert mallory.put("/api/me", json={"name": "Mallory"}).status_code == 200
        assert alice.put("/api/me", json={"name": "alice"}).status_code == 200  # her own


def test_instructor_signs_out_and_the_cookie_dies_with_it(serve: Serve) -> None:
    server = serve(access_code=CODE, instructor_code=TEACHER)
    with _client(server) as teacher:
        assert teacher.post("/api/access", json={"code": TEACHER, "role": "instructor"}
                            ).status_code == 204
        assert teacher.get("/api/me").json()["instructor"] is True
        stolen = teacher.cookies["pidlab_instructor"]
        r = teacher.delete("/api/access")
        assert r.status_code == 204 and "pidlab_instructor=;" in r.headers["set-cookie"]
        teacher.cookies.delete("pidlab_instructor")
        assert teacher.get("/api/me").json()["instructor"] is False
    # a copy of the cookie taken before the sign-out no longer works
    with _client(server, cookies={"pidlab_instructor": stolen}) as thief:
        me = thief.get("/api/me").json()
        assert me["instructor"] is False and me["authorized"] is False


def test_access_cookies_expire_on_the_server(serve: Serve) -> None:
    server = serve(access_code=CODE, access_max_age="1")
    with _client(server) as student:
        assert student.post("/api/access", json={"code": CODE}).status_code == 204
        cookie = student.cookies["pidlab_access"]
    # the browser would keep it as long as told; replaying it after max age fails
    with _client(server, cookies={"pidlab_access": cookie}) as replay:
        for _ in deadline_loop(30, 0.2):
            if replay.get("/api/plants").status_code == 401:
                break
        else:
            raise AssertionError("the access cookie never expired")
