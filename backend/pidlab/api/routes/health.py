"""``GET /api/health``."""

from __future__ import annotations

from fastapi import APIRouter
from starlette.responses import Response

from pidlab import __version__
from pidlab.api.deps import ManagerDep
from pidlab.api.responses import JSONResponse
from pidlab.api.schemas import Health

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health", response_model=Health)
async def health(manager: ManagerDep) -> Response:
    """Liveness, the version, and how many sessions are running and waiting."""
    running, queued = manager.counts()
    return JSONResponse(
        {"status": "ok", "version": __version__, "running": running, "queued": queued}
    )
