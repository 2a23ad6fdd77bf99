"""Gzip for a document many people read: its large head compressed once, each reader's tail
appended as it is sent.

An ended session's document never changes, but every response to it ends with the reader's
own fields (``mine``, ``owner``, ``name``, times: :func:`~pidlab.api.present.joined`), so the
app's ``GZipMiddleware`` compressed all of it again for every read: 0.5–0.6 ms of the event
loop for a 55 kB catamaran session, most of what such a read cost the server (a class
opening one student's session reads it thirty times).

:class:`CompressedHead` deflates the head once and ends it at a byte boundary
(``Z_SYNC_FLUSH``). A response is that, then the reader's tail as one *stored* (not
compressed) final deflate block, then the gzip trailer, whose CRC-32 continues the head's:
one valid gzip stream (RFC 1951 §3.2.4, RFC 1952) of the whole text, made in microseconds.
The tail is a few hundred bytes; compressing it would save almost nothing.

Both these heads and the app's other gzipped responses (:class:`GZipMiddleware`) are
deflated by ISA-L (``isal``) rather than zlib: the same format, read by any gzip reader,
in about a fifth of the time (a finished catamaran session's 55 kB document: 0.10 against
0.45 ms at level 1, and 19.2 kB against 20.2 kB). Interleaved servers answering
``POST ?wait``, one of each way: 21.34 and 21.39 ms with zlib, 20.30 and 20.08 ms with
ISA-L, more than the 0.35 ms the compression alone accounts for (the rest is not traced).
"""

from __future__ import annotations

import struct
import threading
import zlib
from collections import OrderedDict
from collections.abc import Hashable

from isal import isal_zlib
from starlette.datastructures import Headers
from starlette.middleware import gzip as starlette_gzip
from starlette.types import Receive, Scope, Send

#: The deflate level of every gzipped response (ISA-L's are 0 to 3; 1 is fast, and a
#: document's numbers compress well anyway).
LEVEL = 1
#: Documents smaller than this go uncompressed, as ``GZipMiddleware``'s ``minimum_size``.
MINIMUM_SIZE = 1024
#: The compressed heads kept, in bytes (a catamaran session's: about 8 kB).
CACHE_BYTES = 8 * 2**20
#: How long a reader waits for a head another thread is compressing (a large document's
#: takes a few milliseconds) before it compresses its own.
MAKING_WAIT_SECONDS = 1.0

# ID1 ID2 CM=deflate FLG=0 MTIME=0 XFL=0 OS=255 (unknown)
_HEADER = b"\x1f\x8b\x08\x00\x00\x00\x00\x00\x00\xff"
_MAX_STORED = 0xFFFF  # a stored block holds at most this many bytes


class CompressedHead:
    """``head`` (the start of a text) as the start of a gzip stream; see the module."""

    __slots__ = ("_start", "_crc", "_size")

    def __init__(self, head: bytes, level: int = LEVEL) -> None:
        deflate = isal_zlib.compressobj(level, isal_zlib.DEFLATED, -isal_zlib.MAX_WBITS)
        self._start = _HEADER + deflate.compress(head) + deflate.flush(isal_zlib.Z_SYNC_FLUSH)
        self._crc = zlib.crc32(head)
        self._size = len(head)

    @property
    def nbytes(self) -> int:
        return len(self._start)

    def finish(self, tail: bytes) -> bytes:
        """The gzip stream of ``head + tail``."""
        blocks = []
        for start in range(0, max(len(tail), 1), _MAX_STORED):
            chunk = tail[start:start + _MAX_STORED]
            final = start + _MAX_STORED >= len(tail)
            # BFINAL, BTYPE = 00 (stored), padded to the byte; LEN and its complement
            blocks.append(struct.pack("<BHH", 1 if final else 0, len(chunk),
                                      len(chunk) ^ 0xFFFF) + chunk)
        trailer = struct.pack("<II", zlib.crc32(tail, self._crc),
                              (self._size + len(tail)) & 0xFFFFFFFF)
        return b"".join([self._start, *blocks, trailer])


class HeadCache:
    """Compressed heads by key (e.g. a session's id and last update), least recently used
    out first, within :data:`CACHE_BYTES`. Thread-safe; compresses outside its lock, and a
    key's head once: a second caller meanwhile waits for the first one's."""

    def __init__(self, budget: int = CACHE_BYTES) -> None:
        self._budget = budget
        self._items: OrderedDict[Hashable, CompressedHead] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self._making: dict[Hashable, _Making] = {}

    def get(self, key: Hashable, head: bytes) -> CompressedHead:
        with self._lock:
            found = self._items.get(key)
            if found is not None:
                self._items.move_to_end(key)
                return found
            making = self._making.get(key)
            if making is None:
                self._making[key] = mine = _Making()
        if making is not None:  # being compressed by another thread: it takes far less
            if making.done.wait(MAKING_WAIT_SECONDS) and making.head is not None:
                return making.head  # kept or not (too large), the same head
            return CompressedHead(head)
        try:
            mine.head = made = CompressedHead(head)
            with self._lock:
                if made.nbytes <= self._budget // 8 and key not in self._items:
                    self._items[key] = made
                    self._bytes += made.nbytes
                while self._bytes > self._budget:
                    _, old = self._items.popitem(last=False)
                    self._bytes -= old.nbytes
        finally:
            with self._lock:
                del self._making[key]
            mine.done.set()
        return made


class _Making:
    """A head being compressed: set ``done`` once ``head`` is made (or failed)."""

    __slots__ = ("done", "head")

    def __init__(self) -> None:
        self.done = threading.Event()
        self.head: CompressedHead | None = None


def accepts_gzip(headers: Headers) -> bool:
    """Would the app's ``GZipMiddleware`` compress a response to this request?"""
    return "gzip" in headers.get("Accept-Encoding", "")


class GZipResponder(starlette_gzip.GZipResponder):
    """Starlette's gzip responder, deflating with ISA-L (see the module)."""

    @property
    def compressor(self) -> isal_zlib.Compress:  # type: ignore[override]
        if self._compressor is None:
            self._compressor = isal_zlib.compressobj(  # type: ignore[assignment]
                self.compresslevel, isal_zlib.DEFLATED, 16 + isal_zlib.MAX_WBITS)
        return self._compressor  # type: ignore[return-value]


class GZipMiddleware(starlette_gzip.GZipMiddleware):
    """Starlette's ``GZipMiddleware`` (what it compresses, and when), with
    :class:`GZipResponder`: ISA-L's deflate."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not accepts_gzip(Headers(scope=scope)):
            await super().__call__(scope, receive, send)
            return
        responder = GZipResponder(self.app, self.minimum_size, compresslevel=self.compresslevel,
                                  thread_minimum_size=self.thread_minimum_size,
                                  exclude_content_types=self.exclude_content_types)
        await responder(scope, receive, send)
