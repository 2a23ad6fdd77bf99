"""How ``pidlab serve`` runs uvicorn: connection limits and read deadlines from Settings.

uvicorn caps connections (``limit_concurrency``: over it, new requests get 503) and
closes idle keep-alive connections, but it has no deadline for *receiving* a request:
its keep-alive timer is cancelled by the first byte, so a client that sends half a
request line and then nothing holds a connection (and a file descriptor) forever.
:class:`ReadDeadlines` wraps uvicorn's HTTP protocol with two deadlines:

- ``header_timeout``: the request line and headers must be complete this many seconds
  after the connection opened (or after the first byte of the next request on a
  keep-alive connection); otherwise the server answers 408 and closes.
- ``body_timeout``: the body must be complete this many seconds after the headers;
  otherwise the connection is closed (the route sees a disconnect).

Neither applies once the request is in: a long computation or a WebSocket stream is
never cut by them.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

import uvicorn
from uvicorn.protocols.http.auto import AutoHTTPProtocol

from pidlab.service.settings import Settings

log = logging.getLogger("pidlab")

#: File descriptors the server needs besides its client connections (SQLite, numba
#: caches, the listening socket, logs): added when raising the open-files limit.
SPARE_FILES = 256

_TIMEOUT_BODY = b"the request did not arrive in time\n"
_TIMEOUT_RESPONSE = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\n"
                     b"connection: close\r\ncontent-length: %d\r\n\r\n%s"
                     % (len(_TIMEOUT_BODY), _TIMEOUT_BODY))


class ReadDeadlines:
    """Mixin over a uvicorn HTTP protocol class: deadlines for receiving each request."""

    header_timeout: float = 10.0
    body_timeout: float = 30.0

    # attributes of the uvicorn protocol this mixin is combined with
    transport: asyncio.Transport
    cycle: Any
    loop: asyncio.AbstractEventLoop

    def connection_made(self, transport: asyncio.Transport) -> None:
        self._deadline: asyncio.TimerHandle | None = None
        super().connection_made(transport)  # type: ignore[misc]
        self._phase = "headers"
        self._watched: Any = None
        self._arm(self.header_timeout)

    def data_received(self, data: bytes) -> None:
        super().data_received(data)  # type: ignore[misc]
        if self.transport.is_closing() or self.transport.get_protocol() is not self:
            self._disarm()  # closed, or upgraded to a WebSocket: no longer ours to time
            return
        cycle = self.cycle
        if cycle is not None and cycle is not self._watched:  # a new request's headers are in
            self._watched = cycle
            self._disarm()
            self._phase = "idle"
            if cycle.more_body:
                self._phase = "body"
                self._arm(self.body_timeout)
        elif self._phase == "body" and cycle is not None and not cycle.more_body:
            self._disarm()  # the body is complete
            self._phase = "idle"
        elif self._deadline is None and (cycle is None or cycle.response_complete):
            self._phase = "headers"  # the first bytes of the next request on this connection
            self._arm(self.header_timeout)

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)  # type: ignore[misc]

    def _arm(self, seconds: float) -> None:
        self._disarm()
        self._deadline = self.loop.call_later(seconds, self._expired)

    def _disarm(self) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
            self._deadline = None

    def _expired(self) -> None:
        self._deadline = None
        if self.transport.is_closing() or self.transport.get_protocol() is not self:
            return
        cycle = self.cycle
        if cycle is None or cycle.response_complete:  # nothing of ours is being written
            self.transport.write(_TIMEOUT_RESPONSE)
        self.transport.close()


def protocol_class(settings: Settings) -> type[asyncio.Protocol]:
    """uvicorn's own HTTP protocol (httptools, else h11) with the settings' deadlines."""
    return type("PidlabHTTPProtocol", (ReadDeadlines, AutoHTTPProtocol), {
        "header_timeout": settings.header_timeout,
        "body_timeout": settings.body_timeout,
    })


def uvicorn_config(settings: Settings, app: Any = None, log_level: str = "info") -> uvicorn.Config:
    """The uvicorn configuration of ``pidlab serve`` (``app`` defaults to ``create_app``)."""
    if app is None:
        from pidlab.api.main import create_app

        app = create_app(settings, freeze=True)  # a process of its own
    return uvicorn.Config(
        app, host=settings.host, port=settings.port, log_level=log_level,
        http=protocol_class(settings),
        limit_concurrency=settings.max_connections,
        backlog=settings.backlog,
        timeout_keep_alive=settings.keep_alive_timeout,
        # X-Forwarded-* are not trusted by uvicorn itself; the app decides (docs/instructors.md).
        proxy_headers=False,
        # Frames are JSON numbers that deflate poorly for their CPU cost on the event loop
        # (measured: per-student stream time about halved without it in bench/lab_load.py).
        ws_per_message_deflate=False,
    )


class Server(uvicorn.Server):
    """uvicorn's server, which first wakes the reads waiting for a session's end.

    uvicorn's shutdown waits for every request in flight before the application's own
    (which ends the sessions); a read waiting up to ``MAX_READ_WAIT`` seconds for a
    session's end would hold it up that long. The app's
    :class:`~pidlab.service.hub.Draining` makes them answer at once.
    """

    async def shutdown(self, sockets: list[Any] | None = None) -> None:
        draining = getattr(getattr(self.config.app, "state", None), "draining", None)
        if draining is not None:
            draining.start()
        await super().shutdown(sockets)


def raise_open_files_limit(wanted: int) -> int:
    """Raise the soft RLIMIT_NOFILE towards ``wanted`` (never above the hard limit).

    Returns the soft limit in force afterwards (or ``wanted`` where there is none).
    """
    try:
        import resource
    except ImportError:  # not a Unix
        return wanted
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = wanted if hard == resource.RLIM_INFINITY else min(hard, wanted)
    if soft != resource.RLIM_INFINITY and soft < target:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):
            pass
    return wanted if soft == resource.RLIM_INFINITY else int(soft)


def serve(settings: Settings, log_level: str = "info") -> None:
    """Run the server until SIGINT/SIGTERM."""
    config = uvicorn_config(settings, log_level=log_level)
    files = raise_open_files_limit(settings.max_connections + SPARE_FILES)
    if files < settings.max_connections + SPARE_FILES:
        log.warning("only %d open files allowed: fewer connections than PIDLAB_MAX_CONNECTIONS=%d "
                    "can be served (raise `ulimit -n`)", files, settings.max_connections)
    Server(config).run()
