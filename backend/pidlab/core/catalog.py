"""Plant descriptions for the API: the list, and one plant's document with its defaults."""

from __future__ import annotations

from typing import Any

from pidlab.core.errors import PidlabError
from pidlab.core.plants import catalog as _plants
from pidlab.core.plants.base import Plant


def list_plants() -> list[dict[str, Any]]:
    """``GET /api/plants``: a summary of every catalog plant."""
    return [_plants.get_plant(pid).summary() for pid in _plants.plant_ids()]


def describe_plant(plant_id: str, params: dict[str, Any] | None = None) -> dict[str, Any]:
    """``GET /api/plants/{id}``; raises :class:`UnknownPlantError` for an unknown id."""
    return _document(_plants.get_plant(plant_id, params))


def describe(spec: Any) -> dict[str, Any]:
    """The plant document for any plant spec (catalog id, with params, or state-space)."""
    try:
        return _document(_plants.resolve(spec))
    except PidlabError as err:
        raise err.at("plant") from None


def _document(plant: Plant) -> dict[str, Any]:
    d = plant.defaults()
    doc = plant.summary()
    doc["params"] = plant.params
    doc["default_scenario"] = {"name": d["scenario_name"], **d["scenario"]}
    doc["defaults"] = {"probe": d["probe"], "session": d["session"], "baseline": d["lqr"]}
    for extra in ("paper", "operating_point"):
        if extra in d:
            doc[extra] = d[extra]
    lin = plant.linearization(plant.defaults()["scenario"]["u0"] if not plant.linear else None)
    doc["model"] = lin.to_dict() if plant.linear else None
    doc["linearization"] = None if plant.linear else lin.to_dict()
    phi, gamma = plant.discrete_model(None if plant.linear else d["scenario"]["u0"])
    doc["discrete_model"] = {"Phi": phi, "Gamma": gamma, "H": plant.kernel_model().H, "dt": plant.dt}
    doc["jacobian"] = plant.exact_jacobian(None if plant.linear else d["scenario"]["u0"])
    doc["divergence_limit"] = plant.divergence_limit
    return doc
