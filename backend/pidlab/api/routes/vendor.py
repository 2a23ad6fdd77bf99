"""``/vendor/<file>``: the vendored browser libraries of ``frontend/vendor``, gzipped once, immutable.

Every file name carries its version (``plotly-cartesian-4.1.1.min.js``), so a file never
changes under its URL and browsers may keep it for a year without revalidating.
"""

from __future__ import annotations

import re
import threading
from pathlib import Path

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool
from starlette.responses import Response

import pidlab
from pidlab.api.assets import Asset
from pidlab.api.problems import NotFound

router = APIRouter(prefix="/vendor", tags=["vendor"], include_in_schema=False)

CACHE_CONTROL = "public, max-age=31536000, immutable"
# A versioned script, its licence or its notes: nothing else is served from here.
_NAME = re.compile(r"^[a-z0-9][a-z0-9.-]*-\d+\.\d+\.\d+(\.min\.js|\.LICENSE)$|^README\.md$")
_TYPES = {".js": "text/javascript", ".LICENSE": "text/plain", ".md": "text/markdown"}


def vendor_dir() -> Path | None:
    """``frontend/vendor`` inside the installed wheel, else in the checkout."""
    for root in (Path(pidlab.__file__).resolve().parent / "frontend",
                 Path(__file__).resolve().parents[4] / "frontend"):
        if (root / "vendor").is_dir():
            return root / "vendor"
    return None


_assets: dict[str, Asset] = {}
_assets_lock = threading.Lock()


def _asset(name: str) -> Asset | None:
    folder = vendor_dir()
    if folder is None or not _NAME.match(name) or not (folder / name).is_file():
        return None
    with _assets_lock:
        return _assets.setdefault(name, Asset(folder / name))


@router.get("/{name}")
async def vendored(name: str, request: Request) -> Response:
    """A vendored library, so the page needs no CDN."""
    asset = _asset(name)
    if asset is None:
        raise NotFound(f"no vendored file {name!r}")
    await run_in_threadpool(asset.load)
    media = next((t for ext, t in _TYPES.items() if name.endswith(ext)), "application/octet-stream")
    headers = {"ETag": asset.etag, "Cache-Control": CACHE_CONTROL, "Vary": "Accept-Encoding"}
    if asset.etag in request.headers.get("if-none-match", ""):
        return Response(status_code=304, headers=headers)
    body, how = asset.body(request.headers.get("accept-encoding", ""))
    return Response(body, media_type=media, headers={**headers, **how})
