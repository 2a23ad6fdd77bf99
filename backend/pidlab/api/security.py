"""Where a request comes from and whether to answer it: proxies, Host, Origin, response headers."""

from __future__ import annotations

import ipaddress
import re
from collections.abc import Iterable
from typing import Literal

from starlette.datastructures import Headers
from starlette.types import Scope

IPNetwork = ipaddress.IPv4Network | ipaddress.IPv6Network

#: Host names every server answers to (IP addresses are always accepted: DNS rebinding
#: needs a name, and a lab reaches a server by its address without configuring anything).
LOCAL_HOSTS = frozenset({"localhost", "localhost.localdomain"})

#: The page: scripts and styles from the server only; no inline script, no framing.
PAGE_CSP = (
    "default-src 'self'; script-src 'self'; "
    # Plotly sets style attributes and injects its own stylesheet at run time.
    "style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; font-src 'self' data:; "
    "connect-src 'self' {ws}; worker-src 'self' blob:; object-src 'none'; base-uri 'none'; "
    "form-action 'self'; frame-ancestors 'none'"
)
#: FastAPI's /docs page loads Swagger UI from a CDN and starts it with an inline script.
DOCS_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
    "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
    "img-src 'self' data: https://fastapi.tiangolo.com; object-src 'none'; base-uri 'none'; "
    "frame-ancestors 'none'"
)
_STATIC_HEADERS = (
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    # "same-origin", not "no-referrer": with no-referrer browsers send "Origin: null"
    # on the page's own POSTs, which the cross-site check below would refuse.
    (b"referrer-policy", b"same-origin"),
    (b"cross-origin-opener-policy", b"same-origin"),
)
_JSON_TYPES = ("application/json",)
_HOST_RE = re.compile(r"^[a-z0-9.\-]+(:[0-9]{1,5})?$|^\[[0-9a-f:.]+\](:[0-9]{1,5})?$")


def parse_networks(entries: Iterable[str], setting: str) -> tuple[IPNetwork, ...]:
    """``10.0.0.1, 172.16.0.0/12`` as networks; a bad entry is a ``ValueError`` naming it."""
    out = []
    for entry in entries:
        try:
            out.append(ipaddress.ip_network(entry.strip(), strict=False))
        except ValueError:
            raise ValueError(f"{setting}: {entry!r} is not an IP address or network") from None
    return tuple(out)


def _ip(text: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    text = text.strip()
    if text.startswith("[") and "]" in text:  # [::1]:port
        text = text[1:text.index("]")]
    elif text.count(":") == 1:  # 1.2.3.4:port
        text = text.split(":")[0]
    try:
        return ipaddress.ip_address(text)
    except ValueError:
        return None


class ProxyTrust:
    """The client's address and scheme, believing ``X-Forwarded-*`` only from trusted proxies."""

    def __init__(self, trusted: tuple[IPNetwork, ...]) -> None:
        self.trusted = trusted

    def _is_trusted(self, address: str) -> bool:
        ip = _ip(address)
        return ip is not None and any(ip in net for net in self.trusted)

    def client(self, scope: Scope) -> tuple[str, str]:
        """``(address, scheme)`` of the request's real client.

        Behind trusted proxies the address is the right-most ``X-Forwarded-For``
        entry that is not itself a trusted proxy (entries further left are
        whatever the client claimed); the scheme is the nearest proxy's
        ``X-Forwarded-Proto``. Any other peer's forwarded headers are ignored.
        """
        peer = scope.get("client")
        address = str(peer[0]) if peer else "?"
        scheme = "https" if scope.get("scheme") in ("https", "wss") else "http"
        if not self.trusted or not self._is_trusted(address):
            return address, scheme
        headers = Headers(scope=scope)
        hops = [h.strip() for v in headers.getlist("x-forwarded-for") for h in v.split(",")]
        for hop in reversed([h for h in hops if h]):
            ip = _ip(hop)
            if ip is None:
                break
            address = str(ip)
            if not self._is_trusted(address):
                break
        protos = [p.strip().lower() for v in headers.getlist("x-forwarded-proto")
                  for p in v.split(",")]
        if protos and protos[-1] in ("http", "https"):
            scheme = protos[-1]
        return address, scheme


def host_name(host_header: str) -> str:
    """The host of a ``Host`` header, lowercase, without port or IPv6 brackets."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host[1:host.find("]")] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


class HostCheck:
    """Which ``Host`` headers the server answers (against DNS rebinding).

    Always: ``localhost`` and any IP address; the bind host; and the names in
    ``PIDLAB_ALLOWED_HOSTS`` (``*`` for any, ``.example.edu`` or
    ``*.example.edu`` for a domain and its subdomains).
    """

    def __init__(self, allowed: Iterable[str], bind_host: str) -> None:
        names = {host_name(a) for a in allowed if a.strip()}
        names.add(host_name(bind_host))
        self.any = "*" in names
        self.suffixes = tuple(n.lstrip("*") for n in names if n.startswith((".", "*.")))
        self.names = frozenset(n for n in names if not n.startswith((".", "*"))) | LOCAL_HOSTS

    def allowed(self, host_header: str | None) -> bool:
        """Whether to answer a request that names ``host_header``."""
        if self.any and host_header is not None and _HOST_RE.match(host_header.strip().lower()):
            return True
        if not host_header or not _HOST_RE.match(host_header.strip().lower()):
            return False
        host = host_name(host_header)
        if host in self.names or _ip(host) is not None:
            return True
        return any(host.endswith(s) or host == s[1:] for s in self.suffixes)


def _origin_ok(origin: str, host: str, allowed_origins: tuple[str, ...]) -> bool:
    origin = origin.strip().rstrip("/").lower()
    return origin in (f"http://{host}", f"https://{host}") or origin in allowed_origins


def cross_site(method: str, headers: Headers, allowed_origins: tuple[str, ...]
               ) -> Literal["ok", "cross-site", "not-json"]:
    """Whether a state-changing request may have been forged by another site (CSRF).

    ``ok``: a JSON body (a browser sends that cross-site only after a CORS
    preflight, which this server never grants), a same-origin ``Origin``, or with
    no ``Origin`` same-origin fetch metadata; also a request with neither and no
    body type, which no browser sends (``curl -X DELETE``). ``cross-site``: an
    ``Origin`` (or ``Sec-Fetch-Site``) of another site, port or scheme, which is
    what a forged form or ``fetch`` carries. ``not-json``: a form-type body with
    no browser headers at all (an old browser's form, or a script's mistake);
    the API reads only JSON, so that is bad input, refused before any route.
    """
    if method in ("GET", "HEAD", "OPTIONS"):
        return "ok"
    ctype = headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype in _JSON_TYPES or ctype.endswith("+json"):
        return "ok"
    host = headers.get("host", "").strip().lower()
    origin = headers.get("origin")
    if origin is not None:
        return "ok" if _origin_ok(origin, host, allowed_origins) else "cross-site"
    site = headers.get("sec-fetch-site")
    if site is not None:
        return "ok" if site.strip().lower() in ("same-origin", "none") else "cross-site"
    return "not-json" if ctype else "ok"


def security_headers(path: str, host: str) -> list[tuple[bytes, bytes]]:
    """The headers every response carries: CSP, nosniff, no framing, referrer policy."""
    if path == "/docs" or path.startswith("/docs/"):
        csp = DOCS_CSP
    else:
        ws = f"ws://{host} wss://{host}" if host else ""
        csp = PAGE_CSP.format(ws=ws)
    return [(b"content-security-policy", csp.encode()), *_STATIC_HEADERS]
