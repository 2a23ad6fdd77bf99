"""Files the server sends as they are, kept in memory as they are and gzipped.

Used for the vendored libraries (``routes/vendor.py``) and the front end's own files
(``main.FrontendFiles``): Starlette's ``FileResponse`` reads a file in worker threads and the
gzip middleware compresses it again on every request, about 3.5 ms of the server's CPU per
file, and a cold page load asks for 36 of them while the browser wants both cores.
"""

from __future__ import annotations

import gzip
import os
import threading
from pathlib import Path


class Asset:
    """One file's bytes and their gzip, read again when the file's size or mtime change."""

    def __init__(self, path: Path) -> None:
        self._lock = threading.Lock()
        self._path = path
        self._key: tuple[int, int] | None = None
        self.raw = b""
        self.gz = b""
        self.etag = ""

    def load(self, st: os.stat_result | None = None) -> None:
        """Make sure the bytes are the file's (``st``: its stat, when the caller has it)."""
        st = st or self._path.stat()
        key = (st.st_size, st.st_mtime_ns)
        with self._lock:
            if key == self._key:
                return
            raw = self._path.read_bytes()
            self.raw, self.gz = raw, gzip.compress(raw, compresslevel=6, mtime=0)
            self.etag = f'"{st.st_size:x}-{int(st.st_mtime):x}"'
            self._key = key

    def body(self, accept_encoding: str) -> tuple[bytes, dict[str, str]]:
        """The bytes to send and the headers that say how (gzip when the client takes it)."""
        if "gzip" in accept_encoding:
            return self.gz, {"Content-Encoding": "gzip", "Vary": "Accept-Encoding"}
        return self.raw, {"Vary": "Accept-Encoding"}
