"""The session's conventions as documented options, and the comparison's honest labels."""

from __future__ import annotations

import numpy as np
import pytest

from pidlab.core import jobs
from pidlab.core.controllers import make_controller
from pidlab.core.learning import Learner, StopRule
from pidlab.core.plants.catalog import get_plant
from pidlab.core.scenario import make_scenario
from pidlab.core.simulate import LearningLaw, simulate

from .reference import J_EQ33

#: W_I ≠ 0, so where the integral starts changes the cost and the learning
BODY = {"plant": "catamaran", "max_episodes": 3, "jacobian": J_EQ33.tolist(),
        "weights": {"W_P": [100.0, 5000.0], "W_I": [50.0, 50.0], "W_D": [100.0, 1.0]}}


def _run(body):
    run = jobs.prepare_session(body)
    episodes = [r.to_dict() for r in run]
    return run, episodes, run.outcome()


def _core(integral_start="control_start", derivative="error"):
    """The same session through the core's Learner with the keyword options."""
    plant = get_plant("catamaran")
    scenario = make_scenario(plant, None)
    w = BODY["weights"]
    law = LearningLaw(J_EQ33, np.array(w["W_P"]), np.array(w["W_I"]), np.array(w["W_D"]), 1.0)
    pid = make_controller(plant, {"type": "pid"})
    learner = Learner(plant, scenario, pid, law, StopRule(max_episodes=3),
                      integral_start=integral_start, derivative=derivative)
    return [r.to_dict() for r in learner]


def test_integral_from_t0_differs_from_the_default_and_equals_the_core_run_with_the_kwarg():
    _, default, doc = _run(BODY)
    _, explicit, _ = _run({**BODY, "integral_start": "control_start", "derivative": "error"})
    _, t0, doc_t0 = _run({**BODY, "integral_start": "t0"})
    assert explicit == default == _core()  # the default is unchanged, bit for bit
    assert t0 == _core(integral_start="t0")
    assert t0[-1]["cost"] != default[-1]["cost"]
    assert doc["conventions"]["integral_start"] == "control_start"
    assert doc_t0["conventions"]["integral_start"] == "t0"
    assert "t₀" in doc_t0["conventions"]["integral_meaning"]
    assert doc_t0["request"]["integral_start"] == "t0"
    assert "e_I summed from t₀" in doc_t0["comparison"]["cost_definition"]


def test_derivative_on_the_measurement_is_passed_through_and_echoed():
    _, meas, doc = _run({**BODY, "derivative": "measurement"})
    assert meas == _core(derivative="measurement")
    assert doc["conventions"]["derivative"] == "measurement"
    assert "difference of the measurement" in doc["comparison"]["cost_definition"]


def test_a_pid_spec_names_its_conventions_and_simulate_uses_them():
    plant = get_plant("catamaran")
    scenario = make_scenario(plant, {"reference": [0.02, 0.0]})
    gains = {"Kp": [[94.47, -128.88], [73.48, 164.43]], "Ki": [[10.0, 0.0], [0.0, 10.0]],
             "Kd": [[9.01, -11.94], [7.01, 15.23]]}
    own = make_controller(plant, {"type": "pid", **gains, "derivative": "measurement",
                                  "integral_start": "t0"})
    plain = make_controller(plant, {"type": "pid", **gains})
    a = simulate(plant, scenario, own)
    b = simulate(plant, scenario, plain, integral_start="t0", derivative="measurement")
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)
    assert not np.array_equal(a.u, simulate(plant, scenario, plain).u)
    assert own.to_dict()["derivative"] == "measurement"
    assert "derivative" not in plain.to_dict()  # defaults stay implicit


def test_a_converged_session_names_the_gains_and_the_cost():
    _, _, doc = _run(BODY)
    comp = doc["comparison"]
    best = doc["best_episode"]
    assert best >= 2
    assert comp["labels"]["pid"] == "Learned PID (best gains, frozen)"
    assert f"entered episode {best}" in comp["evaluated"]["pid"]
    assert comp["evaluated"]["pid"].startswith("best gains, frozen")
    assert "W_P" in comp["cost_definition"] and "gains frozen" in comp["cost_definition"]
    learning = comp["learning"]
    assert learning["diverged"] is False and learning["learned"] is True
    assert learning["marks"] is True and learning["best_episode"] == best


def test_a_diverged_session_is_not_labelled_learned_and_gets_no_marks():
    run, episodes, doc = _run({**BODY, "eta": 1e7})
    comp = doc["comparison"]
    assert run.status == "diverged"
    assert "Learned" not in comp["labels"]["pid"]
    assert comp["learning"]["diverged"] is True and comp["learning"]["marks"] is False
    assert comp["learning"]["learned"] is False
    assert comp["evaluated"]["pid"].startswith("learning diverged")
    assert "kept" in comp["evaluated"]["pid"]
    if not episodes:
        assert comp["labels"]["pid"] == "Initial gains (learning diverged)"


@pytest.mark.parametrize("body", [{"duration": 1e9}, {"control_start": 1e9}])
def test_scenario_messages_use_the_plants_time_unit(body):
    plant = get_plant("catamaran")
    with pytest.raises(ValueError) as err:
        make_scenario(plant, body)
    assert f" {plant.time_unit})" in str(err.value.msg)


WOOD_BERRY = {"type": "transfer-function", "num": [[[12.8], [-18.9]], [[6.6], [-19.4]]],
              "den": [[[16.7, 1], [21.0, 1]], [[10.9, 1], [14.4, 1]]],
              "delay": [[1.0, 3.0], [7.0, 3.0]], "time_unit": "min", "dt": 1.0}


def test_messages_of_a_plant_in_minutes_say_min():
    out = jobs.run_simulation({"plant": WOOD_BERRY, "scenario": {"duration": 2000},
                               "controller": {"type": "pid", "Kp": [[5.0, 0.0], [0.0, -5.0]]}})
    assert out["status"] == "diverged" and out["reason"].endswith(" min")
    with pytest.raises(ValueError) as err:
        jobs.run_simulation({"plant": WOOD_BERRY, "scenario": {"duration": 10, "control_start": 20}})
    assert "(10 min)" in err.value.msg


def test_warmup_loads_the_loop_of_every_convention_set():
    from pidlab.core.engine import Conventions
    from pidlab.core.engine import loop as engine_loop
    from pidlab.core.plants import catalog

    jobs.warmup()
    for plant_id in catalog.plant_ids():
        kind = type(catalog.get_plant(plant_id).kernel_model().dynamics)
        for integral_from_t0 in (False, True):
            for on_measurement in (False, True):
                for delayed in (False, True):  # the paper's loop and the delayed-regressor one
                    key = (kind, Conventions(integral_from_t0, on_measurement), delayed)
                    assert key in engine_loop._LOOPS
