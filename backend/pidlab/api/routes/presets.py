"""``/api/presets``: the repository's ``examples/``, indexed by ``examples/presets.json``.

Each example file is a pure ``pidlab run`` spec (``{"kind": ..., **body}``); the index adds
the title and description. A preset's ``body`` is the file without ``kind``, ready to be
POSTed to its ``endpoint``.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any, Literal

from fastapi import APIRouter
from starlette.responses import Response

import pidlab
from pidlab.api.problems import NotFound
from pidlab.api.responses import JSONResponse
from pidlab.api.schemas import Problem, ResponseModel
from pidlab.encoding import loads

router = APIRouter(prefix="/api/presets", tags=["presets"])

#: Where a preset's body is POSTed, by its kind.
ENDPOINTS = {"session": "/api/sessions", "simulation": "/api/simulations", "probe": "/api/probes"}
INDEX = "presets.json"


class Preset(ResponseModel):
    id: str
    title: str
    description: str
    kind: Literal["session", "simulation", "probe"]
    file: str
    endpoint: str
    body: dict[str, Any]


def examples_dir() -> Path | None:
    """The examples: inside the installed wheel, else ``<repo>/examples``."""
    packaged = Path(pidlab.__file__).resolve().parent / "examples"
    if (packaged / INDEX).is_file():
        return packaged
    repo = Path(__file__).resolve().parents[4] / "examples"
    return repo if (repo / INDEX).is_file() else None


def load_presets(directory: Path) -> list[dict[str, Any]]:
    """Every preset of ``directory/presets.json`` with its body; a broken index raises."""
    index = loads((directory / INDEX).read_bytes())
    presets = []
    for entry in index["presets"]:
        spec = loads((directory / entry["file"]).read_bytes())
        kind = spec.pop("kind")
        if kind != entry["kind"]:
            raise ValueError(f"{entry['file']} is a {kind!r}, the index says {entry['kind']!r}")
        presets.append({
            "id": entry["id"], "title": entry["title"], "description": entry["description"],
            "kind": kind, "file": entry["file"], "endpoint": ENDPOINTS[kind], "body": spec,
        })
    return presets


@cache
def _presets() -> tuple[dict[str, Any], ...]:
    directory = examples_dir()
    return tuple(load_presets(directory)) if directory is not None else ()


@router.get("", response_model=list[Preset])
async def list_presets() -> Response:
    """The ready-made requests (the repository's examples): title, description, kind, body."""
    return JSONResponse(list(_presets()))


@router.get("/{preset_id}", response_model=Preset, responses={404: {"model": Problem}})
async def get_preset(preset_id: str) -> Response:
    """One preset by id."""
    for preset in _presets():
        if preset["id"] == preset_id:
            return JSONResponse(preset)
    raise NotFound(f"no preset {preset_id!r}; GET /api/presets lists them")
