"""The three ways a request names a plant: a catalog id, an id with parameters, a model."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import Field

from pidlab.contract.limits import MAX_ID, MAX_PARAMS, MAX_TEXT
from pidlab.contract.types import (
    ContractModel,
    FiniteFloat,
    InputMatrix,
    Name,
    Names,
    OutputMatrix,
    Positive,
    StateMatrix,
    is_number,
    tagged_union,
)

PlantId = Annotated[str, Field(min_length=1, max_length=MAX_ID)]


def _param_kind(value: Any) -> str | None:
    if value is None or isinstance(value, bool):
        return "flag-value"
    if isinstance(value, str):
        return "text-value"
    return "number-value" if is_number(value) else None


if TYPE_CHECKING:
    ParamValue = str | float | bool | None
else:
    ParamValue = tagged_union(
        {"text-value": Annotated[str, Field(max_length=MAX_TEXT)], "number-value": FiniteFloat,
         "flag-value": bool | None}, _param_kind,
        error_type="parameter", message="must be a text, a finite number, true or false")


class PlantRef(ContractModel):
    """A catalog plant with parameters, e.g. ``{"id": "quadruple-tank", "params": {...}}``.

    Which parameters a plant takes is in its ``parameters`` schema (``GET /api/plants``).
    """

    id: PlantId
    params: Annotated[dict[Annotated[str, Field(max_length=MAX_ID)], ParamValue],
                      Field(max_length=MAX_PARAMS)] | None = None


class StateSpaceSpec(ContractModel):
    """A custom linear model x' = Ax + Bu, y = Cx (+ Du, which must be zero)."""

    type: Literal["state-space"]
    A: StateMatrix
    B: InputMatrix
    C: OutputMatrix
    D: OutputMatrix | None = None
    dt: Positive
    domain: Literal["continuous", "discrete"] | None = None
    input_names: Names | None = None
    output_names: Names | None = None
    name: Name | None = None


def _plant_kind(value: Any) -> str | None:
    if isinstance(value, str):
        return "plant-id"
    if isinstance(value, dict):
        return "state-space-model" if value.get("type") == "state-space" else "plant-with-params"
    if isinstance(value, (PlantRef, StateSpaceSpec)):
        return "state-space-model" if isinstance(value, StateSpaceSpec) else "plant-with-params"
    return None


if TYPE_CHECKING:
    PlantSpec = str | PlantRef | StateSpaceSpec
else:
    PlantSpec = tagged_union(
        {"plant-id": PlantId, "plant-with-params": PlantRef, "state-space-model": StateSpaceSpec},
        _plant_kind, error_type="plant",
        message="must be a catalog id such as 'catamaran', {\"id\": ..., \"params\": {...}}, or "
                "{\"type\": \"state-space\", \"A\", \"B\", \"C\", \"dt\", ...}")


def plant_label(spec: str | PlantRef | StateSpaceSpec) -> str:
    """The plant's id for listings: a catalog id, or ``state-space`` for a custom model."""
    if isinstance(spec, str):
        return spec
    return "state-space" if isinstance(spec, StateSpaceSpec) else spec.id
