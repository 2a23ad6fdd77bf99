"""The three ways a request names a plant: a catalog id, an id with parameters, a model."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import Field

from pidlab.contract.limits import MAX_ID, MAX_PARAMS, MAX_SIGNALS, MAX_TEXT, MAX_TF_ORDER
from pidlab.contract.types import (
    ContractModel,
    FiniteFloat,
    InputMatrix,
    Name,
    Names,
    NonNegative,
    Numbers,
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


if TYPE_CHECKING:
    Coefficients = list[float]
    TfMatrix = list[list[list[float]]]
    DelayMatrix = list[list[float]]
else:
    #: A polynomial's coefficients, highest power of s first (``[16.7, 1]`` is 16.7 s + 1).
    Coefficients = Annotated[Numbers(MAX_TF_ORDER + 1), Field(min_length=1)]
    TfMatrix = Annotated[list[Annotated[list[Coefficients], Field(max_length=MAX_SIGNALS)]],
                         Field(max_length=MAX_SIGNALS)]
    DelayMatrix = Annotated[list[Annotated[list[NonNegative], Field(max_length=MAX_SIGNALS)]],
                            Field(max_length=MAX_SIGNALS)]


class TransferFunctionSpec(ContractModel):
    """A continuous transfer-function matrix with dead times, as engineers write it:
    element (i, j) is ``num[i][j](s) / den[i][j](s) · exp(−delay[i][j]·s)`` from input j to
    output i (coefficients highest power first, delays and ``dt`` in ``time_unit``)."""

    type: Literal["transfer-function"]
    num: TfMatrix
    den: TfMatrix
    delay: DelayMatrix | None = None
    time_unit: Literal["s", "min"] = "s"
    dt: Positive
    input_names: Names | None = None
    output_names: Names | None = None
    name: Name | None = None


#: The ``type`` of each model plant and its contract model (the union's members).
MODEL_KINDS: dict[str, type[ContractModel]] = {
    "state-space": StateSpaceSpec, "transfer-function": TransferFunctionSpec}


def _plant_kind(value: Any) -> str | None:
    if isinstance(value, str):
        return "plant-id"
    if isinstance(value, dict):
        kind = value.get("type")
        return f"{kind}-model" if isinstance(kind, str) and kind in MODEL_KINDS else (
            "plant-with-params")
    if isinstance(value, PlantRef):
        return "plant-with-params"
    for kind, model in MODEL_KINDS.items():
        if isinstance(value, model):
            return f"{kind}-model"
    return None


if TYPE_CHECKING:
    PlantSpec = str | PlantRef | StateSpaceSpec | TransferFunctionSpec
else:
    PlantSpec = tagged_union(
        {"plant-id": PlantId, "plant-with-params": PlantRef,
         **{f"{kind}-model": model for kind, model in MODEL_KINDS.items()}},
        _plant_kind, error_type="plant",
        message="must be a catalog id such as 'catamaran', {\"id\": ..., \"params\": {...}}, "
                "{\"type\": \"state-space\", \"A\", \"B\", \"C\", \"dt\", ...} or "
                "{\"type\": \"transfer-function\", \"num\", \"den\", \"delay\", \"dt\", ...}")


def plant_label(spec: str | PlantRef | StateSpaceSpec | TransferFunctionSpec) -> str:
    """The plant's id for listings: a catalog id, or the model's type for a custom model."""
    if isinstance(spec, str):
        return spec
    return spec.id if isinstance(spec, PlantRef) else spec.type
