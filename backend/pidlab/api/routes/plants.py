"""``/api/plants``: the catalog, one plant's document, and any plant spec described."""

from __future__ import annotations

from fastapi import APIRouter, Request
from starlette.responses import Response

from pidlab.api.deps import CoreDep
from pidlab.api.problems import NotFound
from pidlab.api.responses import JSONResponse
from pidlab.api.schemas import DescribeRequest, PlantDocument, PlantSummary, Problem
from pidlab.contract.messages import errors_of
from pidlab.core import catalog
from pidlab.core.errors import PidlabError, UnknownPlantError

router = APIRouter(prefix="/api/plants", tags=["plants"])


@router.get("", response_model=list[PlantSummary])
async def list_plants(core: CoreDep) -> Response:
    """Every catalog plant: signals, sample time, linear or not."""
    return JSONResponse(await core.read(catalog.list_plants))


@router.post("/describe", response_model=PlantDocument)
async def describe(body: DescribeRequest, core: CoreDep) -> Response:
    """The plant document of any plant spec, custom state-space models included."""
    return JSONResponse(await core.read(catalog.describe, body.plant))


@router.get("/{plant_id}", response_model=PlantDocument, responses={404: {"model": Problem}})
async def get_plant(plant_id: str, request: Request, core: CoreDep) -> Response:
    """One plant with its defaults, model and exact Jacobian (query string: its params)."""
    params = dict(request.query_params) or None
    try:
        doc = await core.read(catalog.describe_plant, plant_id, params)
    except UnknownPlantError as err:
        raise NotFound(err.msg) from None
    except PidlabError as err:  # a parameter's error: the query string holds the params
        if err.loc[:1] == ("params",):
            err.loc = err.loc[1:]
        return JSONResponse({"detail": errors_of(err, ("query",))}, status_code=422)
    return JSONResponse(doc)
