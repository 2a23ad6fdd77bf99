"""Scenarios: defaults, sample grid, disturbances by hand, and bad fields with their location."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.errors import PidlabError
from pidlab.core.plants import catalog
from pidlab.core.scenario import make_scenario


@pytest.fixture(scope="module")
def plant():
    return catalog.get_plant("catamaran")


def test_paper_wave_by_hand(plant):
    scen = make_scenario(plant, None)
    assert scen.n_samples == 1501 and scen.k_on == 500
    ref, dist, noise = scen.signals()
    assert ref.shape == (1501, 2) and not ref.any()
    assert not noise.any()
    # w(t) = 5·sin(2π·0.8·t + φ), φ = (0, 1 rad). At k = 125, t = 1.25 s: 2π·0.8·1.25 = 2π,
    # so w = (0, 5·sin 1).
    assert_allclose(dist[125], [0.0, 5 * np.sin(1.0)], atol=1e-12)
    # k = 31 → t = 0.31 s
    assert_allclose(dist[31], 5 * np.sin(2 * np.pi * 0.8 * 0.31 + np.array([0.0, 1.0])), rtol=1e-12)


def test_step_disturbance_starts_at_its_sample(plant):
    scen = make_scenario(plant, {"disturbance": {"type": "step", "time": 1.0, "amplitude": [2.0, -1.0]}})
    _, dist, _ = scen.signals()
    assert not dist[:100].any()
    assert_allclose(dist[100:], np.tile([2.0, -1.0], (1401, 1)), rtol=0, atol=0)


def test_partial_disturbance_falls_back_to_the_default(plant):
    scen = make_scenario(plant, {"disturbance": {"type": "wave", "amplitude": [10.0, 10.0]}})
    assert scen.disturbance.frequency == 0.8
    assert_allclose(scen.disturbance.phase, [0.0, 1.0], rtol=0, atol=0)
    assert scen.to_dict()["disturbance"] == {"type": "wave", "amplitude": [10.0, 10.0],
                                             "frequency": 0.8, "phase": [0.0, 1.0]}


@pytest.mark.parametrize(("control_start", "k_on"), [(0.0, 0), (5.0, 500), (0.015, 2), (0.02, 2)])
def test_control_starts_at_the_first_sample_at_or_after_control_start(plant, control_start, k_on):
    assert make_scenario(plant, {"control_start": control_start}).k_on == k_on


def test_scalars_broadcast(plant):
    scen = make_scenario(plant, {"x0": 0.5, "noise_std": 0.1})
    assert_allclose(scen.x0, [0.5] * 4, rtol=0, atol=0)
    assert_allclose(scen.noise_std, [0.1, 0.1], rtol=0, atol=0)


def test_to_dict_round_trips(plant):
    spec = {"duration": 3.0, "control_start": 1.0, "x0": [0.1, 0, 0, 0], "u0": [1, 2],
            "reference": [0.0, 0.2], "disturbance": {"type": "step", "time": 0.5, "amplitude": [1, 1]},
            "noise_std": [0.0, 0.01], "seed": 4}
    first = make_scenario(plant, spec).to_dict()
    assert make_scenario(plant, first).to_dict() == first
    assert first["seed"] == 4 and first["reference"] == [0.0, 0.2]


@pytest.mark.parametrize(
    ("scenario", "loc"),
    [
        ({"x0": [0.0, 0.0]}, ("scenario", "x0")),
        ({"x0": [0.0, 0.0, float("nan"), 0.0]}, ("scenario", "x0", 2)),
        ({"u0": [1.0, 2.0, 3.0]}, ("scenario", "u0")),
        ({"reference": [[1.0], [2.0]]}, ("scenario", "reference", 0)),
        ({"noise_std": [-0.1, 0.0]}, ("scenario", "noise_std", 0)),
        ({"wind": 3}, ("scenario", "wind")),
        ({"duration": 0.0}, ("scenario", "duration")),
        ({"duration": -1.0}, ("scenario", "duration")),
        ({"duration": "long"}, ("scenario", "duration")),
        ({"duration": float("inf")}, ("scenario", "duration")),
        ({"duration": 1001.0}, ("scenario", "duration")),  # > 100 000 samples at 0.01 s
        ({"control_start": 15.0}, ("scenario", "control_start")),
        ({"control_start": 20.0}, ("scenario", "control_start")),
        ({"control_start": -1.0}, ("scenario", "control_start")),
        ({"seed": -1}, ("scenario", "seed")),
        ({"seed": 1.5}, ("scenario", "seed")),
        ({"seed": True}, ("scenario", "seed")),
        ({"disturbance": "wave"}, ("scenario", "disturbance")),
        ({"disturbance": {"type": "gust"}}, ("scenario", "disturbance")),
        ({"disturbance": {"type": "wave", "amplitude": [1.0]}}, ("scenario", "disturbance", "amplitude")),
        ({"disturbance": {"type": "wave", "frequency": -1.0}}, ("scenario", "disturbance", "frequency")),
        ({"disturbance": {"type": "wave", "phase": [0.0]}}, ("scenario", "disturbance", "phase")),
        ({"disturbance": {"type": "step", "time": "soon"}}, ("scenario", "disturbance", "time")),
    ],
)
def test_bad_scenario_is_a_located_error(scenario, loc):
    with pytest.raises(PidlabError) as info:
        jobs.run_simulation({"plant": "catamaran", "scenario": scenario})
    assert info.value.loc == loc
    assert info.value.msg


def test_scenario_must_be_an_object():
    with pytest.raises(PidlabError) as info:
        jobs.run_simulation({"plant": "catamaran", "scenario": [1, 2]})
    assert info.value.loc == ("scenario",)


def test_quadruple_tank_default_scenario_starts_settled():
    plant = catalog.get_plant("quadruple-tank")
    scen = make_scenario(plant, None)
    assert_allclose(scen.x0, plant.steady_state(scen.u0), rtol=0, atol=0)
    assert_allclose(scen.reference, scen.x0[:2] + [1.0, 0.0], rtol=0, atol=0)
