"""Anonymous identities in a signed cookie, and the access/instructor credentials."""

from __future__ import annotations

import base64
import hashlib
import hmac
import re
import secrets
from dataclasses import dataclass
from typing import Literal

ID_COOKIE = "pidlab_id"
ACCESS_COOKIE = "pidlab_access"
INSTRUCTOR_COOKIE = "pidlab_instructor"
ACCESS_HEADER = "x-access-code"

Role = Literal["student", "instructor"]

_ID_RE = re.compile(r"^[A-Za-z0-9_-]{16,64}$")


@dataclass(frozen=True)
class Identity:
    """Who is calling, as far as the server can tell.

    ``id`` is the anonymous identity (owner of sessions); ``is_new`` means the
    cookie has to be set on this response; ``authorized`` is whether the caller
    may use the API when an access code is configured; ``instructor`` whether it
    holds the instructor credential.
    """

    id: str
    label: str
    is_new: bool
    authorized: bool
    instructor: bool


class Credentials:
    """Signs identity cookies and checks access codes, keyed by the server secret.

    Codes are only ever compared with ``hmac.compare_digest``; a cookie holds
    an HMAC of the code, never the code, so changing the code invalidates it.
    """

    def __init__(self, secret: bytes, access_code: str | None, instructor_code: str | None) -> None:
        self._secret = secret
        self._access_code = access_code
        self._instructor_code = instructor_code or access_code

    @property
    def access_required(self) -> bool:
        """Whether an access code protects the API."""
        return self._access_code is not None

    @property
    def instructor_enabled(self) -> bool:
        """Whether an instructor credential exists at all."""
        return self._instructor_code is not None

    # -- identity cookie ---------------------------------------------------
    def _sign(self, value: str) -> str:
        mac = hmac.new(self._secret, b"id:" + value.encode(), hashlib.sha256).digest()[:16]
        return base64.urlsafe_b64encode(mac).decode().rstrip("=")

    def new_identity(self) -> tuple[str, str]:
        """A fresh identity id and its cookie value."""
        ident = secrets.token_urlsafe(18)
        return ident, f"{ident}.{self._sign(ident)}"

    def parse_identity(self, cookie: str | None) -> str | None:
        """The identity id in a cookie value, or ``None`` if it is missing or forged."""
        if not cookie or cookie.count(".") != 1:
            return None
        ident, sig = cookie.split(".")
        if not _ID_RE.match(ident):
            return None
        return ident if hmac.compare_digest(sig, self._sign(ident)) else None

    def label(self, ident: str) -> str:
        """A short public name for an identity that does not reveal it."""
        digest = hmac.new(self._secret, b"label:" + ident.encode(), hashlib.sha256).hexdigest()
        return f"guest-{digest[:6]}"

    # -- access and instructor credentials ---------------------------------
    def _token(self, role: Role) -> str | None:
        code = self._access_code if role == "student" else self._instructor_code
        if code is None:
            return None
        msg = f"{role}:".encode() + code.encode()
        return hmac.new(self._secret, msg, hashlib.sha256).hexdigest()

    def check_code(self, code: str, role: Role) -> str | None:
        """The cookie value granting ``role`` if ``code`` is right, else ``None``."""
        expected = self._access_code if role == "student" else self._instructor_code
        if expected is None or not hmac.compare_digest(code.encode(), expected.encode()):
            return None
        return self._token(role)

    def _valid(self, token: str | None, role: Role) -> bool:
        expected = self._token(role)
        return bool(token) and expected is not None and hmac.compare_digest(
            str(token).encode(), expected.encode()
        )

    def _header_is(self, header: str | None, role: Role) -> bool:
        expected = self._access_code if role == "student" else self._instructor_code
        return (
            header is not None
            and expected is not None
            and hmac.compare_digest(header.encode(), expected.encode())
        )

    def is_instructor(self, cookies: dict[str, str], header: str | None) -> bool:
        """Whether the caller holds the instructor credential (cookie or header)."""
        return self._valid(cookies.get(INSTRUCTOR_COOKIE), "instructor") or self._header_is(
            header, "instructor"
        )

    def is_authorized(self, cookies: dict[str, str], header: str | None) -> bool:
        """Whether the caller may use the API (always, when no access code is set)."""
        if not self.access_required:
            return True
        return (
            self._valid(cookies.get(ACCESS_COOKIE), "student")
            or self._header_is(header, "student")
            or self.is_instructor(cookies, header)
        )
