"""``POST /api/analysis``: closed-loop eigenvalues, step responses, disk margins, S and T."""

from __future__ import annotations

from fastapi import APIRouter
from starlette.responses import Response

from pidlab.api.analysis_schema import Analysis, AnalysisRequest
from pidlab.api.deps import CoreDep
from pidlab.api.present import to_core
from pidlab.api.responses import JSONResponse
from pidlab.core import analysis as core_analysis

router = APIRouter(prefix="/api/analysis", tags=["analysis"])


@router.post("", response_model=Analysis)
async def analyse(body: AnalysisRequest, core: CoreDep) -> Response:
    """The discrete closed loop of a plant and a controller, analysed."""
    return JSONResponse(await core(core_analysis.analyse_request, to_core(body)))
