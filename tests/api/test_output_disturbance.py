"""The output-disturbance path through a real server: 422s naming the field, the echo."""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from pidlab.contract.messages import path

FEED: dict[str, Any] = {"num": [[[3.8]], [[4.9]]], "den": [[[14.9, 1.0]], [[13.2, 1.0]]],
                        "delay": [[8.1], [3.4]]}

CASES: list[tuple[dict[str, Any], list[Any], str]] = [
    ({**FEED, "delay": [[-8.1], [3.4]]}, ["delay", 0, 0], "negative"),
    ({**FEED, "num": [[[1.0, 2.0, 3.0]], [[4.9]]]}, ["num", 0, 0], "improper"),
    ({**FEED, "den": [[[14.9, 1.0]]]}, ["den"], "2 rows"),
    ({"signal": {"type": "step", "amplitude": [1.0, 2.0]}}, ["signal", "amplitude"], "1 entries"),
    ({"signal": {"type": "gust"}}, ["signal"], "type must be one of"),
]


@pytest.mark.parametrize(("spec", "loc", "words"), CASES, ids=[str(c[1]) for c in CASES])
def test_refusals_name_the_field(client: httpx.Client, spec: dict[str, Any], loc: list[Any],
                                 words: str) -> None:
    r = client.post("/api/simulations", json={"plant": "wood-berry",
                                              "scenario": {"output_disturbance": spec}})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    want = ["body", "scenario", "output_disturbance", *loc]
    assert detail[0]["loc"][:len(want)] == want, detail
    assert detail[0]["msg"].startswith(path(want[1:len(want)])) or \
        detail[0]["msg"].startswith(path(detail[0]["loc"][1:]))
    assert words in detail[0]["msg"], detail[0]["msg"]


def test_a_plant_without_a_model_needs_one(client: httpx.Client) -> None:
    r = client.post("/api/simulations", json={
        "plant": "catamaran",
        "scenario": {"output_disturbance": {"signal": {"type": "step", "amplitude": [1.0]}}}})
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "scenario", "output_disturbance", "num"]


def test_the_default_feed_step_is_echoed_and_moves_the_outputs(client: httpx.Client) -> None:
    r = client.post("/api/simulations", json={"plant": "wood-berry",
                                              "controller": {"type": "none"},
                                              "scenario": {"reference": [0.0, 0.0]}})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["scenario"]["output_disturbance"]["signal"] == {
        "type": "step", "time": 100.0, "amplitude": [0.3]}
    y = doc["y"]
    # 4.9·0.3 (1 − e^{−(200 − 103.4)/13.2}) on x_B at the end, with no control
    assert y[-1][1] == pytest.approx(1.47 * (1 - 2.718281828459045 ** (-96.6 / 13.2)), rel=1e-9)
