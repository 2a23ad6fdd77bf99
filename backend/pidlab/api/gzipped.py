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
"""

from __future__ import annotations

import struct
import threading
import zlib
from collections import OrderedDict
from collections.abc import Hashable

from starlette.datastructures import Headers

#: The app's ``GZipMiddleware`` level (fast; a document's numbers compress well anyway).
LEVEL = 1
#: Documents smaller than this go uncompressed, as ``GZipMiddleware``'s ``minimum_size``.
MINIMUM_SIZE = 1024
#: The compressed heads kept, in bytes (a catamaran session's: about 8 kB).
CACHE_BYTES = 8 * 2**20

# ID1 ID2 CM=deflate FLG=0 MTIME=0 XFL=0 OS=255 (unknown)
_HEADER = b"\x1f\x8b\x08\x00\x00\x00\x00\x00\x00\xff"
_MAX_STORED = 0xFFFF  # a stored block holds at most this many bytes


class CompressedHead:
    """``head`` (the start of a text) as the start of a gzip stream; see the module."""

    __slots__ = ("_start", "_crc", "_size")

    def __init__(self, head: bytes, level: int = LEVEL) -> None:
        deflate = zlib.compressobj(level, zlib.DEFLATED, -zlib.MAX_WBITS)
        self._start = _HEADER + deflate.compress(head) + deflate.flush(zlib.Z_SYNC_FLUSH)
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
    out first, within :data:`CACHE_BYTES`. Thread-safe; compresses outside its lock."""

    def __init__(self, budget: int = CACHE_BYTES) -> None:
        self._budget = budget
        self._items: OrderedDict[Hashable, CompressedHead] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def get(self, key: Hashable, head: bytes) -> CompressedHead:
        with self._lock:
            found = self._items.get(key)
            if found is not None:
                self._items.move_to_end(key)
                return found
        made = CompressedHead(head)
        if made.nbytes > self._budget // 8:
            return made
        with self._lock:
            if key not in self._items:
                self._items[key] = made
                self._bytes += made.nbytes
            while self._bytes > self._budget:
                _, old = self._items.popitem(last=False)
                self._bytes -= old.nbytes
        return made


def accepts_gzip(headers: Headers) -> bool:
    """Would the app's ``GZipMiddleware`` compress a response to this request?"""
    return "gzip" in headers.get("Accept-Encoding", "")
