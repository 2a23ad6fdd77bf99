"""``POST /api/convergence/boundary``: the measured η boundary of a session, beside eq. 21."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from starlette.responses import Response

from pidlab.api.deps import CoreDep
from pidlab.api.present import to_core
from pidlab.api.responses import JSONResponse
from pidlab.api.schemas import SessionRequest, _Response
from pidlab.core import boundary, jobs

router = APIRouter(prefix="/api/convergence/boundary", tags=["convergence"])

#: The search stops refining after this long (it then says so): an API call stays bounded.
TIME_LIMIT = 30.0


class Boundary(_Response):
    measured: dict[str, Any]
    convergence: dict[str, Any]


def measure_session(body: dict[str, Any]) -> dict[str, Any]:
    """The session body's measured boundary and its eq. 21 numbers (as the session shows them)."""
    run = jobs.prepare_session(body)
    return {"measured": boundary.measure(run, time_limit=TIME_LIMIT),
            "convergence": run.convergence}


@router.post("", response_model=Boundary)
async def measure(body: SessionRequest, core: CoreDep) -> Response:
    """The largest η whose learning does not diverge within the episode budget (a session body)."""
    return JSONResponse(await core(measure_session, to_core(body)))
