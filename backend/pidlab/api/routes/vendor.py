"""``/vendor/plotly.min.js`` from the installed plotly package, gzipped once, cached long."""

from __future__ import annotations

import gzip
import importlib.util
import threading
from pathlib import Path

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool
from starlette.responses import Response

from pidlab.api.errors import problem

router = APIRouter(prefix="/vendor", tags=["vendor"], include_in_schema=False)

CACHE_CONTROL = "public, max-age=2592000"  # 30 days; the ETag changes with the plotly version


def plotly_path() -> Path | None:
    """``plotly/package_data/plotly.min.js`` of the installed plotly (without importing it)."""
    spec = importlib.util.find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        path = Path(folder) / "package_data" / "plotly.min.js"
        if path.is_file():
            return path
    return None


class _Asset:
    """One file kept in memory as it is and gzipped, with an ETag from size and mtime."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._key: tuple[str, int, float] | None = None
        self.raw = b""
        self.gz = b""
        self.etag = ""

    def load(self, path: Path) -> None:
        st = path.stat()
        key = (str(path), st.st_size, st.st_mtime)
        with self._lock:
            if key == self._key:
                return
            raw = path.read_bytes()
            self.raw, self.gz = raw, gzip.compress(raw, compresslevel=6, mtime=0)
            self.etag = f'"{st.st_size:x}-{int(st.st_mtime):x}"'
            self._key = key


_plotly = _Asset()


@router.get("/plotly.min.js")
async def plotly_js(request: Request) -> Response:
    """Plotly, so the page needs no CDN."""
    path = plotly_path()
    if path is None:
        return problem(404, "plotly is not installed on the server")
    await run_in_threadpool(_plotly.load, path)
    headers = {"ETag": _plotly.etag, "Cache-Control": CACHE_CONTROL, "Vary": "Accept-Encoding"}
    if _plotly.etag in request.headers.get("if-none-match", ""):
        return Response(status_code=304, headers=headers)
    if "gzip" in request.headers.get("accept-encoding", ""):
        headers["Content-Encoding"] = "gzip"
        return Response(_plotly.gz, media_type="text/javascript", headers=headers)
    return Response(_plotly.raw, media_type="text/javascript", headers=headers)
