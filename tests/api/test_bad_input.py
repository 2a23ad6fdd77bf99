"""Hostile and broken input: every refusal is a 4xx with a located, finite JSON message."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import httpx
import orjson
import pytest

from .support import LiveServer

NON_FINITE = ["NaN", "Infinity", "-Infinity", "1e400", "-1e999"]
X = "__X__"

STATE_SPACE = ('{"type": "state-space", "A": [[0, 1], [-2, __X__]], "B": [[0], [1]], '
               '"C": [[1, 0]], "dt": 0.1}')

#: (path, body with the placeholder, location expected to start with)
FIELDS: list[tuple[str, str, list[Any]]] = [
    ("/api/probes", '{"plant": "catamaran", "u0": [10, __X__]}', ["body", "u0"]),
    ("/api/probes", '{"plant": "catamaran", "delta_u": __X__}', ["body", "delta_u"]),
    ("/api/probes", '{"plant": "catamaran", "settle_time": __X__}', ["body", "settle_time"]),
    ("/api/probes", '{"plant": "catamaran", "noise_std": [__X__, 0]}', ["body", "noise_std"]),
    ("/api/probes", '{"plant": ' + STATE_SPACE + "}", ["body", "plant", "A"]),
    ("/api/simulations", '{"plant": "catamaran", "scenario": {"duration": __X__}}',
     ["body", "scenario", "duration"]),
    ("/api/simulations", '{"plant": "catamaran", "scenario": {"x0": [0, 0, __X__, 0]}}',
     ["body", "scenario", "x0"]),
    ("/api/simulations", '{"plant": "catamaran", "scenario": {"disturbance": {"type": "wave", '
     '"amplitude": [1, __X__]}}}', ["body", "scenario", "disturbance", "amplitude"]),
    ("/api/simulations", '{"plant": "catamaran", "scenario": {"disturbance": {"type": "step", '
     '"time": __X__}}}', ["body", "scenario", "disturbance", "time"]),
    ("/api/simulations", '{"plant": "catamaran", "controller": {"type": "pid", '
     '"Kp": [[1, 2], [3, __X__]]}}', ["body", "controller", "Kp"]),
    ("/api/simulations", '{"plant": "catamaran", "controller": {"type": "lqr", '
     '"K": [[1, 2, 3, __X__], [0, 0, 0, 0]]}}', ["body", "controller", "K"]),
    ("/api/simulations", '{"plant": {"id": "quadruple-tank", "params": {"x": __X__}}}',
     ["body", "plant", "params", "x"]),
    ("/api/sessions", '{"plant": "catamaran", "eta": __X__}', ["body", "eta"]),
    ("/api/sessions", '{"plant": "catamaran", "weights": {"W_P": [__X__, 1]}}',
     ["body", "weights", "W_P"]),
    ("/api/sessions", '{"plant": "catamaran", "jacobian": [[1, 2], [__X__, 4]]}',
     ["body", "jacobian"]),
    ("/api/sessions", '{"plant": "catamaran", "initial_gains": {"Kd": [[0, 0], [0, __X__]]}}',
     ["body", "initial_gains", "Kd"]),
    ("/api/sessions", '{"plant": "catamaran", "tolerance": __X__}', ["body", "tolerance"]),
    ("/api/sessions", '{"plant": "catamaran", "baseline": {"type": "lqr", '
     '"R": [[1, 0], [0, __X__]]}}', ["body", "baseline", "R"]),
    ("/api/sessions", '{"plant": "catamaran", "probe": {"spacing": __X__}}',
     ["body", "probe", "spacing"]),
    ("/api/convergence", '{"plant": "catamaran", "eta": __X__}', ["body", "eta"]),
    ("/api/plants/describe", '{"plant": ' + STATE_SPACE + "}", ["body", "plant", "A"]),
]


def finite_json(response: httpx.Response) -> Any:
    """The body parses as strict JSON (no NaN/Infinity) and its numbers are finite."""
    return orjson.loads(response.content)


def refused(response: httpx.Response, status: int = 422) -> list[dict[str, Any]]:
    assert response.status_code == status, response.text
    body = finite_json(response)
    detail = body["detail"]
    if status == 422:
        assert isinstance(detail, list) and detail
        for err in detail:
            assert set(err) == {"loc", "msg", "type"}
            assert isinstance(err["msg"], str) and err["msg"]
            assert " at 0x" not in err["msg"] and "<function" not in err["msg"]  # no internals
    return detail if isinstance(detail, list) else [detail]


@pytest.fixture(scope="module")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    from pidlab.service.settings import Settings

    from .support import ThreadServer

    ts = ThreadServer(Settings(data_dir=tmp_path_factory.mktemp("bad"), rate=1e6))
    live = ts.start()
    yield live
    live.close_clients()
    ts.stop()


@pytest.fixture(scope="module")
def api(shared: LiveServer) -> httpx.Client:
    return shared.client()


@pytest.mark.parametrize("literal", NON_FINITE)
@pytest.mark.parametrize(("path", "template", "loc"), FIELDS)
def test_non_finite_numbers_are_refused(api: httpx.Client, path: str, template: str,
                                        loc: list[Any], literal: str) -> None:
    body = template.replace(X, literal).encode()
    r = api.post(path, content=body, headers={"Content-Type": "application/json"})
    errors = refused(r)
    assert any(e["loc"][:len(loc)] == loc for e in errors), errors
    assert literal.lstrip("-") not in r.text  # the bad value is not echoed


@pytest.mark.parametrize(("path", "body", "loc"), [
    ("/api/probes", {"plant": "catamaran", "u0": [1, 2, 3]}, ["body", "u0"]),
    ("/api/probes", {"plant": "catamaran", "delta_u": [0, 1]}, ["body", "delta_u"]),
    ("/api/simulations", {"plant": "catamaran", "scenario": {"x0": [0, 0]}},
     ["body", "scenario", "x0"]),
    ("/api/simulations", {"plant": "catamaran",
                          "controller": {"type": "pid", "Kp": [[1, 2], [3, 4], [5, 6]]}},
     ["body", "controller", "Kp"]),
    ("/api/simulations", {"plant": "catamaran", "controller": {"type": "lqr", "K": [[1, 2]]}},
     ["body", "controller", "K"]),
    ("/api/simulations", {"plant": "catamaran", "controller": {"type": "bang-bang"}},
     ["body", "controller"]),
    ("/api/simulations", {"plant": "catamaran", "scenario": {"disturbance": {"type": "gust"}}},
     ["body", "scenario", "disturbance"]),
    ("/api/sessions", {"plant": "catamaran", "jacobian": [[1, 2]]}, ["body", "jacobian"]),
    ("/api/sessions", {"plant": "catamaran", "jacobian": [[0, 0], [0, 0]]},
     ["body", "jacobian"]),
    ("/api/sessions", {"plant": "catamaran", "weights": {"W_P": [1, 2, 3]}},
     ["body", "weights", "W_P"]),
    ("/api/sessions", {"plant": "catamaran", "weights": {"W_X": [1, 2]}}, ["body", "weights"]),
    ("/api/sessions", {"plant": "catamaran", "eta": -1}, ["body", "eta"]),
    ("/api/sessions", {"plant": "catamaran", "scenario": {"durration": 3}},
     ["body", "scenario", "durration"]),
    ("/api/sessions", {"plant": {"type": "state-space", "A": [[0, 1], [0, 0]], "B": [[1]],
                                 "C": [[1, 0]], "dt": 0.1}}, ["body", "plant", "B"]),
    ("/api/sessions", {"plant": {"type": "state-space", "A": [[0]], "B": [[1]], "C": [[1]],
                                 "dt": -0.1}}, ["body", "plant", "dt"]),
    ("/api/sessions", {"plant": {"id": "quadruple-tank", "params": {"operating_point": "P0"}}},
     ["body", "plant", "params", "operating_point"]),
    ("/api/sessions", {"plant": "submarine"}, ["body", "plant"]),
    ("/api/sessions", {"plant": 42}, ["body", "plant"]),
    ("/api/sessions", {}, ["body", "plant"]),
    ("/api/sessions", {"plant": "catamaran", "max_episodes": 1001}, ["body", "max_episodes"]),
    ("/api/sessions", {"plant": "catamaran", "max_episodes": 2.5}, ["body", "max_episodes"]),
    ("/api/sessions", {"plant": "catamaran", "max_episodes": 1000,
                       "scenario": {"duration": 900.0}}, ["body", "max_episodes"]),
    ("/api/probes", {"plant": "catamaran", "repeats": 51}, ["body", "repeats"]),
    ("/api/probes", {"plant": "catamaran", "seed": 2**60}, ["body", "seed"]),
    ("/api/probes", {"plant": "catamaran", "seed": -1}, ["body", "seed"]),
    ("/api/probes", {"plant": "catamaran", "spacing": 1e6}, ["body", "spacing"]),
    ("/api/simulations", {"plant": "catamaran", "scenario": {"duration": 1e6}},
     ["body", "scenario", "duration"]),
    ("/api/simulations", {"plant": {"type": "state-space", "A": [[0.0] * 51] * 51,
                                    "B": [[1.0]] * 51, "C": [[1.0] * 51], "dt": 0.1}},
     ["body", "plant", "A"]),
    ("/api/simulations", {"plant": {"type": "state-space", "A": [[0.0]], "B": [[1.0] * 11],
                                    "C": [[1.0]], "dt": 0.1}}, ["body", "plant", "B"]),
    ("/api/simulations", {"plant": "catamaran", "scenario": {"u0": [1] * 11}},
     ["body", "scenario", "u0"]),
    ("/api/simulations", {"plant": "catamaran", "scenario": {"u0": "ten"}},
     ["body", "scenario", "u0"]),
    ("/api/simulations", {"plant": "catamaran", "scenario": {"seed": True}},
     ["body", "scenario", "seed"]),
    ("/api/convergence", {"plant": "catamaran", "jacobian": "guess"}, ["body", "jacobian"]),
    ("/api/sessions", {"plant": "catamaran", "jacobian": "exact"}, ["body", "jacobian"]),
    ("/api/sessions", {"plant": "catamaran", "jacobian": [[1, 2], [3, "x"]]},
     ["body", "jacobian", 1, 1]),
    ("/api/simulations", {"plant": "catamaran", "controller": {
        "type": "lqr", "Q": [[9e307 if i == j else 0 for j in range(4)] for i in range(4)]}},
     ["body", "controller", "Q"]),
    ("/api/sessions", {"plant": "catamaran", "jacobian": [[1, 0], [0, 1]], "baseline": {
        "type": "lqr", "Q": [[9e307] * 4] * 4, "R": [[1, 0], [0, 1]]}}, ["body", "baseline", "Q"]),
    ("/api/simulations", {"plant": "catamaran", "scenario": {"disturbance": {
        "type": "irregular-sea", "peak_period": [8, -1]}}},
     ["body", "scenario", "disturbance", "peak_period", 1]),
    ("/api/access", {"code": 1234}, ["body", "code"]),
    ("/api/me", {"name": "x" * 61}, ["body", "name"]),
])
def test_wrong_values_are_located(api: httpx.Client, path: str, body: Any, loc: list[Any]
                                  ) -> None:
    method = api.put if path == "/api/me" else api.post
    errors = refused(method(path, json=body))
    assert any(e["loc"][:len(loc)] == loc for e in errors), errors
    for e in errors:
        field = ".".join(str(p) for p in e["loc"][1:] if isinstance(p, str))
        assert not field or field.split(".")[-1] in e["msg"], e  # the message names the field


@pytest.mark.parametrize("raw", [
    b"not json", b"\xff\xfe\x00", b"[1, 2", b'{"plant": "catamaran",}', b"null", b"[]",
    b'"catamaran"', b"{}", b"[" * 100_000 + b"]" * 100_000, b'{"plant": "catamaran"' * 1000,
    b'{"plant": "\xc3\x28"}', b"\x00" * 100,
])
@pytest.mark.parametrize("path", ["/api/probes", "/api/simulations", "/api/sessions",
                                  "/api/convergence", "/api/plants/describe", "/api/access"])
def test_junk_bodies_are_422(api: httpx.Client, path: str, raw: bytes) -> None:
    r = api.post(path, content=raw, headers={"Content-Type": "application/json"})
    refused(r)


@pytest.mark.parametrize("ctype", [None, "text/plain", "application/x-www-form-urlencoded",
                                   "multipart/form-data; boundary=x"])
def test_bodies_that_are_not_declared_json_are_422(api: httpx.Client, ctype: str | None) -> None:
    headers = {"Content-Type": ctype} if ctype else {}
    r = api.post("/api/probes", content=b'{"plant": "catamaran"}', headers=headers)
    errors = refused(r)
    assert "JSON object" in errors[0]["msg"]


def test_bodies_over_one_mebibyte_are_413(api: httpx.Client) -> None:
    big = json.dumps({"plant": "catamaran", "pad": "x" * (1 << 20)}).encode()
    r = api.post("/api/sessions", content=big, headers={"Content-Type": "application/json"})
    assert r.status_code == 413 and "too large" in finite_json(r)["detail"]

    def chunks() -> Iterator[bytes]:  # no Content-Length: counted as it streams
        yield b'{"plant": "catamaran", "pad": "'
        for _ in range(300):
            yield b"x" * 4096
        yield b'"}'

    r = api.post("/api/sessions", content=chunks(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413
    just_under = json.dumps({"plant": "catamaran", "pad": "x" * 1000}).encode()
    r = api.post("/api/probes", content=just_under, headers={"Content-Type": "application/json"})
    assert r.status_code == 422  # read in full, then refused for the unknown field


@pytest.mark.parametrize(("method", "path"), [
    ("GET", "/api/sessions/no-such-session"), ("POST", "/api/sessions/no-such-session/stop"),
    ("DELETE", "/api/sessions/no-such-session"), ("GET", "/api/sessions/x/export"),
    ("GET", "/api/probes/nope"), ("DELETE", "/api/probes/nope"), ("GET", "/api/simulations/x"),
    ("DELETE", "/api/simulations/x"), ("GET", "/api/plants/nope"),
    ("GET", "/api/sessions/" + "a" * 5000),
])
def test_unknown_ids_are_404(api: httpx.Client, method: str, path: str) -> None:
    r = api.request(method, path)
    refused(r, 404)


@pytest.mark.parametrize("query", [{"format": "xml"}, {"format": "csv", "what": "everything"},
                                   {"all": "maybe"}, {"limit": "0"}, {"limit": "1e9"}])
def test_bad_query_parameters_are_422(api: httpx.Client, query: dict[str, str]) -> None:
    path = "/api/sessions" if set(query) & {"all", "limit"} else "/api/sessions/x/export"
    refused(api.get(path, params=query))


def test_bad_input_leaves_the_server_healthy(api: httpx.Client) -> None:
    assert api.get("/api/health").json()["status"] == "ok"
    r = api.post("/api/probes", json={"plant": "catamaran"})
    assert r.status_code == 200
