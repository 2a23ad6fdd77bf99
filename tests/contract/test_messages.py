"""The one wording mapper: located errors, friendly words, no union tags, no echoed values."""

from __future__ import annotations

import pytest

from pidlab.contract import limits
from pidlab.contract.messages import (
    InvalidRequest,
    errors_of,
    located,
    path,
    render,
    validate,
)
from pidlab.contract.requests import SessionRequest, SimulationRequest
from pidlab.contract.types import UNION_TAGS
from pidlab.core.errors import ParameterError


def refusal(model, body) -> list[dict]:
    with pytest.raises(InvalidRequest) as info:
        validate(model, body)
    return [render(e) for e in info.value.errors]


@pytest.mark.parametrize(("body", "loc", "msg"), [
    ({"plant": "catamaran", "jacobian": [[1, 2], [float("nan"), 4]]}, ["jacobian", 1, 0],
     "jacobian[1][0]: must be a finite number"),
    ({"plant": "catamaran", "scenario": {"x0": [0, 0, "x", 0]}}, ["scenario", "x0", 2],
     "scenario.x0[2]: must be a finite number"),
    ({"plant": "catamaran", "eta": 0}, ["eta"], "eta: must be positive"),
    ({"plant": "catamaran", "max_episodes": limits.MAX_EPISODES + 1}, ["max_episodes"],
     f"max_episodes: must be at most {limits.MAX_EPISODES}"),
    ({"plant": "catamaran", "max_episodes": 2.5}, ["max_episodes"],
     "max_episodes: must be an integer"),
    ({"plant": "catamaran", "patience": limits.MAX_PATIENCE + 1}, ["patience"],
     f"patience: must be at most {limits.MAX_PATIENCE}"),
    ({"plant": "catamaran", "scenario": {"u0": [1] * (limits.MAX_SIGNALS + 1)}},
     ["scenario", "u0"], f"scenario.u0: may have at most {limits.MAX_SIGNALS} entries, got 11"),
    ({"plant": "catamaran", "scenario": {"seed": True}}, ["scenario", "seed"],
     "scenario.seed: must be an integer"),
    ({"plant": "catamaran", "weights": {"W_P": [1, -1]}}, ["weights", "W_P", 1],
     "weights.W_P[1]: must not be negative"),
    ({"plant": "catamaran", "speed": 3}, ["speed"],
     "speed: is not a field of this object; check its spelling"),
    ({}, ["plant"], "plant: is required"),
    ({"plant": "catamaran", "jacobian": "exact"}, ["jacobian"],
     "jacobian: must be a q×p matrix (outputs × inputs, a list of rows) or the string 'probe'"),
    ({"plant": "catamaran", "baseline": {"type": "bang-bang"}}, ["baseline"],
     "baseline: type must be one of 'none', 'pid', 'lqr', 'lqi', 'lqg'"),
])
def test_errors_are_located_at_the_cell_and_worded(body, loc, msg):
    errors = refusal(SessionRequest, body)
    assert errors[0]["loc"] == loc
    assert errors[0]["msg"] == msg


@pytest.mark.parametrize("body", [
    {"plant": {"type": "state-space", "A": [[0, "x"]], "B": [[1]], "C": [[1]], "dt": 1}},
    {"plant": {"id": "quadruple-tank", "params": {"operating_point": [1]}}},
    {"plant": "catamaran", "controller": {"type": "pid", "Kp": [[1, None]]}},
    {"plant": "catamaran", "scenario": {"disturbance": {"type": "wave", "amplitude": {}}}},
    {"plant": "catamaran", "scenario": {"disturbance": {"type": "irregular-sea",
                                                        "components": "many"}}},
    {"plant": 42},
])
def test_union_tags_never_show(body):
    for error in refusal(SimulationRequest, body):
        assert not set(error["loc"]) & UNION_TAGS
        assert not any(tag in error["msg"] for tag in UNION_TAGS)


def test_the_submitted_value_is_not_echoed():
    errors = refusal(SessionRequest, {"plant": "catamaran", "eta": "secret-value-123"})
    assert "secret-value-123" not in str(errors)


def test_a_validated_model_passes_through():
    model = SessionRequest.model_validate({"plant": "catamaran"})
    assert validate(SessionRequest, model) is model


def test_prefixing_a_refusal_moves_every_error_and_its_message():
    with pytest.raises(InvalidRequest) as info:
        validate(SessionRequest, {"plant": "catamaran", "eta": -1, "tolerance": 0})
    err = info.value.at("outer", 0)
    shown = errors_of(err, ("body",))
    assert [e["loc"] for e in shown] == [["body", "outer", 0, "eta"],
                                         ["body", "outer", 0, "tolerance"]]
    assert shown[0]["msg"].startswith("outer[0].eta: ")
    assert err.msg == str(err) == shown[0]["msg"]


def test_core_errors_are_shown_the_same_way():
    shown = errors_of(ParameterError("x0 must have 4 entries", ("scenario", "x0")), ("body",))
    assert shown == [{"loc": ["body", "scenario", "x0"],
                      "msg": "scenario.x0: x0 must have 4 entries", "type": "value_error"}]
    assert located(("delta_u", 1), "delta_u[1] is zero") == "delta_u[1] is zero"
    assert path(("a", 0, "b", 2, 3)) == "a[0].b[2][3]"


JUNK = ["x", 1, -1, [], {}, [[]], True, [["x"]], [1e999], {"type": "x"}, {"a": 1}, "probe",
        [[1, 2], [3]], None, "yes"]


def _junk_bodies():
    for field in ("duration", "control_start", "x0", "u0", "disturbance", "noise_std", "seed"):
        for j in JUNK:
            yield SimulationRequest, {"plant": "catamaran", "scenario": {field: j}}
    for kind in ("none", "pid", "lqr"):
        for field in ("Kp", "K", "Q", "R", "u_min", "anti_windup"):
            for j in JUNK:
                yield SimulationRequest, {"plant": "catamaran", "controller": {"type": kind, field: j}}
    for kind in ("wave", "step", "irregular-sea"):
        for field in ("amplitude", "frequency", "phase", "time", "peak_period", "components"):
            for j in JUNK:
                yield SimulationRequest, {"plant": "catamaran",
                                          "scenario": {"disturbance": {"type": kind, field: j}}}
    for field in ("A", "D", "dt", "domain", "input_names", "name"):
        for j in JUNK:
            yield SimulationRequest, {"plant": {"type": "state-space", "A": [[1]], "B": [[1]],
                                                "C": [[1]], "dt": 1, field: j}}
    for j in JUNK:
        yield SimulationRequest, {"plant": {"id": "quadruple-tank", "params": {"p": j}}}
        yield SimulationRequest, {"plant": j}
        for field in ("eta", "jacobian", "weights", "probe", "max_episodes", "initial_gains",
                      "baseline", "scenario"):
            yield SessionRequest, {"plant": "catamaran", field: j}


def test_every_message_is_in_the_projects_words():
    # Junk in every field: no pydantic default sentence ("Input should ...", "instance of
    # SomeModel") and no union tag reaches a student.
    kinds = set()
    for model, body in _junk_bodies():
        try:
            validate(model, body)
        except InvalidRequest as err:
            for e in err.errors:
                kinds.add(e["type"])
                shown = render(e)["msg"]
                assert "Input should" not in shown and "instance of" not in shown, (body, shown)
                assert not any(tag in shown for tag in UNION_TAGS)
    assert {"finite_number", "vector", "model_type", "literal_error"} <= kinds
