"""The gradient fields over HTTP (a real server): the impulse probe's result, a horizon
session's document, and the 422s naming L, horizon and gradient."""

from __future__ import annotations

from typing import Any

import httpx
import numpy as np
import orjson
import pytest

from .support import wait_until_done


def detail(r: httpx.Response) -> list[dict[str, Any]]:
    assert r.status_code == 422, r.text
    return orjson.loads(r.content)["detail"]


def test_impulse_probe_over_http(client: httpx.Client) -> None:
    r = client.post("/api/probes", json={"plant": "catamaran", "method": "impulse", "L": 40})
    assert r.status_code == 200, r.text
    body = orjson.loads(r.content)  # strict JSON: no NaN or Infinity anywhere
    assert body["L"] == 40
    assert np.asarray(body["markov"]).shape == (40, 2, 2)
    assert np.asarray(body["true_markov"]).shape == (40, 2, 2)
    assert body["relative_error"] < 0.5


@pytest.mark.parametrize(("path", "body", "loc", "words"), [
    ("/api/probes", {"method": "impulse", "L": 201}, ["body", "L"], "at most 200"),
    ("/api/probes", {"method": "impulse", "L": 150, "spacing": 1.0}, ["body", "L"],
     "window of 100 samples"),
    ("/api/probes", {"horizon": 301}, ["body", "horizon"], "window of 300 samples"),
    ("/api/probes", {"L": 5}, ["body", "L"], "impulse"),
    ("/api/sessions", {"gradient": {"type": "impulse", "L": 500}}, ["body", "gradient", "L"],
     "at most 200"),
    ("/api/sessions", {"gradient": {"type": "newton"}}, ["body", "gradient"], "'impulse'"),
    ("/api/sessions", {"jacobian": [[1, 0], [0, 1]], "horizon": "auto"}, ["body", "horizon"],
     "needs the probe"),
    ("/api/sessions", {"gradient": {"type": "impulse"}, "jacobian": [[1, 0], [0, 1]]},
     ["body", "jacobian"], "Markov parameters"),
    ("/api/convergence", {"horizon": [[1, 2]]}, ["body", "probe", "horizon"], "2×2"),
])
def test_bad_gradient_fields_are_422_naming_the_field(client: httpx.Client, path: str,
                                                      body: dict[str, Any], loc: list[Any],
                                                      words: str) -> None:
    errors = detail(client.post(path, json={"plant": "catamaran", **body}))
    assert errors[0]["loc"] == loc
    assert words in errors[0]["msg"]


def test_a_horizon_session_document_says_its_gradient(client: httpx.Client) -> None:
    r = client.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 2,
                                           "jacobian": [[8.3e-05, 6.3e-05], [-2.9e-04, 3.69e-04]],
                                           "horizon": 2, "eta": 0.5})
    assert r.status_code == 201, r.text
    doc = wait_until_done(client, r.json()["id"])
    assert doc["gradient"]["type"] == "jacobian"
    assert doc["gradient"]["horizon"] == [[2, 2], [2, 2]]
    assert "h = 2" in doc["gradient"]["label"]
    assert doc["request"]["horizon"] == 2 and doc["request"]["gradient"] == {"type": "jacobian"}


def test_the_listing_says_each_sessions_gradient(client: httpx.Client) -> None:
    jac = [[8.3e-05, 6.3e-05], [-2.9e-04, 3.69e-04]]
    bodies = {
        "one-step": {"jacobian": jac},
        "horizon h = 3": {"jacobian": jac, "horizon": 3},
        "horizon h = 1…2": {"jacobian": jac, "horizon": [[1, 2], [2, 1]]},
        "impulse, L = 12": {"probe": {"method": "impulse", "L": 12}, "eta": 0.001},
    }
    ids = {}
    for words, extra in bodies.items():
        r = client.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 1, **extra})
        assert r.status_code == 201, r.text
        ids[r.json()["id"]] = words
    for sid in ids:
        wait_until_done(client, sid)
    listed = {it["id"]: it["gradient"] for it in client.get("/api/sessions").json()}
    assert {sid: listed[sid] for sid in ids} == ids
