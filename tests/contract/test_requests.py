"""The request models: native types in the JSON schema, limits from one module, examples."""

from __future__ import annotations

import pytest

from pidlab.contract import limits
from pidlab.contract.requests import (
    ConvergenceRequest,
    DescribeRequest,
    ProbeRequest,
    SessionRequest,
    SimulationRequest,
)
from pidlab.core import controllers, disturbances


def _walk(node):
    if isinstance(node, dict):
        yield node
        for value in node.values():
            yield from _walk(value)
    elif isinstance(node, list):
        for value in node:
            yield from _walk(value)


@pytest.mark.parametrize("model", [ProbeRequest, SimulationRequest, SessionRequest,
                                   ConvergenceRequest, DescribeRequest])
def test_examples_are_valid_bodies(model):
    schema = model.model_json_schema()
    assert schema["examples"]
    for example in schema["examples"]:
        model.model_validate(example)


def test_the_schema_carries_the_limits():
    schema = SessionRequest.model_json_schema()
    caps = {node["maxItems"] for node in _walk(schema) if "maxItems" in node}
    assert {limits.MAX_SIGNALS, limits.MAX_STATES} <= caps
    props = schema["properties"]
    episodes = next(n for n in _walk(props["max_episodes"]) if "maximum" in n)
    assert episodes["maximum"] == limits.MAX_EPISODES
    text = str(schema).replace("transfer-function", "transfer-model")  # a plant type's name
    assert "PlainValidator" not in text and "function" not in text


def test_unions_are_assembled_from_the_registries():
    schema = str(SimulationRequest.model_json_schema())
    for kind in disturbances.TYPES:
        assert f"'{kind}'" in schema
    for kind in controllers.TYPES:
        assert f"'{kind}'" in schema


def test_typed_values_reach_the_core():
    req = SessionRequest.model_validate({"plant": "catamaran", "eta": 2, "jacobian": [[1, 0], [0, 1]],
                                         "scenario": {"x0": 0.5, "disturbance": {"type": "wave"}}})
    assert req.eta == 2.0 and isinstance(req.eta, float)
    assert req.jacobian == [[1.0, 0.0], [0.0, 1.0]]
    assert req.scenario is not None and req.scenario.x0 == 0.5
    assert req.scenario.disturbance is not None
    assert type(req.scenario.disturbance) is disturbances.TYPES["wave"].Spec
