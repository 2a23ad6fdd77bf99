"""``POST /api/convergence``: eq. 21 for a Jacobian estimate and a learning rate."""

from __future__ import annotations

from fastapi import APIRouter
from starlette.responses import Response

from pidlab.api.deps import CoreDep
from pidlab.api.responses import JSONResponse
from pidlab.api.schemas import Convergence, ConvergenceRequest
from pidlab.core import jobs

router = APIRouter(prefix="/api/convergence", tags=["convergence"])


@router.post("", response_model=Convergence)
async def convergence(body: ConvergenceRequest, core: CoreDep) -> Response:
    """Spectral radius of I − η J Ĵᵀ, the η bound and a verdict in words."""
    return JSONResponse(await core(jobs.convergence, body))
