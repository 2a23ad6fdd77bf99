"""Response classes: JSON through ``pidlab.encoding`` (orjson, finite numbers only), downloads."""

from __future__ import annotations

from typing import Any

from starlette.responses import JSONResponse as _StarletteJSON
from starlette.responses import Response

from pidlab.encoding import dumps


class JSONResponse(_StarletteJSON):
    """The API's default response: orjson, and a refusal of NaN/Infinity anywhere.

    A subclass of Starlette's ``JSONResponse`` so FastAPI documents the route's
    response model in the OpenAPI schema.
    """

    def render(self, content: Any) -> bytes:
        return dumps(content)


class RawJSONResponse(_StarletteJSON):
    """Already-encoded JSON (encoded off the event loop, or served as stored)."""

    def render(self, content: Any) -> bytes:
        if not isinstance(content, bytes):
            raise TypeError(f"RawJSONResponse takes encoded bytes, not {type(content).__name__}")
        return content


def download(content: bytes | str, filename: str, media_type: str) -> Response:
    """A file download (``Content-Disposition: attachment``)."""
    return Response(
        content,
        media_type=media_type,
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )
