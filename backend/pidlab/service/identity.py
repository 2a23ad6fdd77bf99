"""Anonymous identities in a signed cookie, and the access/instructor credentials."""

from __future__ import annotations

import base64
import functools
import hashlib
import hmac
import re
import secrets
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

ID_COOKIE = "pidlab_id"
ACCESS_COOKIE = "pidlab_access"
INSTRUCTOR_COOKIE = "pidlab_instructor"
ACCESS_HEADER = "x-access-code"

Role = Literal["student", "instructor"]

_ID_RE = re.compile(r"^[A-Za-z0-9_-]{16,64}$")
#: The id of a caller that has no identity yet (before the access code, when one is set).
NO_IDENTITY = ""
#: Identity ids whose signature and label are kept, the most recently seen (a lab's students
#: and then some; a student rotating forged ids only pushes out the oldest).
IDS_KEPT = 4096


@dataclass(frozen=True)
class Identity:
    """Who is calling, as far as the server can tell.

    ``id`` is the anonymous identity (owner of sessions), ``NO_IDENTITY`` for a
    caller that has not given the access code yet; ``is_new`` means the cookie
    has to be set on this response; ``authorized`` is whether the caller may use
    the API when an access code is configured; ``instructor`` whether it holds
    the instructor credential; ``address`` the client's address (the forwarded
    one only from a trusted proxy), which per-address limits key on.
    """

    id: str
    label: str
    is_new: bool
    authorized: bool
    instructor: bool
    address: str = "?"


@dataclass(frozen=True)
class CodeCheck:
    """What the credentials of one request prove.

    ``wrong_header`` is set when an ``X-Access-Code`` header was sent that is
    none of the configured codes: a guess, which the caller pays for.
    """

    authorized: bool
    instructor: bool
    wrong_header: bool


class Credentials:
    """Signs identity cookies and checks access codes, keyed by the server secret.

    Codes are only ever compared with ``hmac.compare_digest``. An access cookie
    holds a fingerprint of the code (never the code), a random nonce and a signed
    timestamp: changing the code invalidates it, it expires ``max_age`` seconds
    after it was issued whatever the browser does, and signing out revokes its
    nonce. There is no fallback: without an instructor code nobody is instructor.
    """

    def __init__(self, secret: bytes, access_code: str | None, instructor_code: str | None, *,
                 access_max_age: int = 7 * 24 * 3600, instructor_max_age: int = 12 * 3600,
                 clock: Callable[[], float] = time.time) -> None:
        self._secret = secret
        self._codes: dict[Role, str | None] = {"student": access_code,
                                               "instructor": instructor_code}
        self.max_age: dict[Role, int] = {"student": access_max_age,
                                         "instructor": instructor_max_age}
        self._clock = clock
        self._signers = {role: TimestampSigner(secret, salt=f"pidlab-access-{role}", clock=clock)
                         for role in ("student", "instructor")}
        self._revoked: dict[str, float] = {}  # nonce -> when its token would expire anyway
        # every request of a student checks its cookie's signature and makes its label: two
        # HMACs of the same id each time (7 % of the event loop's time in a profile of
        # sessions read by waiting); the ids seen lately keep theirs
        self._sign: Callable[[str], str] = functools.lru_cache(IDS_KEPT)(self._signature)
        self._labels: Callable[[str], str] = functools.lru_cache(IDS_KEPT)(self._label)

    @property
    def access_required(self) -> bool:
        """Whether an access code protects the API."""
        return self._codes["student"] is not None

    @property
    def instructor_enabled(self) -> bool:
        """Whether an instructor credential exists at all."""
        return self._codes["instructor"] is not None

    # -- identity cookie ---------------------------------------------------
    def _signature(self, value: str) -> str:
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
        return self._labels(ident)

    def _label(self, ident: str) -> str:
        digest = hmac.new(self._secret, b"label:" + ident.encode(), hashlib.sha256).hexdigest()
        return f"guest-{digest[:6]}"

    # -- access and instructor credentials ---------------------------------
    def _fingerprint(self, role: Role) -> str | None:
        code = self._codes[role]
        if code is None:
            return None
        msg = f"{role}:".encode() + code.encode()
        return hmac.new(self._secret, msg, hashlib.sha256).hexdigest()[:32]

    def _code_is(self, code: str | None, role: Role) -> bool:
        expected = self._codes[role]
        return (code is not None and expected is not None
                and hmac.compare_digest(code.encode(), expected.encode()))

    def check_code(self, code: str, role: Role) -> str | None:
        """The cookie value granting ``role`` if ``code`` is right, else ``None``."""
        if not self._code_is(code, role):
            return None
        payload = f"{self._fingerprint(role)}.{secrets.token_urlsafe(12)}"
        return self._signers[role].sign(payload)

    def _nonce(self, token: str | None, role: Role) -> str | None:
        """The nonce of a valid, unexpired, unrevoked ``role`` token, else ``None``."""
        fingerprint = self._fingerprint(role)
        if not token or fingerprint is None:
            return None
        payload = self._signers[role].unsign(token, max_age=self.max_age[role])
        if payload is None:
            return None
        held, _, nonce = payload.partition(".")
        if not hmac.compare_digest(held, fingerprint) or not nonce or nonce in self._revoked:
            return None
        return nonce

    def revoke(self, token: str | None, role: Role) -> bool:
        """Make a token invalid before it expires (sign-out); ``False`` if it was not valid."""
        nonce = self._nonce(token, role)
        if nonce is None:
            return False
        now = self._clock()
        self._revoked = {n: t for n, t in self._revoked.items() if t > now}
        self._revoked[nonce] = now + self.max_age[role]
        return True

    def check(self, cookies: Mapping[str, str], header: str | None) -> CodeCheck:
        """What the cookies and ``X-Access-Code`` header of a request prove."""
        header_student = self._code_is(header, "student")
        header_instructor = self._code_is(header, "instructor")
        instructor = header_instructor or (
            self._nonce(cookies.get(INSTRUCTOR_COOKIE), "instructor") is not None)
        authorized = (not self.access_required or instructor or header_student
                      or self._nonce(cookies.get(ACCESS_COOKIE), "student") is not None)
        any_code = self.access_required or self.instructor_enabled
        wrong = header is not None and any_code and not (header_student or header_instructor)
        return CodeCheck(authorized=authorized, instructor=instructor, wrong_header=wrong)

    def is_instructor(self, cookies: Mapping[str, str], header: str | None) -> bool:
        """Whether the caller holds the instructor credential (cookie or header)."""
        return self.check(cookies, header).instructor

    def is_authorized(self, cookies: Mapping[str, str], header: str | None) -> bool:
        """Whether the caller may use the API (always, when no access code is set)."""
        return self.check(cookies, header).authorized


class TimestampSigner:
    """``value.timestamp.mac``: a value and when it was signed, under an HMAC-SHA256.

    The same idea as ``itsdangerous.TimestampSigner``, in the dozen lines this needs
    (no dependency for it); ``clock`` is injectable so tests need not wait.
    """

    def __init__(self, secret: bytes, *, salt: str, clock: Callable[[], float]) -> None:
        self._key = hmac.new(secret, b"signer:" + salt.encode(), hashlib.sha256).digest()
        self._clock = clock

    def _mac(self, signed: str) -> str:
        mac = hmac.new(self._key, signed.encode(), hashlib.sha256).digest()
        return base64.urlsafe_b64encode(mac).decode().rstrip("=")

    def sign(self, value: str) -> str:
        """``value`` with the current time, signed."""
        signed = f"{value}.{int(self._clock()):x}"
        return f"{signed}.{self._mac(signed)}"

    def unsign(self, token: str, *, max_age: float) -> str | None:
        """The value, if the signature holds and it was signed at most ``max_age`` s ago."""
        signed, _, mac = token.rpartition(".")
        if not signed or not hmac.compare_digest(mac.encode(), self._mac(signed).encode()):
            return None
        value, _, stamp = signed.rpartition(".")
        try:
            age = self._clock() - int(stamp, 16)
        except ValueError:
            return None
        return value if 0 <= age <= max_age else None
