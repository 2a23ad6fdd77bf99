"""The plant catalog: ids users can name, and resolution of any plant spec to a Plant."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any

from pydantic import TypeAdapter

from pidlab.contract.messages import validate_as
from pidlab.contract.plants import PlantSpec, StateSpaceSpec, TransferFunctionSpec
from pidlab.core.errors import ParameterError, UnknownPlantError
from pidlab.core.plants.base import Plant
from pidlab.core.plants.catamaran import Catamaran
from pidlab.core.plants.quadruple_tank import QuadrupleTank
from pidlab.core.plants.state_space import StateSpacePlant
from pidlab.core.plants.transfer_function import TransferFunctionPlant
from pidlab.core.plants.wood_berry import WoodBerry

_FACTORIES: dict[str, Callable[[dict[str, Any]], Plant]] = {
    "catamaran": lambda params: Catamaran(),
    "quadruple-tank": lambda params: QuadrupleTank(params),
    "wood-berry": lambda params: WoodBerry(),
}


def plant_ids() -> list[str]:
    return list(_FACTORIES)


@lru_cache(maxsize=16)
def _cached(plant_id: str, params_key: tuple[tuple[str, Any], ...]) -> Plant:
    return _FACTORIES[plant_id](dict(params_key))


def get_plant(plant_id: str, params: dict[str, Any] | None = None) -> Plant:
    """A catalog plant by id (cached: plants are immutable)."""
    if plant_id not in _FACTORIES:
        raise UnknownPlantError(
            f"unknown plant {plant_id!r}; choose one of {', '.join(_FACTORIES)} "
            "or give a custom state-space model",
            (),
        )
    params = params or {}
    if plant_id in ("catamaran", "wood-berry") and params:
        raise ParameterError(f"the {plant_id} plant has no parameters", ("params",))
    return _cached(plant_id, tuple(sorted(params.items())))


_PLANT = TypeAdapter(PlantSpec)


def resolve(spec: PlantSpec | dict[str, Any]) -> Plant:
    """Turn a request's ``plant`` (id, ``{"id", "params"}`` or state-space; a validated
    model, or raw JSON validated here) into a Plant. Errors are located relative to the
    plant field."""
    checked = validate_as(_PLANT, spec) if not isinstance(spec, str) else spec
    if isinstance(checked, str):
        return get_plant(checked)
    if isinstance(checked, StateSpaceSpec):
        return StateSpacePlant(checked)
    if isinstance(checked, TransferFunctionSpec):
        return TransferFunctionPlant(checked)
    try:
        return get_plant(checked.id, checked.params)
    except UnknownPlantError as err:
        raise err.at("id") from None
