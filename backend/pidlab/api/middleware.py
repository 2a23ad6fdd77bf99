"""The gate every request passes: identity cookie, access code, rate limit, body size and JSON."""

from __future__ import annotations

import json
from http.cookies import SimpleCookie
from typing import Any

from starlette.datastructures import Headers, MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from pidlab.encoding import dumps
from pidlab.service.identity import ACCESS_HEADER, ID_COOKIE, Credentials, Identity
from pidlab.service.limits import RateLimiter
from pidlab.service.settings import Settings

IDENTITY_SCOPE_KEY = "pidlab.identity"
COOKIE_MAX_AGE = 400 * 24 * 3600  # the longest browsers keep a cookie

#: /api routes that work without the access code.
OPEN_PATHS = frozenset({"/api/health", "/api/access", "/api/me"})
#: /api routes that are not rate limited.
UNLIMITED_PATHS = frozenset({"/api/health"})
_BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})


def parse_cookies(headers: Headers) -> dict[str, str]:
    """Cookies of a request (malformed ones ignored)."""
    raw = headers.get("cookie")
    if not raw:
        return {}
    jar: SimpleCookie = SimpleCookie()
    try:
        jar.load(raw)
    except Exception:  # http.cookies raises CookieError on garbage
        return {}
    return {k: m.value for k, m in jar.items()}


def identify(scope: Scope, credentials: Credentials) -> tuple[Identity, str | None]:
    """Who is calling, and the cookie value to set when the identity is new."""
    headers = Headers(scope=scope)
    cookies = parse_cookies(headers)
    header = headers.get(ACCESS_HEADER)
    ident = credentials.parse_identity(cookies.get(ID_COOKIE))
    new_cookie = None
    if ident is None:
        ident, new_cookie = credentials.new_identity()
    identity = Identity(
        id=ident,
        label=credentials.label(ident),
        is_new=new_cookie is not None,
        authorized=credentials.is_authorized(cookies, header),
        instructor=credentials.is_instructor(cookies, header),
    )
    return identity, new_cookie


def cookie_header(name: str, value: str, *, secure: bool, max_age: int = COOKIE_MAX_AGE) -> str:
    """A ``Set-Cookie`` value: HttpOnly, SameSite=Lax, whole site."""
    parts = [f"{name}={value}", "Path=/", f"Max-Age={max_age}", "HttpOnly", "SameSite=Lax"]
    if secure:
        parts.append("Secure")
    return "; ".join(parts)


async def _send_json(send: Send, status: int, content: Any,
                     headers: dict[str, str] | None = None) -> None:
    body = dumps(content)
    raw = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    raw += [(k.lower().encode(), v.encode()) for k, v in (headers or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": raw})
    await send({"type": "http.response.body", "body": body})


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

    * gives each caller an anonymous identity (signed ``pidlab_id`` cookie, set on
      its first response, static files included);
    * with an access code configured, answers 401 on ``/api`` routes other than
      ``OPEN_PATHS`` without the access cookie or ``X-Access-Code`` header;
    * rate-limits ``/api`` per identity (callers without a valid cookie share a
      bucket per client address), answering 429 with ``Retry-After``;
    * refuses request bodies over ``max_body_bytes`` with 413 (declared or
      streamed) and bodies that are not JSON with 422.
    """

    def __init__(self, app: ASGIApp, *, settings: Settings, credentials: Credentials,
                 limiter: RateLimiter) -> None:
        self.app = app
        self.settings = settings
        self.credentials = credentials
        self.limiter = limiter

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":
            scope[IDENTITY_SCOPE_KEY], _ = identify(scope, self.credentials)
            await self.app(scope, receive, send)
            return
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        identity, new_cookie = identify(scope, self.credentials)
        scope[IDENTITY_SCOPE_KEY] = identity
        path: str = scope["path"]
        is_api = path == "/api" or path.startswith("/api/")

        if new_cookie is not None:
            secure = scope.get("scheme") == "https"
            set_cookie = cookie_header(ID_COOKIE, new_cookie, secure=secure)
            inner_send = send

            async def send_with_cookie(message: Message) -> None:
                if message["type"] == "http.response.start":
                    MutableHeaders(scope=message).append("set-cookie", set_cookie)
                await inner_send(message)

            send = send_with_cookie

        if is_api and path not in UNLIMITED_PATHS:
            client = scope.get("client")
            key = identity.id if not identity.is_new else f"addr:{client[0] if client else '?'}"
            wait = self.limiter.acquire(key)
            if wait > 0:
                retry = max(1, int(wait + 0.999))
                rate = self.settings.rate
                await _send_json(send, 429, {"detail": (
                    f"Too many requests: at most {rate:g} per second "
                    f"(bursts of {self.settings.bucket_size:g}). Try again in {retry} s.")},
                    {"Retry-After": str(retry)})
                return

        if is_api and path not in OPEN_PATHS and not identity.authorized:
            await _send_json(send, 401, {"detail": (
                "This server needs the access code: send it to POST /api/access "
                "(or in an X-Access-Code header).")})
            return

        if is_api and scope["method"] in _BODY_METHODS:
            body = await self._read_body(scope, receive, send)
            if body is None:
                return
            ctype = Headers(scope=scope).get("content-type", "").split(";")[0].strip().lower()
            if body and (ctype == "application/json" or ctype.endswith("+json")):
                problem = _json_problem(body)
                if problem is not None:
                    await _send_json(send, 422, {"detail": [
                        {"loc": ["body"], "msg": problem, "type": "json_invalid"}]})
                    return
            receive = _replay(body, receive)
        await self.app(scope, receive, send)

    async def _read_body(self, scope: Scope, receive: Receive, send: Send) -> bytes | None:
        """The whole body, or ``None`` after answering 413 (or when the client left)."""
        limit = self.settings.max_body_bytes
        too_big = {"detail": (
            f"The request body is too large: at most {limit} bytes "
            f"({limit / 2**20:g} MiB) are accepted.")}
        declared = Headers(scope=scope).get("content-length")
        if declared is not None:
            try:
                if int(declared) > limit:
                    await _send_json(send, 413, too_big, {"Connection": "close"})
                    return None
            except ValueError:
                await _send_json(send, 400, {"detail": "Content-Length is not a number."})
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
                await _send_json(send, 413, too_big, {"Connection": "close"})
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
