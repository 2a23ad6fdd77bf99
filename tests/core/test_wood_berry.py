"""The Wood–Berry column of the catalog against the published model, built independently.

Step responses: python-control's tf → ss → c2d (ZOH) per element with its dead time as
explicit shift states (built in tests/core/test_transfer_function.py, one register per
element), summed per output, against the catalog plant's discrete model and against its
run through the compiled engine. The published coefficients are written here again.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from pidlab.core import catalog, jobs
from pidlab.core.controllers import make_controller
from pidlab.core.errors import PidlabError
from pidlab.core.plants.catalog import get_plant

from .test_transfer_function import (
    WOOD_BERRY,
    element_with_shift_states,
    plant_step,
    reference_step,
)

#: Wood & Berry (1973), minutes: [[12.8e^{-s}/(16.7s+1), -18.9e^{-3s}/(21s+1)],
#: [6.6e^{-7s}/(10.9s+1), -19.4e^{-3s}/(14.4s+1)]].
PUBLISHED = {**WOOD_BERRY, "num": [[[12.8], [-18.9]], [[6.6], [-19.4]]],
             "den": [[[16.7, 1.0], [21.0, 1.0]], [[10.9, 1.0], [14.4, 1.0]]],
             "delay": [[1.0, 3.0], [7.0, 3.0]]}


@pytest.mark.parametrize("j", [0, 1])
def test_step_responses_equal_the_published_model(j):
    plant = get_plant("wood-berry")
    ref = reference_step(PUBLISHED, j, 200)
    np.testing.assert_allclose(plant_step(plant, j, 200), ref, rtol=1e-9, atol=1e-9)
    # the long-run gain is the published steady-state gain num/den(0)
    gains = [PUBLISHED["num"][i][j][0] for i in range(2)]
    np.testing.assert_allclose(ref[-1], gains, rtol=1e-4)


def test_engine_step_response_with_the_feed_path_off():
    res = jobs.run_simulation({
        "plant": "wood-berry", "controller": {"type": "none"},
        "scenario": {"duration": 120.0, "reference": [0.0, 0.0],
                     "output_disturbance": {"signal": {"type": "none"}},
                     "disturbance": {"type": "step", "time": 0.0, "amplitude": [0.0, 1.0]}}})
    np.testing.assert_allclose(np.asarray(res["y"]), reference_step(PUBLISHED, 1, 121),
                               rtol=1e-9, atol=1e-9)


def test_document_names_units_and_minutes():
    doc = catalog.describe_plant("wood-berry")
    assert doc["time_unit"] == "min" and doc["dt"] == 1.0 and doc["linear"] is True
    assert [(s["name"], s["unit"]) for s in doc["inputs"]] == [
        ("reflux", "lb/min"), ("steam", "lb/min")]
    assert [(s["name"], s["unit"]) for s in doc["outputs"]] == [
        ("distillate composition", "mol %"), ("bottoms composition", "mol %")]
    assert doc["delay_samples"] == [[1, 3], [7, 3]]
    assert doc["n_states"] == 4 + 7 + 3
    # every pair has dead time: the paper's one-step Jacobian is zero
    assert not np.any(doc["jacobian"])
    sc = doc["default_scenario"]
    assert sc["reference"] == [1.0, 0.0]
    assert sc["output_disturbance"]["delay"] == [[8.1], [3.4]]
    assert sc["output_disturbance"]["signal"]["type"] == "step"
    with pytest.raises(PidlabError) as info:
        get_plant("wood-berry", {"tray": 3})
    assert info.value.loc == ("params",)


def test_probe_defaults_read_every_pair_past_its_dead_time():
    res = jobs.run_probe({"plant": "wood-berry"})
    assert np.asarray(res["horizon"]).tolist() == [[2, 4], [8, 4]]  # dead time + 1
    plant = get_plant("wood-berry")
    phi, gamma = plant.discrete_model()
    h = plant.kernel_model().H
    # the h-th Markov parameter H Φ^{h−1} Γ of each pair, from the realisation
    for i in range(2):
        for j in range(2):
            k = res["horizon"][i][j]
            m = (h @ np.linalg.matrix_power(phi, k - 1) @ gamma)[i, j]
            assert res["jacobian"][i][j] == pytest.approx(m, rel=1e-9)
            assert m != 0


def test_lqr_baseline_is_dlqr_on_the_delay_augmented_model():
    plant = get_plant("wood-berry")
    base = catalog.describe_plant("wood-berry")["defaults"]["baseline"]
    assert base["type"] == "lqr" and base["design"] == "discrete"
    # The delay-augmented model of the test's own realisation: one register per element.
    parts = [element_with_shift_states(PUBLISHED["num"][i][j], PUBLISHED["den"][i][j],
                                       int(PUBLISHED["delay"][i][j]), 1.0)
             for i in range(2) for j in range(2)]
    sys = control.ss([], [], [], [[1, 1, 0, 0], [0, 0, 1, 1]], 1.0) * control.append(*parts) \
        * control.ss([], [], [], [[1, 0], [0, 1], [1, 0], [0, 1]], 1.0)
    # Regulating y (Q = HᵀH, R = I): the optimal closed-loop poles of the controllable part
    # depend on the transfer function only, so dlqr of the independent realisation (whose
    # extra states are uncontrollable shift copies, poles at 0) gives the same four slowest
    # poles as the plant's baseline, up to its small realisation-dependent 10⁻³ I state weight.
    _, _, e_ref = control.dlqr(sys.A, sys.B, sys.C.T @ sys.C + 1e-9 * np.eye(sys.nstates),
                               np.eye(2))
    phi, gamma = plant.discrete_model()
    k = make_controller(plant, None).K
    e = np.linalg.eigvals(phi - gamma @ k)
    np.testing.assert_allclose(sorted(np.abs(e))[-4:], sorted(np.abs(e_ref))[-4:], rtol=2e-3)
    assert max(np.abs(e)) < 1
    run = jobs.run_simulation({"plant": "wood-berry", "controller": {"type": "lqr"},
                               "scenario": {"output_disturbance": {"signal": {"type": "none"}}}})
    assert run["status"] == "ok" and max(run["metrics"]["iae"]) < 5  # it tracks the setpoint
