"""The facade: request bodies in, API documents out; every bad field is a located PidlabError."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.errors import DimensionError, ParameterError, PidlabError, UnknownPlantError
from pidlab.core.plants import catalog

from .reference import CAT_A, CAT_B, CAT_C, CAT_DT, J_EQ33, paper_session_body, zoh_expm

CAT_J = CAT_C @ zoh_expm(CAT_A, CAT_B, CAT_DT)[1]


def test_simulation_document():
    result = jobs.run_simulation({"plant": "catamaran"})
    assert set(result) >= {"t", "y", "u", "metrics", "controller", "status", "reason"}
    assert np.asarray(result["y"]).shape == (1501, 2)
    assert np.asarray(result["u"]).shape == (1501, 2)
    assert set(result["metrics"]) == {"iae", "ise", "itae", "settling_time", "max_abs_u",
                                      "control_energy"}
    assert result["controller"]["type"] == "lqr"  # the reference LQR by default


def test_session_with_probed_jacobian_uses_the_paper_probe():
    run = jobs.prepare_session({"plant": "catamaran", "max_episodes": 2})
    assert_allclose(run.jacobian, J_EQ33, atol=4e-6, rtol=0)
    assert run.request["jacobian"] == "probe"
    assert run.probe is not None and run.probe["relative_error"] < 0.01
    assert len(list(run)) == 2


def test_session_request_echoes_the_defaults():
    run = jobs.prepare_session({"plant": "catamaran", "jacobian": J_EQ33.tolist()})
    req = run.request
    assert req["weights"] == {"W_P": [100.0, 5000.0], "W_I": [0.0, 0.0], "W_D": [100.0, 1.0]}
    assert req["eta"] == 1.0 and req["max_episodes"] == 52
    assert req["initial_gains"] == {"Kp": [[0.0, 0.0]] * 2, "Ki": [[0.0, 0.0]] * 2,
                                    "Kd": [[0.0, 0.0]] * 2}
    assert req["baseline"]["type"] == "lqr"


def test_weight_matrix_is_its_diagonal():
    a = jobs.prepare_session(paper_session_body(weights={"W_P": [[100.0, 0.0], [0.0, 5000.0]],
                                                         "W_D": [100.0, 1.0]}))
    assert_allclose(a.law.W_P, [100.0, 5000.0], rtol=0, atol=0)


def test_convergence_endpoint():
    result = jobs.convergence({"plant": "catamaran", "jacobian": J_EQ33.tolist(), "eta": 2.0})
    mu = np.linalg.eigvals(CAT_J @ J_EQ33.T)
    assert_allclose(result["spectral_radius"], np.max(np.abs(1 - 2.0 * mu)), rtol=1e-10)
    assert result["eta"] == 2.0


def test_quadruple_tank_session_runs():
    run = jobs.prepare_session({"plant": {"id": "quadruple-tank", "params": {"operating_point": "P+"}},
                                "max_episodes": 3})
    records = list(run)
    assert run.status in ("max_episodes", "converged")
    assert all(np.isfinite(r.cost) for r in records)
    outcome = run.outcome()
    assert outcome["comparison"]["baseline"]["stable"]


SS = {"type": "state-space", "A": [[0.0, 1.0], [-2.0, -0.5]], "B": [[0.0], [1.0]],
      "C": [[1.0, 0.0]], "dt": 0.1}

SESSION_ERRORS = [
    ({"plant": None}, ("plant",)),
    ({"plant": "submarine"}, ("plant",)),
    ({"plant": {"id": "submarine"}}, ("plant", "id")),
    ({"plant": {"id": "catamaran", "params": {"mass": 3}}}, ("plant", "params")),
    ({"plant": 42}, ("plant",)),
    ({"scenario": {"x0": [1.0]}}, ("scenario", "x0")),
    ({"scenario": {"noise_std": [0.1, -0.1]}}, ("scenario", "noise_std", 1)),
    ({"scenario": {"control_start": 15.0}}, ("scenario", "control_start")),
    ({"scenario": {"speed": 3}}, ("scenario", "speed")),
    ({"eta": 0.0}, ("eta",)),
    ({"eta": -1.0}, ("eta",)),
    ({"eta": float("nan")}, ("eta",)),
    ({"eta": "fast"}, ("eta",)),
    ({"max_episodes": 0}, ("max_episodes",)),
    ({"max_episodes": 1001}, ("max_episodes",)),
    ({"max_episodes": 2.5}, ("max_episodes",)),
    # 300 episodes of 90 001 samples is more than the 2e7 samples a session may run
    ({"max_episodes": 300, "scenario": {"duration": 900.0}}, ("max_episodes",)),
    ({"weights": {"W_P": [-1.0, 1.0]}}, ("weights", "W_P", 0)),
    ({"weights": {"W_D": [[1.0, 0.5], [0.0, 1.0]]}}, ("weights", "W_D", 0, 1)),
    ({"weights": {"W_I": [1.0, 2.0, 3.0]}}, ("weights", "W_I")),
    ({"weights": {"W_P": [float("inf"), 1.0]}}, ("weights", "W_P", 0)),
    ({"weights": {"W_X": [1.0, 1.0]}}, ("weights", "W_X")),
    ({"weights": {"W_P": [0, 0], "W_I": [0, 0], "W_D": [0, 0]}}, ("weights",)),
    ({"weights": [1, 2]}, ("weights",)),
    ({"jacobian": [[0.0, 0.0], [0.0, 0.0]]}, ("jacobian",)),
    ({"jacobian": [[1.0, 2.0]]}, ("jacobian",)),
    ({"jacobian": [[1.0, float("nan")], [0.0, 1.0]]}, ("jacobian", 0, 1)),
    ({"jacobian": "estimate"}, ("jacobian",)),
    ({"jacobian": "probe", "probe": {"delta_u": [20.0, 0.0]}}, ("probe", "delta_u", 1)),
    ({"jacobian": "probe", "probe": [1, 2]}, ("probe",)),
    ({"initial_gains": {"Kp": [[float("nan"), 0.0], [0.0, 0.0]]}}, ("initial_gains", "Kp", 0, 0)),
    ({"initial_gains": {"Kd": [[1.0, 2.0]]}}, ("initial_gains", "Kd")),
    ({"initial_gains": [1]}, ("initial_gains",)),
    ({"baseline": {"type": "lqr", "R": [[1.0, 0.0], [0.0, -1.0]]}}, ("baseline", "R")),
    ({"baseline": {"type": "magic"}}, ("baseline",)),
    ({"tolerance": 0.0}, ("tolerance",)),
    ({"patience": 0}, ("patience",)),
    ({"plant": {**SS, "dt": 0.0}}, ("plant", "dt")),
    ({"plant": {**SS, "A": [[0.0, 1.0]]}}, ("plant", "A")),
    ({"plant": {**SS, "D": [[1.0]]}}, ("plant", "D", 0, 0)),
    ({"plant": {**SS, "C": [[0.0, 0.0]]}}, ("plant", "C")),
    ({"plant": {"id": "quadruple-tank", "params": {"operating_point": "P*"}}},
     ("plant", "params", "operating_point")),
]


@pytest.mark.parametrize(("fields", "loc"), SESSION_ERRORS,
                         ids=[".".join(map(str, loc)) + f"-{i}" for i, (_, loc) in enumerate(SESSION_ERRORS)])
def test_bad_session_is_a_located_error(fields, loc):
    body = {"plant": "catamaran", "jacobian": J_EQ33.tolist(), **fields}
    with pytest.raises(PidlabError) as info:
        jobs.prepare_session(body)
    err = info.value
    assert err.loc == loc
    assert isinstance(err, ValueError)
    assert isinstance(err, (DimensionError, ParameterError, UnknownPlantError))
    assert err.msg and err.msg == str(err)


def test_unknown_plant_lists_the_catalog():
    with pytest.raises(UnknownPlantError) as info:
        jobs.run_probe({"plant": "submarine"})
    assert "catamaran" in info.value.msg and "quadruple-tank" in info.value.msg


def test_error_prefixing():
    err = ParameterError("bad", ("x0",))
    assert err.at("scenario").loc == ("scenario", "x0")
    assert err.at("a", 1).loc == ("a", 1, "scenario", "x0")


@pytest.mark.parametrize(
    ("call", "body", "loc"),
    [
        (jobs.run_probe, {"plant": "catamaran", "settle_time": "soon"}, ("settle_time",)),
        (jobs.run_probe, {"plant": "catamaran", "spacing": [3.0]}, ("spacing",)),
        (jobs.run_simulation, {"plant": {**SS, "dt": "fast"}}, ("plant", "dt")),
        (jobs.run_simulation, {"plant": "catamaran", "controller": "lqr"}, ("controller",)),
        (jobs.run_simulation, {"plant": "catamaran", "controller": 5}, ("controller",)),
        (jobs.run_probe, ["catamaran"], ()),
        (jobs.run_simulation, "catamaran", ()),
    ],
)
def test_wrongly_typed_fields_are_located_errors_too(call, body, loc):
    # The REST schemas reject these before the core sees them, but `pidlab run` passes the
    # spec's fields straight to the core: a TypeError/AttributeError there is a traceback
    # and exit 1 instead of exit 2 with the field named.
    with pytest.raises(PidlabError) as info:
        call(body)
    assert info.value.loc == loc


def test_plants_are_cached_and_immutable_per_params():
    assert catalog.get_plant("catamaran") is catalog.get_plant("catamaran")
    a = catalog.get_plant("quadruple-tank", {"operating_point": "P+"})
    assert a is catalog.get_plant("quadruple-tank", {"operating_point": "P+"})
    assert a is not catalog.get_plant("quadruple-tank", {"operating_point": "P-"})


def test_warmup_runs_one_short_session_per_catalog_plant():
    # It iterates the catalog (no plant id written in it): every plant must be warmable.
    for plant_id in catalog.plant_ids():
        dt = catalog.get_plant(plant_id).dt
        run = jobs.prepare_session({"plant": plant_id, "max_episodes": 1,
                                    "scenario": {"duration": 30 * dt, "control_start": 0.0}})
        assert len(list(run)) == 1
    jobs.warmup()


def _finished(body: dict) -> dict:
    run = jobs.prepare_session(body)
    for _ in run:
        pass
    return run.outcome()["comparison"]


def test_the_baseline_half_of_a_comparison_is_the_baselines_own_run_and_loop():
    """The baseline's side (kept for sessions of the same plant, scenario, baseline and
    weights) is what a simulation and an analysis of that baseline give, and each session
    gets its own copy of it."""
    from pidlab.core import analysis

    scenario = {"duration": 4.0, "control_start": 1.0}
    body = {"plant": "catamaran", "jacobian": J_EQ33.tolist(), "max_episodes": 2,
            "scenario": scenario}
    first = _finished(body)
    alone = jobs.run_simulation({"plant": "catamaran", "scenario": scenario})
    for key, value in alone["metrics"].items():
        assert first["baseline"][key] == value
    loop = analysis.analyse_request({"plant": "catamaran", "scenario": scenario})
    assert first["baseline"]["spectral_radius"] == loop["spectral_radius"]
    assert first["analysis"]["baseline"]["eigenvalues"] == [
        {k: row[k] for k in ("z", "abs", "s")} for row in loop["eigenvalues"]]
    first["baseline"]["iae"][0] = -1.0
    first["analysis"]["baseline"]["eigenvalues"].clear()
    again = _finished(body)
    assert again["baseline"]["iae"] == alone["metrics"]["iae"]
    assert again["analysis"]["baseline"]["eigenvalues"]
    wave = {"type": "wave", "amplitude": [2.0, 2.0], "frequency": 0.8, "phase": [0.0, 1.0]}
    quieter = _finished({**body, "scenario": {**scenario, "disturbance": wave}})
    assert_allclose(quieter["baseline"]["iae"], 0.4 * np.asarray(alone["metrics"]["iae"]),
                    rtol=1e-9)  # the linear loop: 2 instead of the default 5
    none = _finished({**body, "baseline": {"type": "none"}})
    assert none["baseline_controller"]["type"] == "none"
    assert none["baseline"]["iae"] != alone["metrics"]["iae"]
