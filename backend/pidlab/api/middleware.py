"""The gate every request passes: Host, cross-site check, identity, codes, rate limits, body."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Literal

from starlette.datastructures import Headers, MutableHeaders
from starlette.requests import cookie_parser
from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from pidlab.api import errors
from pidlab.api.problems import retry_after_header
from pidlab.api.security import (
    HostCheck,
    ProxyTrust,
    cross_site,
    parse_networks,
    security_headers,
)
from pidlab.service.identity import (
    ACCESS_HEADER,
    ID_COOKIE,
    NO_IDENTITY,
    Credentials,
    Identity,
)
from pidlab.service.limits import GuessLimiter, RateLimiter, retry_after_seconds
from pidlab.service.settings import Settings

IDENTITY_SCOPE_KEY = "pidlab.identity"
SCHEME_SCOPE_KEY = "pidlab.scheme"
COOKIE_MAX_AGE = 400 * 24 * 3600  # the longest browsers keep a cookie

#: /api routes that work without the access code.
OPEN_PATHS = frozenset({"/api/health", "/api/access", "/api/me"})
#: /api routes that are not rate limited (and never refused for want of a new identity).
UNLIMITED_PATHS = frozenset({"/api/health"})
_BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})
Mint = Literal["yes", "try", "no"]


def parse_cookies(headers: Headers) -> dict[str, str]:
    """Cookies of a request, with Starlette's lenient parser.

    A foreign cookie on the same host (another lab app on another port) with a
    JSON value, a space, a quote or non-ASCII must not hide ours, as it does
    with ``http.cookies.SimpleCookie``.
    """
    return cookie_parser(headers.get("cookie", ""))


def cookie_header(name: str, value: str, *, secure: bool, max_age: int = COOKIE_MAX_AGE) -> str:
    """A ``Set-Cookie`` value: HttpOnly, SameSite=Lax, whole site (``max_age`` 0 deletes)."""
    parts = [f"{name}={value}", "Path=/", f"Max-Age={max_age}", "HttpOnly", "SameSite=Lax"]
    if secure:
        parts.append("Secure")
    return "; ".join(parts)


def is_https(scope: Scope) -> bool:
    """Whether the client reached us over TLS (``X-Forwarded-Proto`` from trusted proxies)."""
    return bool(scope.get(SCHEME_SCOPE_KEY) == "https")


@dataclass(frozen=True)
class Refusal:
    """An answer the gate gives instead of the route."""

    status: int
    detail: str
    headers: dict[str, str]


class Gate:
    """The server's door policy, shared by the middleware and the access routes.

    * the client address (``X-Forwarded-For`` only from ``PIDLAB_TRUSTED_PROXIES``);
    * wrong codes, in ``POST /api/access`` or an ``X-Access-Code`` header on any
      request, counted per identity and per address by one ``GuessLimiter``;
    * identities handed out only to authorized callers, on ``/api`` responses,
      at most ``identity_rate`` per second per address (after ``identity_burst``);
    * the request rate per identity (callers without one share a per-address bucket).
    """

    def __init__(self, settings: Settings, credentials: Credentials) -> None:
        self.settings = settings
        self.credentials = credentials
        self.trust = ProxyTrust(parse_networks(settings.trusted_proxies,
                                               "PIDLAB_TRUSTED_PROXIES"))
        self.hosts = HostCheck(settings.allowed_hosts, settings.host)
        self.requests = RateLimiter(settings.rate, settings.bucket_size)
        self.guesses = GuessLimiter(settings.guess_interval)
        self.new_identities = RateLimiter(settings.identity_rate, settings.identity_burst)

    def guess_refusal(self, address: str, ident: str | None) -> Refusal | None:
        """429 while this caller may not have a code checked, else ``None``."""
        wait = self.guesses.wait(address, ident)
        if wait <= 0:
            return None
        retry = retry_after_seconds(wait)
        return Refusal(429, f"Too many wrong codes; try again in {retry} s.",
                       retry_after_header(wait))

    def mint(self, address: str) -> tuple[str, str] | Refusal:
        """A new identity and its cookie value, or 429 when the address made too many."""
        wait = self.new_identities.acquire(address)
        if wait > 0:
            retry = retry_after_seconds(wait)
            return Refusal(429, (
                "Too many new visitors from your network address right now; "
                f"try again in {retry} s (a browser that keeps its cookies needs this once)."),
                retry_after_header(wait))
        return self.credentials.new_identity()

    def identify(self, scope: Scope, *, mint: Mint) -> tuple[Identity, str | None] | Refusal:
        """Who is calling, and the identity cookie to set when a new one was handed out.

        ``mint``: whether to hand an authorized caller without one a new identity
        (``try``: only if the address has one left, never refusing the request).
        """
        headers = Headers(scope=scope)
        address, scheme = self.trust.client(scope)
        scope[SCHEME_SCOPE_KEY] = scheme
        cookies = parse_cookies(headers)
        ident = self.credentials.parse_identity(cookies.get(ID_COOKIE))
        header = headers.get(ACCESS_HEADER)
        creds = self.credentials
        if header is not None and (creds.access_required or creds.instructor_enabled):
            refusal = self.guess_refusal(address, ident)
            if refusal is not None:
                return refusal
        check = creds.check(cookies, header)
        if check.wrong_header:
            self.guesses.failed(address, ident)
        new_cookie = None
        if ident is None and check.authorized:
            if mint == "yes" or (mint == "try" and self.new_identities.peek(address) <= 0):
                minted = self.mint(address)
                if isinstance(minted, Refusal):
                    return minted
                ident, new_cookie = minted
            elif scope["type"] == "websocket":  # a script with the header and no cookie jar
                ident, _ = creds.new_identity()
        identity = Identity(
            id=ident or NO_IDENTITY,
            label=creds.label(ident) if ident else "",
            is_new=new_cookie is not None,
            authorized=check.authorized,
            instructor=check.instructor,
            address=address,
        )
        return identity, new_cookie

    def rate_refusal(self, identity: Identity, path: str) -> Refusal | None:
        """429 when this caller sends requests faster than ``PIDLAB_RATE``.

        A caller without an identity (no code yet) on ``OPEN_PATHS`` is not counted: a class
        behind one address (a NAT, the proxy, loopback) all arrives at the door at once, and
        what those requests can do is bounded elsewhere (each code checked is counted by the
        guess limiter, per address and per identity; ``/api/me`` without a code says only
        that one is needed). Other requests without an identity share their address's bucket.
        """
        known = identity.id != NO_IDENTITY
        if not known and path in OPEN_PATHS:
            return None
        wait = self.requests.acquire(identity.id if known else f"addr:{identity.address}")
        if wait <= 0:
            return None
        retry = retry_after_seconds(wait)
        rate = self.settings.rate
        return Refusal(429, (
            f"Too many requests: at most {rate:g} per second "
            f"(bursts of {self.settings.bucket_size:g}). Try again in {retry} s."),
            retry_after_header(wait))


async def _answer(scope: Scope, send: Send, response: Response) -> None:
    """Send a refusal rendered by :mod:`pidlab.api.errors` (the routes' bodies, exactly).

    The gate answers before the app reads the request body, so the connection is closed
    after the answer (said in the header, not left for the client to find out on its
    next request as a reset).
    """
    response.headers["connection"] = "close"
    await response(scope, _nothing_to_receive, send)


async def _nothing_to_receive() -> Message:
    return {"type": "http.disconnect"}


async def _refuse(scope: Scope, send: Send, refusal: Refusal) -> None:
    await _answer(scope, send, errors.problem(refusal.status, refusal.detail, refusal.headers))


def _not_json(msg: str, kind: str) -> Response:
    return errors.located([{"loc": ["body"], "msg": msg, "type": kind}])


def _json_problem(body: bytes) -> str | None:
    """Why ``body`` is not JSON the API can read, or ``None`` if it is fine.

    This is the parser the routes use (Python's), so whatever passes here parses
    there: junk, bad UTF-8 and nesting too deep for it end here as 422 instead of
    FastAPI's 400. NaN, Infinity and overflowing numbers do parse; the schema then
    refuses them field by field.
    """
    try:
        json.loads(body)
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError
        return f"the request body is not valid JSON: {exc}"
    except RecursionError:
        return "the request body is not valid JSON: it is nested too deeply"
    return None


class GateMiddleware:
    """Pure ASGI middleware in front of every route.

    * answers only ``Host`` names it serves (400 otherwise; DNS rebinding);
    * puts the security headers (CSP, nosniff, no framing, referrer policy) on
      every response;
    * refuses state-changing ``/api`` requests another site could have forged (403);
    * identifies the caller (``Gate.identify``): with an access code configured,
      answers 401 on ``/api`` routes other than ``OPEN_PATHS`` without the access
      cookie or ``X-Access-Code`` header; 429 with ``Retry-After`` past a limit;
    * refuses request bodies over ``max_body_bytes`` with 413 (declared or
      streamed) and bodies that are not JSON with 422.
    """

    def __init__(self, app: ASGIApp, *, gate: Gate) -> None:
        self.app = app
        self.gate = gate
        self.settings = gate.settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":
            await self._websocket(scope, receive, send)
            return
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        path: str = scope["path"]
        host = headers.get("host", "")
        extra = security_headers(path, host if self.gate.hosts.allowed(host) else "")
        new_cookie: list[str] = []
        inner_send = send

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                out = MutableHeaders(scope=message)
                for key, value in extra:
                    if key.decode() not in out:
                        out.raw.append((key, value))
                for cookie in new_cookie:
                    out.append("set-cookie", cookie)
            await inner_send(message)

        send = send_with_headers
        if not self.gate.hosts.allowed(host):
            await _answer(scope, send, errors.problem(400, (
                "This server does not answer to that host name; its administrator can add "
                "it to PIDLAB_ALLOWED_HOSTS.")))
            return
        is_api = path == "/api" or path.startswith("/api/")
        verdict = cross_site(scope["method"], headers, self.settings.allowed_origins)
        if is_api and verdict == "cross-site":
            await _answer(scope, send, errors.problem(403, (
                "Cross-site request refused: send it from the pidlab page itself, "
                "or with Content-Type: application/json.")))
            return
        if is_api and verdict == "not-json":
            await _answer(scope, send, _not_json(
                "the body must be a JSON object, sent with Content-Type: application/json",
                "model_attributes_type"))
            return
        mint: Mint = "no"
        if is_api:
            mint = "try" if path in UNLIMITED_PATHS else "yes"
        found = self.gate.identify(scope, mint=mint)
        if isinstance(found, Refusal):
            await _refuse(scope, send, found)
            return
        identity, cookie = found
        scope[IDENTITY_SCOPE_KEY] = identity
        if cookie is not None:
            new_cookie.append(cookie_header(ID_COOKIE, cookie, secure=is_https(scope)))

        if is_api and path not in UNLIMITED_PATHS:
            refusal = self.gate.rate_refusal(identity, path)
            if refusal is not None:
                await _refuse(scope, send, refusal)
                return

        if is_api and path not in OPEN_PATHS and not identity.authorized:
            await _answer(scope, send, errors.problem(401, (
                "This server needs the access code: send it to POST /api/access "
                "(or in an X-Access-Code header).")))
            return

        if is_api and scope["method"] in _BODY_METHODS:
            body = await self._read_body(scope, receive, send)
            if body is None:
                return
            ctype = headers.get("content-type", "").split(";")[0].strip().lower()
            if body and (ctype == "application/json" or ctype.endswith("+json")):
                problem = _json_problem(body)
                if problem is not None:
                    await _answer(scope, send, _not_json(problem, "json_invalid"))
                    return
            receive = _replay(body, receive)
        await self.app(scope, receive, send)

    async def _websocket(self, scope: Scope, receive: Receive, send: Send) -> None:
        if not self.gate.hosts.allowed(Headers(scope=scope).get("host")):
            await send({"type": "websocket.close", "code": 1008})  # a 403 to the handshake
            return
        found = self.gate.identify(scope, mint="no")
        if isinstance(found, Refusal):  # too many wrong codes: treated as no code at all
            address, _ = self.gate.trust.client(scope)
            found = (Identity(id=NO_IDENTITY, label="", is_new=False, authorized=False,
                              instructor=False, address=address), None)
        scope[IDENTITY_SCOPE_KEY] = found[0]
        await self.app(scope, receive, send)

    async def _read_body(self, scope: Scope, receive: Receive, send: Send) -> bytes | None:
        """The whole body, or ``None`` after answering 413 (or when the client left)."""
        limit = self.settings.max_body_bytes
        too_big = (f"The request body is too large: at most {limit} bytes "
                   f"({limit / 2**20:g} MiB) are accepted.")
        declared = Headers(scope=scope).get("content-length")
        if declared is not None:
            try:
                if int(declared) > limit:
                    await _answer(scope, send, errors.problem(413, too_big))
                    return None
            except ValueError:
                await _answer(scope, send, errors.problem(400, "Content-Length is not a number."))
                return None
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > limit:
                await _answer(scope, send, errors.problem(413, too_big))
                return None
            chunks.append(chunk)
            if not message.get("more_body", False):
                return b"".join(chunks)


def _replay(body: bytes, receive: Receive) -> Receive:
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replay
