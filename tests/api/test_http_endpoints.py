"""Every REST endpoint but sessions, through HTTP, against numbers computed independently here."""

from __future__ import annotations

import gzip
import math
import re
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import orjson
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import expm

import pidlab

from .support import LiveServer

ROOT = Path(__file__).resolve().parents[2]

# docs/paper.md §6 (corrected eq. 34) and §5, written out independently of pidlab.core.
A = np.array([[0, 1, 0, 0], [-109.21, -4.19, -5.69, -0.24], [0, 0, 0, 1],
              [-26.45, -3.54, -94.10, -6.43]])
B = np.array([[0, 0], [1.68, 1.30], [0, 0], [-5.91, 7.61]])
C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
DT = 0.01
J_EQ33 = 1e-2 * np.array([[0.0083, 0.0063], [-0.0290, 0.0369]])
K_EQ36 = np.array([[3.06, 4.76, -3.16, -1.68], [4.39, 3.59, 3.66, 2.42]])


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, p = b.shape
    m = np.zeros((n + p, n + p))
    m[:n, :n], m[:n, n:] = a, b
    e = expm(m * dt)
    return e[:n, :n], e[:n, n:]


PHI, GAMMA = zoh(A, B, DT)


def reference_probe(u0: np.ndarray, delta_u: np.ndarray, settle: float, spacing: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """docs/paper.md §5 by hand: from rest, one-sample pulses, Ĵ_ij = Δy_i / Δu_j."""
    p = len(u0)
    k_pulse = [int(round((settle + j * spacing) / DT)) for j in range(p)]
    n = k_pulse[-1] + int(round(spacing / DT)) + 1
    x = np.zeros(4)
    ys = []
    for k in range(n):
        ys.append(C @ x)
        u = u0.copy()
        for j, kj in enumerate(k_pulse):
            if k == kj:
                u[j] += delta_u[j]
        x = PHI @ x + GAMMA @ u
    y = np.array(ys)
    jac = np.column_stack([(y[k + 1] - y[k]) / delta_u[j] for j, k in enumerate(k_pulse)])
    return jac, y[k_pulse[0]], np.array([y[k + 1] for k in k_pulse])


def strict_json(response: httpx.Response) -> Any:
    """The body parsed by a parser that refuses NaN and Infinity."""
    return orjson.loads(response.content)


def test_health_and_identity_cookie(client: httpx.Client) -> None:
    r = client.get("/api/health")
    assert r.status_code == 200
    body = strict_json(r)
    assert body["status"] == "ok" and body["version"] == pidlab.__version__
    cookie = r.headers["set-cookie"]
    assert cookie.startswith("pidlab_id=") and "HttpOnly" in cookie and "SameSite=Lax" in cookie
    assert "set-cookie" not in client.get("/api/health").headers  # set once only


def test_plant_list(client: httpx.Client) -> None:
    plants = strict_json(client.get("/api/plants"))
    by_id = {p["id"]: p for p in plants}
    assert {"catamaran", "quadruple-tank"} <= set(by_id)
    cat = by_id["catamaran"]
    assert cat["n_states"] == 4 and cat["dt"] == DT and cat["linear"] is True
    assert [s["unit"] for s in cat["inputs"]] == ["deg", "deg"]
    assert [s["unit"] for s in cat["outputs"]] == ["m", "deg"]
    assert by_id["quadruple-tank"]["linear"] is False
    # Parameters as a schema the page renders without knowing any plant id.
    assert cat["parameters"] == []
    assert by_id["quadruple-tank"]["parameters"] == [{
        "name": "operating_point", "label": "Operating point", "type": "choice",
        "choices": [{"value": "P-", "label": "P− (minimum phase)"},
                    {"value": "P+", "label": "P+ (non-minimum phase)"}],
        "default": "P-"}]
    for param in by_id["quadruple-tank"]["parameters"]:  # every choice is accepted
        for choice in param["choices"]:
            doc = strict_json(client.get("/api/plants/quadruple-tank",
                                         params={param["name"]: choice["value"]}))
            assert doc["params"][param["name"]] == choice["value"]


def test_catamaran_document_matches_the_paper(client: httpx.Client) -> None:
    doc = strict_json(client.get("/api/plants/catamaran"))
    assert_allclose(doc["model"]["A"], A, atol=0)
    assert_allclose(doc["model"]["B"], B, atol=0)
    assert_allclose(doc["model"]["C"], C, atol=0)
    assert_allclose(doc["jacobian"], C @ GAMMA, rtol=1e-9)  # exact one-step J = C·Γ (eq. 8)
    scenario = doc["default_scenario"]
    assert (scenario["duration"], scenario["control_start"]) == (15.0, 5.0)
    assert scenario["disturbance"] == {"type": "wave", "amplitude": [5.0, 5.0],
                                       "frequency": 0.8, "phase": [0.0, 1.0]}


def test_unknown_plant_is_404(client: httpx.Client) -> None:
    r = client.get("/api/plants/submarine")
    assert r.status_code == 404
    assert "submarine" in strict_json(r)["detail"]


def test_plant_params_in_the_query(client: httpx.Client) -> None:
    nmp = strict_json(client.get("/api/plants/quadruple-tank", params={"operating_point": "P+"}))
    mp = strict_json(client.get("/api/plants/quadruple-tank"))
    assert "P+" in nmp["name"] and "P-" in mp["name"]
    bad = client.get("/api/plants/quadruple-tank", params={"valve": "open"})
    assert bad.status_code == 422
    assert strict_json(bad)["detail"][0]["loc"][0] == "query"


def test_describe_a_custom_model(client: httpx.Client) -> None:
    a = [[0.0, 1.0], [-2.0, -3.0]]
    b = [[0.0], [1.0]]
    c = [[1.0, 0.0]]
    r = client.post("/api/plants/describe", json={"plant": {
        "type": "state-space", "A": a, "B": b, "C": c, "dt": 0.05,
        "output_names": ["position"], "input_names": ["force"]}})
    assert r.status_code == 200
    doc = strict_json(r)
    _, gamma = zoh(np.array(a), np.array(b), 0.05)
    assert_allclose(doc["jacobian"], np.array(c) @ gamma, rtol=1e-9)
    assert [s["name"] for s in doc["outputs"]] == ["position"]


def test_paper_probe(client: httpx.Client) -> None:
    r = client.post("/api/probes", json={"plant": "catamaran"})
    assert r.status_code == 200
    res = strict_json(r)
    jac, y0, y_after = reference_probe(np.array([10.0, 10.0]), np.array([20.0, 30.0]), 4.0, 3.0)
    assert_allclose(res["jacobian"], jac, rtol=1e-9, atol=1e-15)
    assert_allclose(res["y0"], y0, rtol=1e-9)
    assert_allclose(res["y_after"], y_after, rtol=1e-9)
    # eq. 33 as printed (two significant digits): equal to within its rounding
    assert_allclose(res["jacobian"], J_EQ33, atol=4e-6, rtol=0)
    true_j = C @ GAMMA
    assert_allclose(res["true_jacobian"], true_j, rtol=1e-9)
    expected_error = np.linalg.norm(jac - true_j) / np.linalg.norm(true_j)
    assert res["relative_error"] == pytest.approx(expected_error, rel=1e-6)
    # column j is (y(t_j + dt) − y(t_j)) / Δu_j, read off the returned trace
    t, y = np.array(res["trace"]["t"]), np.array(res["trace"]["y"])
    for j, (tj, du) in enumerate([(4.0, 20.0), (7.0, 30.0)]):
        k = int(np.argmin(np.abs(t - tj)))
        assert_allclose(np.array(res["jacobian"])[:, j], (y[k + 1] - y[k]) / du, rtol=1e-9)
    u = np.array(res["trace"]["u"])
    assert_allclose(u[int(np.argmin(np.abs(t - 4.0)))], [30.0, 10.0])


def test_probe_with_noise_and_least_squares(client: httpx.Client) -> None:
    body = {"plant": "catamaran", "method": "least-squares", "repeats": 4,
            "noise_std": [1e-5, 1e-5], "seed": 3}
    first, again = (strict_json(client.post("/api/probes", json=body)) for _ in range(2))
    assert first["jacobian"] == again["jacobian"]  # seeded: reproducible
    other = strict_json(client.post("/api/probes", json={**body, "seed": 4}))
    assert other["jacobian"] != first["jacobian"]
    assert_allclose(first["jacobian"], C @ GAMMA, atol=5e-6)


def test_lqr_simulation_and_its_metrics(client: httpx.Client) -> None:
    r = client.post("/api/simulations", json={"plant": "catamaran"})
    assert r.status_code == 200
    sim = strict_json(r)
    assert sim["status"] == "ok" and sim["reason"] is None
    assert sim["controller"]["type"] == "lqr"
    assert_allclose(sim["controller"]["K"], K_EQ36)
    t, y, u = np.array(sim["t"]), np.array(sim["y"]), np.array(sim["u"])
    assert t.shape == (1501,) and y.shape == (1501, 2) and u.shape == (1501, 2)
    on = t >= 5.0 - 1e-9
    assert_allclose(sim["metrics"]["iae"], np.abs(y[on]).sum(axis=0) * DT, rtol=1e-9)
    assert_allclose(sim["metrics"]["ise"], (y[on] ** 2).sum(axis=0) * DT, rtol=1e-9)
    # before control starts the input is the disturbance alone (u0 = 0)
    w = 5.0 * np.sin(2 * np.pi * 0.8 * t[~on][:, None] + np.array([0.0, 1.0]))
    assert_allclose(u[~on], w, atol=1e-9)


def test_simulation_of_an_unstable_loop_is_reported(client: httpx.Client) -> None:
    body = {"plant": "catamaran", "controller": {"type": "pid", "Kp": [[-5e3, 0], [0, -5e3]]}}
    r = client.post("/api/simulations", json=body)
    assert r.status_code == 200
    sim = strict_json(r)  # every number finite even so
    assert sim["status"] == "diverged" and "unstable" in sim["reason"]
    assert len(sim["t"]) < 1501


def test_convergence_matches_eq21(client: httpx.Client) -> None:
    j_hat = [[1e-4, 6e-5], [-3e-4, 4e-4]]
    res = strict_json(client.post("/api/convergence",
                                  json={"plant": "catamaran", "jacobian": j_hat, "eta": 2000.0}))
    mu = np.linalg.eigvals(C @ GAMMA @ np.array(j_hat).T)
    assert res["spectral_radius"] == pytest.approx(np.max(np.abs(1 - 2000.0 * mu)), rel=1e-9)
    assert res["eta_max"] == pytest.approx(np.min(2 * mu.real / np.abs(mu) ** 2), rel=1e-9)
    assert res["eta"] == 2000.0 and isinstance(res["verdict"], str)


def test_saved_probes_and_simulations(server: LiveServer) -> None:
    alice, bob = server.client(), server.client()
    for kind, body in (("probes", {"plant": "catamaran"}),
                       ("simulations", {"plant": "catamaran", "controller": {"type": "none"}})):
        unsaved = strict_json(alice.post(f"/api/{kind}", json=body))
        assert "id" not in unsaved
        saved = strict_json(alice.post(f"/api/{kind}", params={"save": "true"}, json=body))
        rid = saved.pop("id")
        assert len(rid) >= 32 and saved == unsaved
        assert strict_json(alice.get(f"/api/{kind}/{rid}")) == {**saved, "id": rid}
        assert strict_json(bob.get(f"/api/{kind}/{rid}"))["id"] == rid  # holding the id is enough
        listed = strict_json(alice.get(f"/api/{kind}"))
        assert [i["id"] for i in listed] == [rid] and listed[0]["mine"] is True
        assert listed[0]["plant"] == "catamaran"
        assert strict_json(bob.get(f"/api/{kind}")) == []
        assert [i["mine"] for i in strict_json(bob.get(f"/api/{kind}", params={"all": 1}))] == [
            False]
        assert bob.delete(f"/api/{kind}/{rid}").status_code == 403
        assert alice.delete(f"/api/{kind}/{rid}").status_code == 204
        assert alice.get(f"/api/{kind}/{rid}").status_code == 404
        assert alice.delete(f"/api/{kind}/{rid}").status_code == 404


def test_front_end_is_served_with_revalidation(client: httpx.Client) -> None:
    r = client.get("/")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    assert r.headers["cache-control"] == "no-cache" and "etag" in r.headers
    again = client.get("/", headers={"If-None-Match": r.headers["etag"]})
    assert again.status_code == 304


def _plotly_file() -> Path:
    """The vendored bundle the page loads (index.html's ``<link rel=prefetch href="/vendor/...">``)."""
    html = (ROOT / "frontend" / "index.html").read_text()
    names = re.findall(r'href="/vendor/(plotly-[a-z]+-(\d+\.\d+\.\d+)\.min\.js)"', html)
    assert len(names) == 1, names
    name, version = names[0]
    path = ROOT / "frontend" / "vendor" / name
    # The file is the version its name says, and its licence sits beside it.
    assert f"v{version}" in path.read_text()[:300]
    assert (path.parent / name.replace(".min.js", ".LICENSE")).read_text().startswith("MIT License")
    return path


def test_plotly_is_served_gzipped_and_immutable(client: httpx.Client) -> None:
    path = _plotly_file()
    url = f"/vendor/{path.name}"
    r = client.send(client.build_request("GET", url, headers={"Accept-Encoding": "gzip"}),
                    stream=True)
    compressed = b"".join(r.iter_raw())
    r.close()
    assert r.status_code == 200 and r.headers["content-encoding"] == "gzip"
    assert r.headers["content-type"].startswith("text/javascript")
    assert gzip.decompress(compressed) == path.read_bytes()
    assert r.headers["cache-control"] == "public, max-age=31536000, immutable"
    assert client.get(url, headers={"If-None-Match": r.headers["etag"]}).status_code == 304
    plain = client.get(url, headers={"Accept-Encoding": "identity"})
    assert plain.content == path.read_bytes()
    # Only versioned vendored files are served: no unversioned name, no path tricks.
    for bad in ("/vendor/plotly.min.js", "/vendor/..%2Fapp.js", "/vendor/nothing-1.0.0.min.js"):
        assert client.get(bad).status_code == 404, bad


def test_large_json_is_compressed(client: httpx.Client) -> None:
    r = client.post("/api/simulations", json={"plant": "catamaran"},
                    headers={"Accept-Encoding": "gzip"})
    assert r.headers.get("content-encoding") == "gzip"


def test_docs_and_schema(client: httpx.Client) -> None:
    assert client.get("/docs").status_code == 200
    schema = strict_json(client.get("/openapi.json"))
    paths = set(schema["paths"])
    for path in ("/api/health", "/api/plants", "/api/plants/{plant_id}", "/api/plants/describe",
                 "/api/probes", "/api/probes/{probe_id}", "/api/simulations",
                 "/api/simulations/{simulation_id}", "/api/convergence", "/api/sessions",
                 "/api/sessions/{session_id}", "/api/sessions/{session_id}/stop",
                 "/api/sessions/{session_id}/export", "/api/access", "/api/me"):
        assert path in paths, path


def test_unknown_api_route_is_json_404(client: httpx.Client) -> None:
    r = client.get("/api/nothing/here")
    assert r.status_code == 404 and "detail" in strict_json(r)
    assert client.post("/api/nothing", json={}).status_code == 404


def test_every_number_is_finite(client: httpx.Client) -> None:
    docs = [client.get("/api/plants/catamaran"), client.get("/api/plants/quadruple-tank"),
            client.post("/api/probes", json={"plant": "quadruple-tank"}),
            client.post("/api/simulations", json={"plant": "quadruple-tank"})]
    for r in docs:
        assert r.status_code == 200

        def walk(x: Any) -> None:
            if isinstance(x, float):
                assert math.isfinite(x)
            elif isinstance(x, dict):
                for v in x.values():
                    walk(v)
            elif isinstance(x, list):
                for v in x:
                    walk(v)

        walk(strict_json(r))
