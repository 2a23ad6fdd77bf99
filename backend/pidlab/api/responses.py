"""Response classes: JSON through ``pidlab.encoding`` (orjson, finite numbers only), CSV."""

from __future__ import annotations

from typing import Any

from starlette.responses import Response

from pidlab.encoding import dumps


class JSONResponse(Response):
    """The API's default response: orjson, and a refusal of NaN/Infinity anywhere."""

    media_type = "application/json"

    def render(self, content: Any) -> bytes:
        return dumps(content)


class RawJSONResponse(Response):
    """Already-encoded JSON (stored documents are served without re-encoding)."""

    media_type = "application/json"


def download(content: bytes | str, filename: str, media_type: str) -> Response:
    """A file download (``Content-Disposition: attachment``)."""
    return Response(
        content,
        media_type=media_type,
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )
