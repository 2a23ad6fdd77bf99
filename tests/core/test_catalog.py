"""Plant documents for the API (GET /api/plants and /api/plants/{id})."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core.catalog import describe, describe_plant, list_plants
from pidlab.core.errors import PidlabError, UnknownPlantError

from .reference import CAT_A, CAT_B, CAT_C, CAT_DT, TANK_POINTS, tank_steady_state, zoh_expm


def test_list_plants():
    plants = {p["id"]: p for p in list_plants()}
    assert set(plants) == {"catamaran", "quadruple-tank", "wood-berry"}
    cat = plants["catamaran"]
    assert [s["name"] for s in cat["inputs"]] == ["bow foil", "stern foil"]
    assert [(s["name"], s["unit"]) for s in cat["outputs"]] == [("heave", "m"), ("pitch", "deg")]
    assert (cat["n_states"], cat["dt"], cat["linear"]) == (4, 0.01, True)
    tank = plants["quadruple-tank"]
    assert (tank["n_states"], tank["dt"], tank["linear"]) == (4, 1.0, False)
    column = plants["wood-berry"]
    assert (column["dt"], column["time_unit"], column["linear"]) == (1.0, "min", True)


def test_catamaran_document():
    doc = describe_plant("catamaran")
    assert_allclose(doc["model"]["A"], CAT_A, rtol=0, atol=0)
    assert_allclose(doc["model"]["B"], CAT_B, rtol=0, atol=0)
    phi, gamma = zoh_expm(CAT_A, CAT_B, CAT_DT)
    assert_allclose(doc["jacobian"], CAT_C @ gamma, rtol=1e-10)
    assert_allclose(doc["discrete_model"]["Phi"], phi, rtol=1e-12, atol=1e-14)
    assert doc["default_scenario"]["name"] == "paper-wave"
    assert doc["default_scenario"]["control_start"] == 5.0
    assert doc["defaults"]["probe"]["delta_u"] == [20.0, 30.0]


@pytest.mark.parametrize("op", ["P-", "P+"])
def test_quadruple_tank_document(op):
    doc = describe({"id": "quadruple-tank", "params": {"operating_point": op}})
    v, k, gamma, published = TANK_POINTS[op]
    assert doc["model"] is None and doc["linearization"] is not None
    assert_allclose(doc["operating_point"]["levels"], tank_steady_state(v, k, gamma), rtol=1e-12)
    assert doc["operating_point"]["published_levels"] == list(published)
    lin = doc["linearization"]
    _, gamma_d = zoh_expm(np.asarray(lin["A"]), np.asarray(lin["B"]), 1.0)
    assert_allclose(doc["jacobian"], np.asarray(lin["C"]) @ gamma_d, rtol=1e-9)


def test_unknown_plant_id():
    with pytest.raises(UnknownPlantError):
        describe_plant("submarine")
    with pytest.raises(PidlabError) as info:
        describe({"id": "submarine"})
    assert info.value.loc == ("plant", "id")


def test_describe_state_space():
    doc = describe({"type": "state-space", "A": [[0.5]], "B": [[1.0]], "C": [[2.0]], "dt": 0.1,
                    "domain": "discrete"})
    assert_allclose(doc["jacobian"], [[2.0]], rtol=0, atol=0)
    assert doc["linear"] is True


def test_resolve():
    from pidlab.core.errors import PidlabError, UnknownPlantError
    from pidlab.core.plants.catalog import plant_ids, resolve

    assert plant_ids() == ["catamaran", "quadruple-tank", "wood-berry"]
    assert resolve("catamaran").id == "catamaran"
    assert resolve({"id": "quadruple-tank"}).params == {"operating_point": "P-"}
    assert resolve({"id": "quadruple-tank", "params": {"operating_point": "P+"}}).params == \
        {"operating_point": "P+"}
    with pytest.raises(UnknownPlantError):
        resolve("submarine")
    with pytest.raises(PidlabError):
        resolve({"name": "catamaran"})
    with pytest.raises(PidlabError) as info:
        resolve({"id": 3})
    assert info.value.loc == ("id",)
