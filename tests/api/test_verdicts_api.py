"""The LQG baseline and the conventions over HTTP, on a real server (the page's routes)."""

from __future__ import annotations

import control
import httpx
import numpy as np
import orjson
from numpy.testing import assert_allclose
from scipy.linalg import expm

from .support import wait_until_done

A = np.array([[0, 1, 0, 0], [-109.21, -4.19, -5.69, -0.24], [0, 0, 0, 1],
              [-26.45, -3.54, -94.10, -6.43]])
B = np.array([[0, 0], [1.68, 1.30], [0, 0], [-5.91, 7.61]])
C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
NOISE = [0.002, 0.002]


def _zoh(dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    m = np.zeros((6, 6))
    m[:4, :4], m[:4, 4:] = A, B
    e = expm(m * dt)
    return e[:4, :4], e[:4, 4:]


def test_simulation_runs_the_lqg_with_a_dlqe_gain(client: httpx.Client) -> None:
    res = client.post("/api/simulations", json={
        "plant": "catamaran", "controller": {"type": "lqg"}, "scenario": {"noise_std": NOISE}})
    assert res.status_code == 200, res.text
    doc = orjson.loads(res.content)
    phi, gamma = _zoh()
    l_ref, _, _ = control.dlqe(phi, gamma, C, np.eye(2), np.diag(np.square(NOISE)))
    assert_allclose(doc["controller"]["L"], l_ref, rtol=1e-6, atol=1e-12)
    assert doc["status"] == "ok" and len(doc["y"]) == len(doc["t"])


def test_session_with_lqg_baseline_and_t0_integral_documents_both(client: httpx.Client) -> None:
    body = {"plant": "catamaran", "max_episodes": 2, "baseline": {"type": "lqg"},
            "integral_start": "t0", "scenario": {"noise_std": NOISE},
            "weights": {"W_P": [100, 5000], "W_I": [10, 10], "W_D": [100, 1]}}
    res = client.post("/api/sessions", json=body)
    assert res.status_code == 201, res.text
    doc = wait_until_done(client, res.json()["id"])
    assert doc["conventions"]["integral_start"] == "t0"
    assert doc["conventions"]["derivative"] == "error"
    assert doc["request"]["baseline"]["type"] == "lqg"
    comp = doc["comparison"]
    assert comp["labels"]["baseline"] == "LQG, measured outputs"
    assert "Kalman" in comp["information"]["baseline"]
    assert comp["baseline"]["stable"] is True and comp["baseline"]["blew_up"] is False


def test_bad_conventions_are_422_naming_the_field(client: httpx.Client) -> None:
    res = client.post("/api/sessions", json={"plant": "catamaran", "integral_start": "t1"})
    assert res.status_code == 422
    assert res.json()["detail"][0]["loc"] == ["body", "integral_start"]
    res = client.post("/api/simulations", json={
        "plant": "catamaran", "controller": {"type": "pid", "derivative": "output"}})
    assert res.status_code == 422
    assert res.json()["detail"][0]["loc"] == ["body", "controller", "derivative"]
